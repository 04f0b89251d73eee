"""``experiments/oracle_gap.py --quick``: the blind-vs-oracle study runs end to end in seconds,
writes its CSVs and prints its table; the oracle wrapper appends the true hidden parameter."""

import csv
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from env_helpers import ROOT, load_experiment

import gym_hp_envs  # noqa: F401

SCRIPT = ROOT / "experiments" / "oracle_gap.py"


def test_oracle_wrapper_appends_the_hidden_parameter():
    oracle_gap = load_experiment("oracle_gap")
    env = oracle_gap.AppendHiddenParam(gym.make("HP-UAVHover-v0"), "payload_mass")
    assert env.observation_space.shape == (15,)
    obs, info = env.reset(seed=0, options={"hidden_params": {"payload_mass": 0.375}})
    assert obs[-1] == np.float32(0.375) == np.float32(info["hidden_params"]["payload_mass"])
    assert env.observation_space.contains(obs)
    obs, *_ = env.step(env.action_space.sample())
    assert obs[-1] == np.float32(0.375)
    env.close()


def test_quick_mode_runs_and_writes_its_csvs(tmp_path):
    out = tmp_path / "gap"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    assert "oracle - blind" in done.stdout and "training values" in done.stdout
    for name in ("episodes.csv", "summary.csv", "runs.csv"):
        assert (out / name).is_file(), name
    with Path(out / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert {row["arm"] for row in rows} == {"blind", "oracle"}
    assert {row["split"] for row in rows} == {"train", "interp", "extrap"}
