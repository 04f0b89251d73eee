"""``experiments/features_benefit.py --arms ... rma``: the RMA-style supervised baseline runs in
``--quick`` mode beside blind PPO and the oracle, on the same env-step budget, and stays out of
the default study."""

import pandas as pd
import pytest
from env_helpers import load_experiment, run_experiment


@pytest.fixture(scope="module")
def rma_run(tmp_path_factory):
    """A ``--quick`` run of blind, oracle and rma, seed 0, in this process (no arm uses the
    world models, so nothing is pre-trained)."""
    out = tmp_path_factory.mktemp("rma")
    argv = ["--quick", "--seeds", "0", "--arms", "blind", "oracle", "rma", "--out", str(out)]
    return out, run_experiment("features_benefit", [*argv, "--backend", "serial"])


def test_rma_arm_is_summarised_on_the_same_budget(rma_run):
    out, done = rma_run
    assert done.returncode == 0, done.stderr
    assert not (out / "pretrained").exists()  # no world model was fitted
    summary = pd.read_csv(out / "summary.csv")
    assert set(summary.arm) == {"blind", "oracle", "rma"}
    rma = summary[summary.arm == "rma"]
    assert set(rma.split) == {"train", "interp", "extrap"} and len(rma) == 3 * 2
    # evaluated at the same budgets as the others (half and all of the quick budget)
    steps = {arm: sorted(set(summary[summary.arm == arm].env_steps)) for arm in set(summary.arm)}
    assert steps["rma"] == steps["blind"] == steps["oracle"] == [128, 256]
    assert rma.return_mean.notna().all() and rma.gap_closed.notna().all()
    assert (rma.pretrain_transitions == 0).all()
    # both of its phases counted: it used the env steps a PPO arm uses
    runs = pd.read_csv(out / "runs.csv").set_index("arm")
    assert runs.loc["rma", "env_steps_used"] == runs.loc["blind", "env_steps_used"] == 256
    curves = pd.read_csv(out / "learning_curves.csv")
    assert curves[curves.arm == "rma"].timesteps.max() == 256  # a point from phase 2
    assert "| rma | 1 |" in done.stdout  # in the Markdown table


def test_summarising_the_rma_run_fits_no_world_model(rma_run, tmp_path):
    out, _ = rma_run
    pooled = tmp_path / "pooled"
    argv = ["--quick", "--summarize-from", str(out), "--out", str(pooled)]
    done = run_experiment("features_benefit", argv)
    assert done.returncode == 0, done.stderr
    summary = pd.read_csv(out / "summary.csv")
    pd.testing.assert_frame_equal(pd.read_csv(pooled / "summary.csv"), summary)
    assert not (pooled / "pretrained").exists()


def test_rma_is_not_a_default_arm_and_its_split_is_checked():
    script = load_experiment("features_benefit")
    assert "rma" in script.ALL_ARMS and "rma" not in script.ARMS
    assert "rma" not in script.parse_args([]).arms
    args = script.parse_args(["--quick"])
    assert script.rma_phase1_steps(args) == 128 and script.ppo_env_steps(args) == 256
    defaults = script.parse_args([])  # 300 000 steps: 117 of PPO's 147 rollouts, then phase 2
    assert script.rma_phase1_steps(defaults) == 117 * 2048
    assert script.ppo_env_steps(defaults) == 147 * 2048
    done = run_experiment("features_benefit", ["--arms", "rma", "--rma-phase2-fraction", "1.5"])
    assert done.returncode == 2 and "--rma-phase2-fraction: in (0, 1), got 1.5" in done.stderr
    done = run_experiment("features_benefit", ["--arms", "rma", "--total-timesteps", "2048"])
    assert done.returncode == 2 and "phase 2 needs more" in done.stderr
