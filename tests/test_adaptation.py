"""RMA-style adaptation: the phase-1 observations and extractor, the adaptation module, its
history (cleared at each sub-env's episode start), phase 2 lowering the latent error,
deployment with no labels, save and load, bad input."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from sb3_hiddenparam.sb3 import AdaptationModule, AdaptationTrainer, AdaptationVecEnv
from sb3_hiddenparam.sb3.adaptation import PrivilegedParamsVecEnv, RMAFeaturesExtractor

#: the keys of the wrappers' Dict observations (the documented contract)
OBSERVATION_KEY, PARAMS_KEY = "observation", "hidden_params"
LATENT_KEY, LATENT_GIVEN_KEY = "latent", "latent_given"

ENV_ID = "HP-MountainCar-v0"
#: episode lengths of the two hand-stepped sub-envs (they end at different steps)
EPISODE_STEPS = (3, 5)
BOUNDS = {"gravity_scale": (0.75, 1.25)}
HISTORY = 6


def _venv(env_id: str = ENV_ID, steps=EPISODE_STEPS) -> DummyVecEnv:
    def make(n: int):
        return lambda: gym.make(env_id, max_episode_steps=n)

    venv = DummyVecEnv([make(n) for n in steps])
    venv.seed(0)
    return venv


def _module(kind: str = "conv", history: int = HISTORY, latent_dim: int = 8) -> AdaptationModule:
    """A fresh module for HP-MountainCar-v0's spaces (seeded)."""
    env = gym.make(ENV_ID)
    th.manual_seed(0)
    return AdaptationModule(env.observation_space, env.action_space, latent_dim, history, kind)


@pytest.fixture(scope="module")
def phase1():
    """A phase-1 PPO on HP-MountainCar-v0 (a tiny budget: its encoder is what matters)."""
    venv = PrivilegedParamsVecEnv(make_vec_env(ENV_ID, n_envs=8, seed=0), latent_dim=4)
    kwargs = {"features_extractor_class": RMAFeaturesExtractor}
    model = PPO(
        "MultiInputPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, seed=0,
        policy_kwargs=kwargs, device="cpu",
    )  # fmt: skip
    return model.learn(128)


def test_phase_one_observations_hold_the_normalised_true_parameters():
    venv = PrivilegedParamsVecEnv(_venv(), latent_dim=3)
    assert venv.names == ("gravity_scale",)
    space = venv.observation_space
    assert {key: space[key].shape for key in space} == {
        OBSERVATION_KEY: (2,), PARAMS_KEY: (1,), LATENT_KEY: (3,), LATENT_GIVEN_KEY: (1,),
    }  # fmt: skip

    def expected() -> np.ndarray:  # the prior {0.75, 1, 1.25} onto [-1, 1]
        values = [info["hidden_params"]["gravity_scale"] for info in venv.venv.reset_infos]
        return ((np.array(values) - 1.0) / 0.25)[:, None]

    obs = venv.reset()
    assert obs in space or all(obs[key][0] in space[key] for key in space)
    np.testing.assert_allclose(obs[PARAMS_KEY], expected(), atol=1e-6)
    assert not obs[LATENT_KEY].any() and not obs[LATENT_GIVEN_KEY].any()
    rng = np.random.default_rng(0)
    for step in range(1, 11):
        before = obs[PARAMS_KEY].copy()
        obs, _, dones, infos = venv.step(rng.integers(0, 3, size=2))
        np.testing.assert_allclose(obs[PARAMS_KEY], expected(), atol=1e-6)
        for i in np.flatnonzero(dones):
            final = infos[i]["terminal_observation"]
            assert final[PARAMS_KEY] == pytest.approx(before[i])  # the ended episode's
            assert final[OBSERVATION_KEY].shape == (2,)
        assert list(dones) == [step % n == 0 for n in EPISODE_STEPS]


def test_the_extractor_takes_z_from_the_parameters_or_the_given_estimate():
    space = PrivilegedParamsVecEnv(_venv(), latent_dim=3).observation_space
    extractor = RMAFeaturesExtractor(space, encoder_net_arch=(8,))
    assert extractor.features_dim == 2 + 3 and extractor.latent_dim == 3
    obs = {
        OBSERVATION_KEY: th.randn(4, 2),
        PARAMS_KEY: th.randn(4, 1),
        LATENT_KEY: th.randn(4, 3),
        LATENT_GIVEN_KEY: th.tensor([[0.0], [1.0], [0.0], [1.0]]),
    }
    features = extractor(obs)
    assert features.shape == (4, 5)
    th.testing.assert_close(features[:, :2], obs[OBSERVATION_KEY])
    given = obs[LATENT_GIVEN_KEY][:, 0] > 0
    th.testing.assert_close(features[given, 2:], obs[LATENT_KEY][given])
    th.testing.assert_close(features[~given, 2:], extractor.encode(obs[PARAMS_KEY][~given]))


