"""HiddenParamFeaturesExtractor: its features, SB3's save/load and ortho_init, shared or separate
extractors, and a frozen pretrained embedder inside it (SAC with it: test_sb3_wrapper.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from sb3_hiddenparam.sb3 import (
    FEATURES_KEY,
    OBSERVATION_KEY,
    FrozenLinear,
    HiddenParamFeaturesExtractor,
    HiddenParamVecEnv,
)

ENV_ID = "HP-MountainCar-v0"
#: PPO settings for runs of a few hundred steps.
TINY_PPO = {"n_steps": 16, "batch_size": 32, "n_epochs": 1, "seed": 0, "device": "cpu"}


def _space(obs_dim: int = 2, features_dim: int = 4) -> spaces.Dict:
    return spaces.Dict(
        {
            OBSERVATION_KEY: spaces.Box(-1, 1, (obs_dim,), np.float32),
            FEATURES_KEY: spaces.Box(-np.inf, np.inf, (features_dim,), np.float32),
        }
    )


def _batch(space: spaces.Dict, n: int = 5) -> dict[str, th.Tensor]:
    rng = np.random.default_rng(0)
    return {
        key: th.as_tensor(rng.normal(size=(n, *sub.shape)).astype(np.float32))
        for key, sub in space.spaces.items()
    }


def _venv(ti_model, embedder, n_envs: int = 2, **kwargs) -> HiddenParamVecEnv:
    return HiddenParamVecEnv(
        make_vec_env(ENV_ID, n_envs=n_envs, seed=0), ti_model, embedder, **kwargs
    )


def _ppo(venv, **policy_kwargs) -> PPO:
    return PPO(
        "MultiInputPolicy",
        venv,
        policy_kwargs={"features_extractor_class": HiddenParamFeaturesExtractor, **policy_kwargs},
        **TINY_PPO,
    )


@pytest.mark.parametrize(("arch", "expected_dim"), [((64,), 2 + 64), ((8, 3), 2 + 3), ((), 2 + 4)])
def test_features_dim_and_forward(arch, expected_dim):
    space = _space()
    extractor = HiddenParamFeaturesExtractor(space, features_net_arch=arch)
    assert extractor.features_dim == expected_dim
    batch = _batch(space)
    out = extractor(batch)
    assert out.shape == (5, expected_dim)
    # the observation comes first, flattened, unchanged
    np.testing.assert_array_equal(out[:, :2].detach().numpy(), batch[OBSERVATION_KEY].numpy())
    if arch == ():  # identity: the features as they are
        np.testing.assert_array_equal(out[:, 2:].detach().numpy(), batch[FEATURES_KEY].numpy())
    else:
        assert all(isinstance(m, (th.nn.Linear, th.nn.Tanh)) for m in extractor.features_net)


def test_activation_names_and_keys():
    space = spaces.Dict(
        {"obs": spaces.Box(-1, 1, (3,), np.float32), "z": spaces.Box(-1, 1, (2,), np.float32)}
    )
    extractor = HiddenParamFeaturesExtractor(
        space, features_net_arch=(4,), activation_fn="relu", observation_key="obs", features_key="z"
    )
    assert isinstance(extractor.features_net[1], th.nn.ReLU)
    assert extractor.features_dim == 3 + 4


def test_bad_arguments_name_the_fix():
    with pytest.raises(TypeError, match=r"Dict observation space.*observation_layout='dict'"):
        HiddenParamFeaturesExtractor(spaces.Box(-1, 1, (6,), np.float32))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"no key 'observation': it has \['obs', 'z'\]"):
        HiddenParamFeaturesExtractor(
            spaces.Dict({"obs": spaces.Box(-1, 1, (2,)), "z": spaces.Box(-1, 1, (2,))})
        )
    with pytest.raises(ValueError, match="activation_fn must be one of"):
        HiddenParamFeaturesExtractor(_space(), activation_fn=th.nn.Tanh)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"features_net_arch\[0\] must be an integer >= 1"):
        HiddenParamFeaturesExtractor(_space(), features_net_arch=(0,))
    with pytest.raises(TypeError, match="embedder_path must be the path"):
        HiddenParamFeaturesExtractor(_space(), embedder_path=object())  # type: ignore[arg-type]


def test_ppo_save_load_round_trip_without_custom_objects(ti_model, embedder, tmp_path):
    venv = _venv(ti_model, embedder)
    model = _ppo(venv, features_extractor_kwargs={"features_net_arch": [8], "activation_fn": "elu"})
    model.learn(64)
    model.save(tmp_path / "ppo.zip")
    loaded = PPO.load(tmp_path / "ppo.zip", device="cpu")  # no env, no custom_objects
    assert isinstance(loaded.policy.features_extractor, HiddenParamFeaturesExtractor)
    assert loaded.policy.features_extractor.features_net_arch == (8,)
    obs = venv.reset()
    for _ in range(5):
        expected, _ = model.predict(obs, deterministic=True)
        actions, _ = loaded.predict(obs, deterministic=True)
        np.testing.assert_array_equal(actions, expected)
        obs, *_ = venv.step(expected)
    for name, value in model.policy.state_dict().items():
        th.testing.assert_close(loaded.policy.state_dict()[name], value)


@pytest.mark.parametrize("share", [True, False])
def test_share_features_extractor_both_ways(ti_model, embedder, share):
    model = _ppo(_venv(ti_model, embedder), share_features_extractor=share)
    policy = model.policy
    if share:
        assert policy.pi_features_extractor is policy.vf_features_extractor
    else:
        assert policy.pi_features_extractor is not policy.vf_features_extractor
        assert isinstance(policy.vf_features_extractor, HiddenParamFeaturesExtractor)
    model.learn(64)
    obs = model.env.reset()
    values = policy.predict_values(policy.obs_to_tensor(obs)[0])
    assert values.shape == (2, 1) and th.isfinite(values).all()


def test_ortho_init_reinitialises_only_the_fresh_mlp(ti_model, embedder, tmp_path):
    """SB3's ortho_init re-initialises the extractor's nn.Linear layers (its fresh features MLP:
    orthogonal weights, zero biases) and leaves a frozen pretrained embedder alone."""
    path = tmp_path / "embedder.safetensors"
    embedder.save(path)
    venv = _venv(ti_model, None, features="time_invariant_memory")
    model = _ppo(
        venv, features_extractor_kwargs={"embedder_path": str(path), "features_net_arch": (8,)}
    )
    extractor = model.policy.features_extractor
    linear = extractor.features_net[0]
    assert th.all(linear.bias == 0)  # SB3's init_weights zeroes the biases it reaches
    frozen = [m for m in extractor.embedder.modules() if isinstance(m, FrozenLinear)]
    assert len(frozen) == len(embedder.hidden_sizes) + 1
    embedder_layers = [m for m in embedder.network if isinstance(m, th.nn.Linear)]
    for mine, theirs in zip(frozen, embedder_layers, strict=True):
        th.testing.assert_close(mine.weight, theirs.weight)
        th.testing.assert_close(mine.bias, theirs.bias)
        assert not mine.weight.requires_grad and not mine.bias.requires_grad
    before = {k: v.clone() for k, v in extractor.embedder.state_dict().items()}
    model.learn(64)  # training never changes the frozen embedder
    for name, value in extractor.embedder.state_dict().items():
        th.testing.assert_close(value, before[name])
    # the extractor embeds the memories as embedder.transform does
    memory = np.random.default_rng(0).normal(size=(6, ti_model.hidden_size)).astype(np.float32)
    with th.no_grad():
        z = extractor.embedder(th.as_tensor(memory[:, : ti_model.invariant_size]))
    np.testing.assert_allclose(z.numpy(), embedder.transform(memory), atol=1e-5)


def test_frozen_embedder_round_trips_through_ppo_save(ti_model, embedder, tmp_path):
    path = tmp_path / "embedder.safetensors"
    embedder.save(path)
    venv = _venv(ti_model, None, features="time_invariant_memory")
    model = _ppo(venv, features_extractor_kwargs={"embedder_path": str(path)})
    model.learn(32)
    model.save(tmp_path / "ppo.zip")
    loaded = PPO.load(tmp_path / "ppo.zip", device="cpu")
    obs = venv.reset()
    np.testing.assert_array_equal(
        loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )


def test_embedder_path_needs_memory_features(ti_model, embedder, tmp_path):
    path = tmp_path / "embedder.safetensors"
    embedder.save(path)
    small = _space(features_dim=ti_model.invariant_size - 1)
    with pytest.raises(ValueError, match=r"reads 8 memory units.*has 7.*time_invariant_memory"):
        HiddenParamFeaturesExtractor(small, embedder_path=str(path))
    ti_model.save(tmp_path / "wm.safetensors")
    with pytest.raises(ValueError, match="'TimeInvariantWorldModel' archive, expected"):
        HiddenParamFeaturesExtractor(_space(), embedder_path=str(tmp_path / "wm.safetensors"))
