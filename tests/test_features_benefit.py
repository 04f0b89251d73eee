"""``experiments/features_benefit.py``: the six-arm PPO study runs end to end in ``--quick``
mode (a tiny pre-training run, every arm through its own wrappers, two evaluation budgets),
and its statistics (IQM with a stratified-bootstrap interval, the fraction of the oracle gap
closed) are right on scores whose answers are known."""

import numpy as np
import pandas as pd
import pytest
from env_helpers import copy_run, load_experiment, run_experiment


def test_iqm_interval_on_known_scores():
    script = load_experiment("features_benefit")
    rng = np.random.default_rng(0)
    scores = np.array([[0.0, 10.0], [1.0, 11.0], [2.0, 12.0], [100.0, 13.0]])  # 4 runs, 2 tasks
    iqm, low, high = script.iqm_interval(scores, 500, rng)
    # the middle half of the 8 scores (2, 10, 11, 12): the outlier 100 and 0, 1, 13 trimmed
    assert iqm == pytest.approx(np.mean([2.0, 10.0, 11.0, 12.0]))
    assert low <= iqm <= high
    constant = np.full((3, 4), 7.0)
    assert script.iqm_interval(constant, 100, rng) == (7.0, 7.0, 7.0)


def test_gap_closed_on_known_scores():
    script = load_experiment("features_benefit")
    rng = np.random.default_rng(0)
    scores = {
        "blind": np.array([[10.0, 10.0], [12.0, 12.0]]),
        "oracle": np.array([[30.0, 30.0], [32.0, 32.0]]),
        "ours": np.array([[20.0, 20.0], [22.0, 22.0]]),
    }
    point, low, high = script.gap_closed(scores, "ours", 300, rng)
    assert point == pytest.approx(0.5)
    assert low <= 0.5 <= high
    assert script.gap_closed(scores, "oracle", 50, rng)[0] == pytest.approx(1.0)
    assert script.gap_closed(scores, "blind", 50, rng)[0] == pytest.approx(0.0)


def test_unknown_arm_is_refused():
    done = run_experiment("features_benefit", ["--arms", "blind", "psychic"])
    assert done.returncode == 2 and "unknown ['psychic']" in done.stderr


@pytest.fixture(scope="module")
def benefit(tmp_path_factory):
    """The default arms' ``--quick`` run: its folder (with the tiny pre-training run in
    ``pretrained/``) and how it finished."""
    out = tmp_path_factory.mktemp("benefit")
    return out, run_experiment("features_benefit", ["--quick", "--out", str(out)])