@pytest.mark.parametrize("kind", ["conv", "gru"])
@pytest.mark.parametrize("history", [1, 6, 50])
def test_module_shapes(kind, history):
    module = _module(kind, history)
    assert module.input_dim == 2 + 3  # the observation and the one-hot action
    z = module(th.randn(7, history, module.input_dim))
    assert z.shape == (7, module.latent_dim)
    np.testing.assert_array_equal(module.encode_actions(np.array([2, 0])), [[0, 0, 1], [1, 0, 0]])


def test_the_history_is_cleared_at_each_sub_env_episode_start():
    module = _module()
    venv = AdaptationVecEnv(_venv(), module, bounds=BOUNDS)
    obs = venv.reset()
    assert obs[LATENT_GIVEN_KEY].tolist() == [[1.0], [1.0]] and not obs[PARAMS_KEY].any()
    rng = np.random.default_rng(0)
    lengths = [1, 1]  # pairs in each sub-env's history
    for step in range(1, 13):
        actions = rng.integers(0, 3, size=2)
        previous = venv.histories.copy()
        obs, _, dones, infos = venv.step(actions)
        for i in range(2):
            history = venv.histories[i]
            if dones[i]:  # only the new episode's first observation, with no action
                lengths[i] = 1
                assert not history[:-1].any() and not history[-1, 2:].any()
                final = infos[i]["terminal_observation"]
                assert final[LATENT_GIVEN_KEY] == 1.0 and final[LATENT_KEY].shape == (8,)
            else:  # the previous pairs moved up by one, the new pair last
                lengths[i] = min(lengths[i] + 1, HISTORY)
                np.testing.assert_array_equal(history[:-1], previous[i, 1:])
                assert history[-1, 2 + actions[i]] == 1.0
            np.testing.assert_array_equal(history[-1, :2], obs[OBSERVATION_KEY][i])
            assert (history.any(axis=1)).sum() == lengths[i], (step, i)
        np.testing.assert_allclose(obs[LATENT_KEY], module.predict(venv.histories), atol=1e-6)
    assert venv.reset() and not venv.histories[:, :-1].any()


def test_phase_two_lowers_the_latent_error(phase1):
    module = _module(history=20, latent_dim=4)
    untrained = copy.deepcopy(module)
    venv = AdaptationVecEnv(make_vec_env(ENV_ID, n_envs=8, seed=1), module)
    trainer = AdaptationTrainer(
        phase1, venv, learning_rate=3e-3, n_steps=100, batch_size=200, seed=0
    )
    assert trainer.learn(8 * 400 - 3) == 8 * 400  # whole vector steps
    assert trainer.num_timesteps == 8 * 400 and len(trainer.losses) == 4
    assert int(module.input_count) == 800  # the first rollout's pairs
    assert trainer.learn(8 * 1600) == 8 * 1600 and trainer.num_timesteps == 8 * 2000
    # a held-out set: other seeds, random actions, the true parameters read as labels
    held_out = AdaptationVecEnv(make_vec_env(ENV_ID, n_envs=8, seed=2), module)
    held_out.read_hidden_params = True
    held_out.reset()
    held_out.action_space.seed(0)
    histories, params = [], []
    for _ in range(300):
        histories.append(held_out.histories.copy())
        params.append(held_out.hidden_params.copy())
        held_out.step(np.array([held_out.action_space.sample() for _ in range(8)]))
    assert set(np.unique(params)) == {-1.0, 0.0, 1.0}  # gravity 0.75, 1, 1.25
    with th.no_grad():
        z = phase1.policy.features_extractor.encode(th.as_tensor(np.concatenate(params)))
    histories = np.concatenate(histories)
    untrained.set_input_statistics(histories[:, -1])  # the same standardisation, untrained

    def error(m: AdaptationModule) -> float:
        return float(((th.as_tensor(m.predict(histories)) - z) ** 2).mean())

    mean_only = float(((z - z.mean(0)) ** 2).mean())  # what the best constant guess scores
    assert error(module) < 0.5 * error(untrained), (error(module), error(untrained))
    assert error(module) < 0.75 * mean_only, (error(module), mean_only)  # it tells them apart


