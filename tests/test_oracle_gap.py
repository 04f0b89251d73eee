"""``experiments/oracle_gap.py --quick``: the blind-vs-oracle study runs end to end in seconds,
writes its CSVs and prints its table; the oracle wrapper (``gym_hp_envs.wrappers``) appends
the true hidden parameters."""

import csv
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import run_experiment

import gym_hp_envs
from gym_hp_envs.uav import PHYSICAL_LIMITS
from gym_hp_envs.wrappers import AppendHiddenParams


def test_oracle_wrapper_appends_the_hidden_parameter():
    env = AppendHiddenParams(gym.make("HP-UAVHover-v0"), "payload_mass", PHYSICAL_LIMITS)
    assert env.observation_space.shape == (15,)
    inner = env.env.observation_space
    np.testing.assert_array_equal(env.observation_space.low, [*inner.low, 0.0])  # the limits
    np.testing.assert_array_equal(env.observation_space.high, [*inner.high, 2.0])
    obs, info = env.reset(seed=0, options={"hidden_params": {"payload_mass": 0.375}})
    assert obs[-1] == np.float32(0.375) == np.float32(info["hidden_params"]["payload_mass"])
    assert env.observation_space.contains(obs)
    obs, *_ = env.step(env.action_space.sample())
    assert obs[-1] == np.float32(0.375)
    names = gym_hp_envs.observation_names(env)  # the wrapper names the entry it appends
    assert len(names) == 15 and names[-1] == "true payload_mass"
    assert gym_hp_envs.observation_units(env)[-1] == ""
    env.close()


def test_oracle_wrapper_with_several_parameters_unbounded():
    options = {"hidden_params": {"puck_mass": 0.3, "table_friction": 0.07}}
    env = AppendHiddenParams(gym.make("HP-PuckPush-v0"), ["table_friction", "puck_mass"])
    assert env.observation_space.shape == (12,)
    assert np.all(np.isinf(env.observation_space.low[-2:]))  # no bounds given
    assert np.all(np.isinf(env.observation_space.high[-2:]))
    obs, _ = env.reset(seed=0, options=options)
    np.testing.assert_array_equal(obs[-2:], np.float32([0.07, 0.3]))  # in the order given
    assert env.observation_space.contains(obs)
    assert gym_hp_envs.observation_names(env)[-2:] == ("true table_friction", "true puck_mass")
    with pytest.raises(ValueError, match="names must be"):
        AppendHiddenParams(gym.make("HP-PuckPush-v0"), [])
    with pytest.raises(TypeError, match="1-D Box"):
        AppendHiddenParams(gym.make("Blackjack-v1"), "x")


def test_oracle_wrapper_reads_the_values_of_a_hidden_params_wrapper():
    """On a standard env the values live on ``HiddenParams``, not on the env itself."""
    env = AppendHiddenParams(gym.make("HP-Pendulum-v0"), "length")
    obs, info = env.reset(seed=0, options={"hidden_params": {"length": 1.25}})
    assert obs.shape == (4,) and obs[-1] == np.float32(1.25)
    obs, *_ = env.step(env.action_space.sample())
    assert obs[-1] == np.float32(1.25) == np.float32(info["hidden_params"]["length"])
    env.close()


def test_quick_mode_runs_and_writes_its_csvs(tmp_path):
    out = tmp_path / "gap"
    done = run_experiment("oracle_gap", ["--quick", "--out", str(out)])
    assert done.returncode == 0, done.stderr
    assert "oracle - blind" in done.stdout and "training values" in done.stdout
    for name in ("episodes.csv", "summary.csv", "runs.csv"):
        assert (out / name).is_file(), name
    with Path(out / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert {row["arm"] for row in rows} == {"blind", "oracle"}
    assert {row["split"] for row in rows} == {"train", "interp", "extrap"}
