"""HiddenParamVecNormalize: the flat layout normalised as the Dict layout's observation key, the
features passed through, SB3's machinery (PPO, EvalCallback's sync), save and load without
pickle, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from sb3_hiddenparam.io import archive_kind
from sb3_hiddenparam.sb3 import (
    FEATURES_KEY,
    OBSERVATION_KEY,
    HiddenParamVecEnv,
    HiddenParamVecNormalize,
)

ENV_ID = "HP-MountainCar-v0"
TINY_PPO = {"n_steps": 16, "batch_size": 32, "n_epochs": 1, "seed": 0, "device": "cpu"}


def _wrapped(ti_model, embedder, layout: str, n_envs: int = 2) -> HiddenParamVecEnv:
    venv = make_vec_env(ENV_ID, n_envs=n_envs, seed=0, env_kwargs={"max_episode_steps": 20})
    return HiddenParamVecEnv(venv, ti_model, embedder, observation_layout=layout)


def _steps(venv: VecEnv, n: int = 30) -> list:
    actions = np.random.default_rng(3).integers(0, 3, size=(n, venv.num_envs))
    out = [venv.reset()]
    for action in actions:
        obs, _, dones, infos = venv.step(action)
        out.append((obs, dones, infos, venv.get_original_obs()))
    return out


def test_flat_layout_is_the_dict_layout_with_the_features_raw(ti_model, embedder):
    flat = HiddenParamVecNormalize(_wrapped(ti_model, embedder, "flat"))
    advised = VecNormalize(_wrapped(ti_model, embedder, "dict"), norm_obs_keys=[OBSERVATION_KEY])
    assert HiddenParamVecNormalize(_wrapped(ti_model, embedder, "dict")).norm_obs_keys == [
        OBSERVATION_KEY
    ]
    width = flat.features_layout.observation_dim
    first_flat, *rest_flat = _steps(flat)
    first_dict, *rest_dict = _steps(advised)
    np.testing.assert_allclose(first_flat[:, :width], first_dict[OBSERVATION_KEY], atol=1e-6)
    ended = 0
    for (obs, dones, infos, raw), (expected, _, expected_infos, _) in zip(
        rest_flat, rest_dict, strict=True
    ):
        assert obs.dtype == np.float32
        np.testing.assert_allclose(obs[:, :width], expected[OBSERVATION_KEY], atol=1e-6)
        np.testing.assert_array_equal(obs[:, width:], expected[FEATURES_KEY])  # raw
        np.testing.assert_array_equal(raw[:, width:], obs[:, width:])
        for i in np.flatnonzero(dones):
            terminal = infos[i]["terminal_observation"]
            want = expected_infos[i]["terminal_observation"]
            np.testing.assert_allclose(terminal[:width], want[OBSERVATION_KEY], atol=1e-6)
            np.testing.assert_array_equal(terminal[width:], want[FEATURES_KEY])
            ended += 1
    assert ended >= 2  # the terminal observations were checked
    # unnormalize_obs undoes all but the clipping (the statistics are those of the last step)
    obs, _, _, raw = rest_flat[-1]
    inside = np.abs(obs) < flat.clip_obs
    np.testing.assert_allclose(flat.unnormalize_obs(obs)[inside], raw[inside], atol=1e-5)


def test_ppo_and_eval_callback_sync(ti_model, embedder, tmp_path):
    train = HiddenParamVecNormalize(_wrapped(ti_model, embedder, "flat"))
    evaluation = HiddenParamVecNormalize(
        _wrapped(ti_model, embedder, "flat", n_envs=1), training=False, norm_reward=False
    )
    callback = EvalCallback(
        evaluation, eval_freq=16, n_eval_episodes=2, log_path=str(tmp_path), verbose=0
    )
    PPO("MlpPolicy", train, **TINY_PPO).learn(64, callback=callback)
    assert len(callback.evaluations_results) == 2
    np.testing.assert_array_equal(evaluation.obs_rms.mean, train.obs_rms.mean)


@pytest.mark.parametrize("layout", ["flat", "dict"])
def test_save_load_round_trip_without_pickle(ti_model, embedder, tmp_path, layout):
    normalize = HiddenParamVecNormalize(
        _wrapped(ti_model, embedder, layout), clip_obs=5.0, gamma=0.9
    )
    _steps(normalize)
    path = tmp_path / "vec_normalize.safetensors"
    normalize.save(path)
    assert archive_kind(path) == "HiddenParamVecNormalize"
    loaded = HiddenParamVecNormalize.load(path, _wrapped(ti_model, embedder, layout))
    assert (loaded.clip_obs, loaded.gamma, loaded.norm_obs_keys) == (
        5.0,
        0.9,
        normalize.norm_obs_keys,
    )
    stats, loaded_stats = normalize.obs_rms, loaded.obs_rms
    if layout == "dict":
        stats, loaded_stats = stats[OBSERVATION_KEY], loaded_stats[OBSERVATION_KEY]
    np.testing.assert_array_equal(loaded_stats.mean, stats.mean)
    np.testing.assert_array_equal(loaded_stats.var, stats.var)
    assert loaded_stats.count == stats.count
    assert loaded.ret_rms.var == normalize.ret_rms.var
    obs = normalize.get_original_obs()
    normalised = normalize.normalize_obs(obs)
    again = loaded.normalize_obs(obs)
    if layout == "dict":
        normalised, again = normalised[OBSERVATION_KEY], again[OBSERVATION_KEY]
    np.testing.assert_array_equal(again, normalised)
    # the other layout is refused, naming both
    other = "dict" if layout == "flat" else "flat"
    with pytest.raises(ValueError, match=f"kind='{layout}'.*kind='{other}'"):
        HiddenParamVecNormalize.load(path, _wrapped(ti_model, embedder, other))


def test_bad_input(ti_model, embedder, tmp_path):
    bare = make_vec_env(ENV_ID, n_envs=1, seed=0)
    with pytest.raises(ValueError, match=r"needs a HiddenParamVecEnv inside it, got DummyVecEnv"):
        HiddenParamVecNormalize(bare)
    with pytest.raises(ValueError, match="sets norm_obs_keys"):
        HiddenParamVecNormalize(_wrapped(ti_model, embedder, "dict"), norm_obs_keys=["x"])
    # found through other wrappers
    inner = VecNormalize(_wrapped(ti_model, embedder, "flat"), norm_obs=False)
    assert HiddenParamVecNormalize(inner).features_layout.kind == "flat"
    wrong = tmp_path / "wrong.safetensors"
    wrong.write_bytes(b"not an archive")
    with pytest.raises(ValueError):
        HiddenParamVecNormalize.load(wrong, _wrapped(ti_model, embedder, "flat"))