def test_deployment_needs_no_labels_and_works_with_evaluate_policy(phase1, tmp_path):
    module = _module(history=50, latent_dim=4)
    # Gymnasium's own MountainCar: the same spaces, no info["hidden_params"]
    deployed = AdaptationVecEnv(make_vec_env("MountainCar-v0", n_envs=2, seed=0), module, BOUNDS)
    mean, std = evaluate_policy(phase1, deployed, n_eval_episodes=2)
    assert mean == pytest.approx(-200.0) and std >= 0.0
    action, _ = phase1.predict(deployed.reset(), deterministic=True)
    assert action.shape == (2,)
    # inside VecNormalize (the observation key only), and after PPO.save / PPO.load
    normalised = VecNormalize(deployed, norm_obs_keys=[OBSERVATION_KEY], training=False)
    phase1.save(tmp_path / "ppo.zip")
    loaded = PPO.load(tmp_path / "ppo.zip", device="cpu")
    obs = normalised.reset()
    np.testing.assert_array_equal(
        loaded.predict(obs, deterministic=True)[0], phase1.predict(obs, deterministic=True)[0]
    )


@pytest.mark.parametrize("kind", ["conv", "gru"])
def test_save_load_round_trip(kind, tmp_path):
    module = _module(kind)
    module.set_input_statistics(np.random.default_rng(0).normal(size=(30, module.input_dim)))
    module.save(tmp_path / "module.safetensors")
    loaded = AdaptationModule.load(tmp_path / "module.safetensors")
    assert (loaded.kind, loaded.history, loaded.latent_dim) == (kind, HISTORY, 8)
    histories = np.random.default_rng(1).normal(size=(5, HISTORY, module.input_dim))
    np.testing.assert_array_equal(loaded.predict(histories), module.predict(histories))
    assert loaded.action_space == module.action_space
    (tmp_path / "bad.safetensors").write_bytes(b"not an archive")
    with pytest.raises(ValueError, match="not a readable"):
        AdaptationModule.load(tmp_path / "bad.safetensors")


def test_bad_input_errors_name_the_field():
    with pytest.raises(ValueError, match=r"history must be an integer >= 1, got 0"):
        _module(history=0)
    with pytest.raises(ValueError, match=r"kind must be one of \('conv', 'gru'\), got 'lstm'"):
        _module(kind="lstm")
    with pytest.raises(
        TypeError,
        match=r"venv must be a stable_baselines3 VecEnv \(make_vec_env\(...\)\), got TimeLimit",
    ):
        PrivilegedParamsVecEnv(gym.make(ENV_ID))
    with pytest.raises(ValueError, match="latent_dim must be an integer >= 1, got 0"):
        PrivilegedParamsVecEnv(_venv(), latent_dim=0)
    # Gymnasium's MountainCar has no prior to take the bounds from, and no hidden_params
    with pytest.raises(TypeError, match=r"bounds must be a dict .*got None"):
        PrivilegedParamsVecEnv(_venv("MountainCar-v0"))
    no_labels = PrivilegedParamsVecEnv(_venv("MountainCar-v0"), bounds=BOUNDS)
    with pytest.raises(ValueError, match=r"infos\[0\]\['hidden_params'\] must be a dict with "
                       r"the keys \['gravity_scale'\], got None"):  # fmt: skip
        no_labels.reset()
    wrong = PrivilegedParamsVecEnv(_venv(), bounds={"mass": (0.0, 1.0)})
    with pytest.raises(ValueError, match=r"the keys \['mass'\], got \{'gravity_scale'"):
        wrong.reset()
    with pytest.raises(ValueError, match=r"the venv's \(observation size, action size\) is "
                       r"\(14, 4\), but the module was built for \(2, 3\)"):  # fmt: skip
        AdaptationVecEnv(make_vec_env("HP-UAVHover-v0", n_envs=1), _module())
    with pytest.raises(TypeError, match="module must be a AdaptationModule, got str"):
        AdaptationVecEnv(_venv(), "module")
    box = gym.spaces.Box(-1, 1, (3,))
    with pytest.raises(TypeError, match="RMAFeaturesExtractor needs a Dict observation space"):
        RMAFeaturesExtractor(box)
    blind = PPO("MlpPolicy", make_vec_env(ENV_ID, n_envs=1), n_steps=8, batch_size=8)
    deployed = AdaptationVecEnv(_venv(), _module())
    with pytest.raises(TypeError, match=r"model.policy.pi_features_extractor must be a "
                       "RMAFeaturesExtractor, got FlattenExtractor"):  # fmt: skip
        AdaptationTrainer(blind, deployed)


def test_trainer_refuses_a_venv_without_the_module_or_another_latent_size(phase1):
    with pytest.raises(TypeError, match="venv must hold an AdaptationVecEnv"):
        AdaptationTrainer(phase1, _venv())
    other = AdaptationVecEnv(_venv(), _module())  # latent_dim 8, the policy's z has 4
    with pytest.raises(ValueError, match="the module's latent_dim is 8, the policy's z has 4"):
        AdaptationTrainer(phase1, other)
    trainer = AdaptationTrainer(phase1, AdaptationVecEnv(_venv(), _module(latent_dim=4)))
    with pytest.raises(ValueError, match="total_timesteps must be an integer >= 1, got 0"):
        trainer.learn(0)