def test_quick_mode_runs_every_arm_and_writes_its_report(benefit, tmp_path):
    out, done = benefit
    assert done.returncode == 0, done.stderr
    assert "gap closed" in done.stdout and "IQM" in done.stdout
    assert "| ours_normalised |" not in done.stdout  # a default run has the six arms
    assert "as a Markdown table" in done.stdout and "| recurrent_ppo | 2 |" in done.stdout
    for name in ("episodes.csv", "summary.csv", "runs.csv", "learning_curves.csv"):
        assert (out / name).is_file(), name
    assert (out / "learning_curves.png").stat().st_size > 10_000
    summary = pd.read_csv(out / "summary.csv")
    arms = {"blind", "oracle", "frame_stack", "recurrent_ppo", "ours", "baseline_memory"}
    assert set(summary.arm) == arms
    assert set(summary.split) == {"train", "interp", "extrap"}
    assert sorted(set(summary.env_steps)) == [128, 256]  # half and all of the quick budget
    assert len(summary) == 6 * 3 * 2
    by_arm = summary.set_index(["env_steps", "split", "arm"])
    for env_steps in (128, 256):
        for split in ("train", "interp", "extrap"):
            assert by_arm.loc[(env_steps, split, "blind"), "gap_closed"] == pytest.approx(0.0)
            assert by_arm.loc[(env_steps, split, "oracle"), "gap_closed"] == pytest.approx(1.0)
    # the pre-training column: only the arms that use the world models have one
    pretrained = summary[summary.pretrain_transitions > 0].arm
    assert set(pretrained) == {"ours", "baseline_memory"}
    episodes = pd.read_csv(out / "episodes.csv")
    # 2 seeds x 6 arms x 2 budgets x 4 values (2 training, 1 interpolated, 1 extrapolated)
    # x 2 episodes
    assert len(episodes) == 2 * 6 * 2 * 4 * 2
    assert set(episodes.value) == {0.0, 0.5, 0.0625, 0.6}
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 12 and (runs.train_s > 0).all()
    # pooling the run's folder into another gives the same summary
    pooled = tmp_path / "pooled"
    table_csv = tmp_path / "table.csv"
    argv = ["--quick", "--summarize-from", str(out), "--out", str(pooled)]
    again = run_experiment("features_benefit", [*argv, "--table-csv", str(table_csv)])
    assert again.returncode == 0, again.stderr
    pd.testing.assert_frame_equal(pd.read_csv(pooled / "summary.csv"), summary)
    # the Markdown table's rows, with each arm's slope, whether it flattened, its seconds
    table = pd.read_csv(table_csv, keep_default_na=False)
    assert set(table.arm) == arms
    extra = ["slope, last 20 % (per 100 k steps)", "flattened", "train s per run"]
    assert list(table.columns[-3:]) == extra
    # (the quick curves have one point in their last 20 %: no slope)
    assert set(table.flattened) <= {"yes", "no", ""} and (table["train s per run"] != "").all()
    assert "training: AUC IQM [95 % CI]" in table.columns
    seeds = pd.read_csv(tmp_path / "table_seeds.csv")  # each seed's final return per split
    assert len(seeds) == 12 and set(seeds.arm) == arms and set(seeds.seed) == {0, 1}
    final = episodes[(episodes.env_steps == 256) & (episodes.split == "extrap")]
    ours0 = final[(final.arm == "ours") & (final.seed == 0)]["return"].mean()
    row = seeds[(seeds.arm == "ours") & (seeds.seed == 0)].iloc[0]
    assert row["extrapolated: return"] == pytest.approx(round(ours0, 1))
    assert "| " + " | ".join(map(str, table.iloc[0, :-3])) + " |" in again.stdout
    assert not (pooled / "pretrained").exists()  # summarising fits nothing


def test_curve_slopes_on_known_curves():
    script = load_experiment("features_benefit")
    steps = np.arange(0, 100_001, 10_000)
    curves = pd.DataFrame(
        [
            {"arm": arm, "seed": seed, "timesteps": t, "return": r}
            for seed in (0, 1)
            for t in steps
            for arm, r in (
                ("rising", 10 + (2 + seed) * t / 1e5),
                ("flat", 5.0),
                ("steep", 100 * t / 1e5 + seed),
            )
        ]
    )
    slopes = script.curve_slopes(curves)  # per 100 k steps, over the last 20 %
    assert slopes.loc["rising", "mean"] == pytest.approx(2.5)
    assert slopes.loc["rising", "std"] == pytest.approx(np.std([2.0, 3.0], ddof=1))
    assert slopes.loc["flat", "mean"] == pytest.approx(0.0, abs=1e-9)
    # flattened: the rise over the last 20 % within the seeds' spread there
    assert slopes.loc["flat", "flattened"] and slopes.loc["rising", "flattened"]  # 0.5 <= 0.64
    assert not slopes.loc["steep", "flattened"]  # a rise of 20 against a spread of 0.7


def test_position_integral_sums_the_error_clips_and_restarts_at_reset():
    import gymnasium as gym

    script = load_experiment("features_benefit")
    env = script.AppendPositionIntegral(gym.make("HP-UAVHover-v0"), limit=0.1)
    assert env.observation_space.shape == (17,)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (17,) and np.all(obs[-3:] == 0)
    expected = np.zeros(3)
    for _ in range(40):
        obs, *_ = env.step(np.zeros(4, dtype=np.float32))
        expected = np.clip(expected + (obs[:3] - (0.0, 0.0, 10.0)) * 0.1, -0.1, 0.1)
        np.testing.assert_allclose(obs[-3:], expected, atol=1e-6)
        assert obs in env.observation_space
    assert np.abs(expected).max() == pytest.approx(0.1)  # the drift reached the clip
    obs, _ = env.reset(seed=1)
    assert np.all(obs[-3:] == 0)


def test_quick_mode_runs_the_diagnosis_arms(benefit, tmp_path):
    out = tmp_path / "diagnosis"
    copy_run(benefit[0] / "pretrained", out / "pretrained")  # its world models: not fitted again
    arms = ["blind", "oracle", "blind_integral", "oracle_integral", "ours_recurrent"]
    arms += ["oracle_deep", "ours_deep", "ours_flat"]
    argv = ["--quick", "--seeds", "0", "--out", str(out), "--arms", *arms]
    # in this process: the default arms' run above takes the runner's local processes
    done = run_experiment("features_benefit", [*argv, "--backend", "serial"])
    assert done.returncode == 0, done.stderr
    summary = pd.read_csv(out / "summary.csv")
    assert set(summary.arm) == set(arms)
    pretrained = set(summary[summary.pretrain_transitions > 0].arm)
    assert pretrained == {"ours_recurrent", "ours_deep", "ours_flat"}
    # every Dict-layout feature arm but the two normalisation diagnoses keeps its features out
    # of VecNormalize (and rma its true parameter, estimate and flag); ours_flat keeps them out
    # with HiddenParamVecNormalize
    assert set(load_experiment("features_benefit").NORM_OBS_KEYS) == {
        "ours", "baseline_memory", "ours_recurrent", "ours_deep", "baseline_memory_deep", "rma",
    }  # fmt: skip


def test_gap_reference_must_name_two_arms():
    done = run_experiment("features_benefit", ["--gap-reference", "blind_deep"])
    assert done.returncode == 2 and "--gap-reference: two arms" in done.stderr
    script = load_experiment("features_benefit")
    rng = np.random.default_rng(0)
    scores = {
        "blind_deep": np.array([[10.0], [10.0]]),
        "oracle_deep": np.array([[20.0], [20.0]]),
        "ours_deep": np.array([[25.0], [25.0]]),
    }
    reference = ("blind_deep", "oracle_deep")
    assert script.gap_closed(scores, "ours_deep", 20, rng, reference)[0] == pytest.approx(1.5)


def test_a_rerun_keeps_the_finished_runs_and_refuses_other_settings(tmp_path):
    out = tmp_path / "resumed"
    argv = ["--quick", "--seeds", "0", "--out", str(out), "--backend", "serial"]
    first = run_experiment("features_benefit", [*argv, "--arms", "blind"])
    assert first.returncode == 0, first.stderr
    blind = pd.read_csv(out / "episodes.csv")
    again = run_experiment("features_benefit", [*argv, "--arms", "blind", "oracle"])
    assert again.returncode == 0, again.stderr
    assert "kept 1 finished runs" in again.stdout
    assert "blind seed 0: trained" not in again.stdout  # only oracle trained
    assert "oracle seed 0: trained" in again.stdout
    runs = pd.read_csv(out / "runs.csv")
    assert sorted(runs.arm) == ["blind", "oracle"]
    episodes = pd.read_csv(out / "episodes.csv")
    pd.testing.assert_frame_equal(episodes[episodes.arm == "blind"], blind)  # kept as it was
    assert set(pd.read_csv(out / "summary.csv").arm) == {"blind", "oracle"}
    summary = pd.read_csv(out / "summary.csv")
    only = run_experiment("features_benefit", ["--quick", "--summarize-only", "--out", str(out)])
    assert only.returncode == 0, only.stderr  # the folder's runs summarised again, alike
    pd.testing.assert_frame_equal(pd.read_csv(out / "summary.csv"), summary)
    other = run_experiment("features_benefit", [*argv, "--learning-rate", "0.001"])
    assert other.returncode != 0
    assert "learning_rate was 0.0003, now 0.001" in other.stderr


def test_the_pendulum_task_runs_with_its_values_and_angle_error(tmp_path):
    out = tmp_path / "pendulum"
    argv = ["--task", "pendulum_length", "--quick", "--arms", "blind", "oracle", "--seeds", "0"]
    done = run_experiment("features_benefit", [*argv, "--backend", "serial", "--out", str(out)])
    assert done.returncode == 0, done.stderr
    assert "task pendulum_length" in done.stdout
    episodes = pd.read_csv(out / "episodes.csv")
    # the task's lengths (quick: the ends of the training ones, one of each other split)
    assert set(episodes.value) == {0.5, 1.5, 0.625, 0.4}
    assert episodes.steady_error.between(0.0, np.pi).all()  # radians from upright
    assert set(pd.read_csv(out / "summary.csv").arm) == {"blind", "oracle"}
