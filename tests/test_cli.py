import contextlib
import io
import json
import os
import shutil
import stat
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from env_helpers import run_script
from safetensors.numpy import load_file

import sb3_hiddenparam.pipeline.run as run_module
from sb3_hiddenparam import (
    RecurrentWorldModel,
    TimeInvariantWorldModel,
    collect_trajectories,
)
from sb3_hiddenparam.analysis import FEATURE_SETS, evaluate_hidden_param_estimation
from sb3_hiddenparam.analysis.state_effects import (
    state_effects,
    summarize_state_effects,
)
from sb3_hiddenparam.models import MLPWorldModel
from sb3_hiddenparam.pipeline import (
    EXPLAIN_FILES,
    QUICK_OVERRIDES,
    STATELESS_MODEL,
    RunFolder,
    datasets,
    default_config,
    load_run,
    run_pipeline,
)
from sb3_hiddenparam.pipeline.cli import _parse_env_kwargs, main

ENV_ID = "HP-MountainCar-v0"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MODELS = (
    "baseline_world_model",
    "time_invariant_world_model",
    "embedder",
    "mlp_world_model_seed0",  # the quick budget's two stateless models
    "mlp_world_model_seed1",
    "told_world_model",  # the stateless model told the parameters ("can this be learned")
)


def run_cli(argv: list[str]):
    """Run ``hp-analyze`` in-process; return (exit code, stdout, the PipelineResult or None)."""
    captured = []

    def capture(*args, **kwargs):
        captured.append(run_pipeline(*args, **kwargs))
        return captured[-1]

    stdout = io.StringIO()
    with pytest.MonkeyPatch.context() as patch, contextlib.redirect_stdout(stdout):
        patch.setattr(run_module, "run_pipeline", capture)
        code = main(argv)
    return code, stdout.getvalue(), captured[0] if captured else None


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    code, stdout, result = run_cli(
        ["run", "--env", ENV_ID, "--out", str(out), "--quick", "--no-progress"]
    )
    return code, stdout, result, out


def test_quick_run_succeeds(quick_run):
    code, stdout, result, out = quick_run
    assert code == 0
    assert result is not None and result.out_dir == out
    assert "Report written to" in stdout
    for name in FEATURE_SETS:
        assert name in stdout


def test_quick_run_writes_the_report_folder(quick_run):
    _, _, _, out = quick_run
    for name in (
        "results.csv",
        "results_per_seed.csv",
        "accuracy.png",
        "report.md",
        "config.json",
        "training_history.csv",
        "report.html",
        *(name for name in EXPLAIN_FILES if name != "parameter_gains.csv"),  # several only
    ):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert sorted(p.name for p in (out / "models").iterdir()) == sorted(
        f"{name}.safetensors" for name in MODELS
    )
    assert not list(out.rglob("*.tmp*"))  # no leftovers of the atomic writes
    assert not (out / "checkpoints").exists()  # a finished run removes its checkpoints
    png = (out / "accuracy.png").read_bytes()
    assert png[:8] == PNG_MAGIC and len(png) > 1000


def test_report_files_have_default_permissions(quick_run):
    """The report is written atomically, but its files get the mode a plain open() gives."""
    _, _, _, out = quick_run
    reference = out / "reference.txt"
    reference.write_text("x")
    try:
        expected = stat.S_IMODE(reference.stat().st_mode)
        for path in [out / "report.md", out / "results.csv", out / "models/embedder.safetensors"]:
            mode = stat.S_IMODE(path.stat().st_mode)
            assert mode == expected, f"{path.name}: mode {mode:o}, expected {expected:o}"
    finally:
        reference.unlink()


def test_report_markdown(quick_run):
    _, _, _, out = quick_run
    report = (out / "report.md").read_text()
    assert report.startswith(f"# Hidden-parameter analysis: {ENV_ID}")
    for name in FEATURE_SETS:
        assert name in report
    assert "gravity_scale" in report and "accuracy.png" in report
    assert "Seed: 0." in report
    assert "## Package versions" in report
    for package in ("torch", "gymnasium", "stable-baselines3", "numpy"):
        assert package in report and metadata.version(package) in report


def test_config_json(quick_run):
    _, _, result, out = quick_run
    meta = json.loads((out / "config.json").read_text())
    assert meta["config"] == result.config.to_dict()
    assert meta["config"]["seed"] == 0 and meta["config"]["env_id"] == ENV_ID
    for key, value in QUICK_OVERRIDES.items():
        assert meta["config"][key] == value
    assert meta["parameter"] == "gravity_scale"
    assert meta["task"] == {"kind": "classification", "classes": [0.75, 1.0, 1.25]}
    assert meta["versions"]["torch"] == metadata.version("torch")
    assert meta["data"]["n_trajectories"] == QUICK_OVERRIDES["n_train"]
    assert set(meta["timings_s"]) >= {
        "collect",
        "fit_world_models",
        "fit_embedder",
        "evaluate",
        "total",
    }


def test_results_csv(quick_run):
    _, _, result, out = quick_run
    summary = pd.read_csv(out / "results.csv")
    n_steps = QUICK_OVERRIDES["horizon"] + 1
    assert len(summary) == 3 * n_steps
    assert list(summary["features"].unique()) == list(FEATURE_SETS)
    np.testing.assert_array_equal(summary["n_seeds"], QUICK_OVERRIDES["n_eval_seeds"])
    np.testing.assert_allclose(summary["mean"], result.summary["mean"])
    per_seed = pd.read_csv(out / "results_per_seed.csv")
    assert list(per_seed.columns) == ["seed", "parameter", "features", "step", "metric", "value"]
    assert len(per_seed) == QUICK_OVERRIDES["n_eval_seeds"] * 3 * n_steps
    np.testing.assert_allclose(per_seed["value"], result.results["value"])


def test_training_history_csv(quick_run):
    _, _, _, out = quick_run
    history = pd.read_csv(out / "training_history.csv")
    assert {"epoch", "train_loss", "val_loss", "model"} <= set(history.columns)
    counts = history["model"].value_counts()
    assert dict(counts) == {"Baseline": 2, "Time-Invariant": 2}


@pytest.fixture(scope="module")
def loaded_models(quick_run):
    _, _, _, out = quick_run
    return RunFolder(out).load_models()


def test_saved_models_reproduce_the_memories(quick_run, loaded_models):
    _, _, result, _ = quick_run
    baseline, time_invariant, embedder = loaded_models
    assert not baseline.time_invariant and time_invariant.time_invariant
    assert type(baseline) is RecurrentWorldModel  # the baseline's honest name, in its archive
    assert type(time_invariant) is TimeInvariantWorldModel
    data = collect_trajectories(ENV_ID, 8, 6, seed=123, progress_bar=False)
    np.testing.assert_array_equal(baseline.memory(data), result.baseline.memory(data))
    memory = time_invariant.memory(data)
    np.testing.assert_array_equal(memory, result.time_invariant.memory(data))
    np.testing.assert_array_equal(embedder.transform(memory), result.embedder.transform(memory))


def test_saved_models_reproduce_the_results(quick_run, loaded_models):
    _, _, result, out = quick_run
    config = result.config
    again = evaluate_hidden_param_estimation(
        datasets.evaluation_sets(config),
        loaded_models,
        n_labelled=config.n_labelled,
        n_neighbors=config.n_neighbors,
        probe=config.probe,
        progress_bar=False,
    )
    per_seed = pd.read_csv(out / "results_per_seed.csv")
    pd.testing.assert_frame_equal(again.drop(columns="value"), per_seed.drop(columns="value"))
    np.testing.assert_allclose(again["value"], per_seed["value"], rtol=0, atol=1e-12)


def test_quick_run_with_a_continuous_prior(tmp_path):
    kwargs = 'hidden_param_range={"gravity_scale": [0.5, 1.5]}'
    argv = ["run", "--env", ENV_ID, "--out", str(tmp_path), "--quick", "--no-progress"]
    code, _, result = run_cli([*argv, "--seed", "3", "--env-kwargs", kwargs])
    assert code == 0
    assert result.config.env_kwargs == {"hidden_param_range": {"gravity_scale": [0.5, 1.5]}}
    assert (tmp_path / "error.png").read_bytes()[:8] == PNG_MAGIC
    assert not (tmp_path / "accuracy.png").exists()
    report = (tmp_path / "report.md").read_text()
    assert "(regression)" in report and "Seed: 3." in report
    assert set(result.results["metric"]) == {"normalised_mae"}


def test_module_help():
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "sb3_hiddenparam", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=Path(__file__).parent,
    )
    assert proc.returncode == 0, proc.stderr
    assert "hp-analyze" in proc.stdout and "run" in proc.stdout


def test_run_help(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--help"])
    assert exit_info.value.code == 0
    help_text = capsys.readouterr().out
    options = ("--env", "--out", "--seed", "--quick", "--env-kwargs", "--set", "--resume")
    for option in (*options, "--no-progress"):
        assert option in help_text


def test_module_env_id(tmp_path, capsys, monkeypatch):
    """``module:EnvId`` works as in gymnasium.make: the module is imported, the id kept."""
    configs = []

    def stub(config, out_dir, **kwargs):
        configs.append(config)
        raise ValueError("stopped before any work")

    monkeypatch.setattr(run_module, "run_pipeline", stub)
    env_id = f"gym_hp_envs:{ENV_ID}"
    assert main(["run", "--env", env_id, "--out", str(tmp_path), "--no-progress"]) == 2
    assert "stopped before any work" in capsys.readouterr().err
    assert configs[0].env_id == env_id
    assert configs[0].to_dict() == {**default_config(ENV_ID).to_dict(), "env_id": env_id}


def test_set_overrides_settings(tmp_path, monkeypatch):
    """``--set key=value`` (JSON values) overrides PipelineConfig fields; ``--resume`` is passed
    on to run_pipeline."""
    calls = []

    def stub(config, out_dir, **kwargs):
        calls.append((config, kwargs))
        raise ValueError("stopped before any work")

    monkeypatch.setattr(run_module, "run_pipeline", stub)
    argv = ["run", "--env", ENV_ID, "--out", str(tmp_path), "--quick", "--no-progress"]
    settings = ["n_epochs=7", "decoder_sizes=[8, 8]", "policy=random", "n_pairs=4"]
    assert main([*argv, "--set", *settings, "--resume"]) == 2
    config, kwargs = calls[0]
    assert (config.n_epochs, config.decoder_sizes, config.policy) == (7, (8, 8), "random")
    assert config.n_state_action_pairs == 4  # the old name still reads
    assert config.n_train == QUICK_OVERRIDES["n_train"]
    assert kwargs == {"progress_bar": False, "resume": True}
    # repeated --set and --env-kwargs add up (the last one used to win alone)
    again = [*argv, "--set", "n_epochs=9", "--env-kwargs", "x=1", "--set", "probe=linear"]
    assert main([*again, "--env-kwargs", "y=2"]) == 2
    config, _ = calls[1]
    assert (config.n_epochs, config.probe, config.env_kwargs) == (9, "linear", {"x": 1, "y": 2})


def test_parse_env_kwargs():
    parsed = _parse_env_kwargs(
        ['hidden_param_values={"gravity_scale": [0.5, 2.0]}', "start_distribution=classic", "x=3"]
    )
    assert parsed == {
        "hidden_param_values": {"gravity_scale": [0.5, 2.0]},
        "start_distribution": "classic",
        "x": 3,
    }
    assert _parse_env_kwargs(["a=b=c"]) == {"a": "b=c"}


@pytest.mark.slow
def test_paper_ordering_at_full_scale(tmp_path):
    """The paper's result: Baseline < Time-Invariant < Time-Invariant + Embedding at the end."""
    result = run_pipeline(default_config(ENV_ID), tmp_path, progress_bar=False)
    summary = result.summary
    last = summary[summary["step"] == summary["step"].max()].set_index("features")["mean"]
    assert last["Baseline"] < last["Time-Invariant"] < last["Time-Invariant + Embedding"]


def test_example_script_runs_quick(tmp_path, monkeypatch):
    """The CleanRL-style example runs end to end with a tiny budget."""
    monkeypatch.chdir(tmp_path)
    result = run_script("examples/mountain_car_hidden_params.py", ["--quick"])
    assert result.returncode == 0, result.stderr[-2000:]
    assert "Time-Invariant + Embedding" in result.stdout


def test_env_without_hidden_parameters_fails_before_training(tmp_path, capsys):
    """An env with no info['hidden_params'] is rejected right after collection."""
    code = main(
        ["run", "--env", "CartPole-v1", "--out", str(tmp_path / "out"), "--quick", "--no-progress"]
    )
    assert code == 2
    assert "has no hidden_param_prior" in capsys.readouterr().err
    assert not (tmp_path / "out" / "models" / "baseline_world_model.safetensors").exists()


@pytest.mark.parametrize(
    ("env_id", "env_kwargs", "figure", "metric", "column"),
    [
        ("HP-Pusher-v0", [], "accuracy.png", "accuracy", "torque_strength"),
        pytest.param(  # a continuous prior: the mountain car's below; both hidden: the UAV's
            "HP-UAV-v0", [], "error.png", "normalised_mae", "payload_mass", marks=pytest.mark.slow
        ),
        pytest.param(  # the same path as the payload's
            "HP-UAV-v0",
            ["hidden=ambient_temperature"],
            "error.png",
            "normalised_mae",
            "ambient_temperature",
            marks=pytest.mark.slow,
        ),
    ],
)
def test_quick_run_on_the_other_envs(tmp_path, env_id, env_kwargs, figure, metric, column):
    """Pusher (discrete) and UAV (continuous, either parameter) run through the same pipeline."""
    argv = ["run", "--env", env_id, "--out", str(tmp_path), "--quick", "--no-progress"]
    if env_kwargs:
        argv += ["--env-kwargs", *env_kwargs]
    code, _, result = run_cli(argv)
    assert code == 0
    assert (tmp_path / figure).read_bytes()[:8] == PNG_MAGIC
    assert set(result.results["metric"]) == {metric}
    assert f"**{column}**" in (tmp_path / "report.md").read_text()
    for name in MODELS:
        assert (tmp_path / "models" / f"{name}.safetensors").is_file()


def test_quick_run_with_the_linear_probe(tmp_path):
    """``--set probe=linear``: the estimates of a linear probe, said so in the report and the
    figure's label, its floor beside them; the run's other files as with the kNN."""
    argv = ["run", "--env", ENV_ID, "--out", str(tmp_path), "--quick", "--no-progress"]
    code, _, result = run_cli([*argv, "--set", "probe=linear", "n_stateless_seeds=0"])
    assert code == 0
    meta = json.loads((tmp_path / "config.json").read_text())
    assert meta["config"]["probe"] == "linear"
    report = (tmp_path / "report.md").read_text()
    assert "linear probe (ridge regression" in report and "nearest-neighbour probe" not in report
    assert result.results["value"].between(0, 1).all()
    assert meta["probe_floor"] == {"gravity_scale": 1.0}  # the true values: all read right
    assert not (tmp_path / "probe_comparison.csv").exists()  # one parameter: one probe
    assert "## The probes side by side" not in report and result.probe_comparison is None


def test_quick_run_with_two_hidden_parameters(tmp_path):
    """HP-UAV-v0 with both parameters hidden: one pair of world models and one embedder,
    each parameter scored, a panel each, the count and the disentanglement scores."""
    hidden = '["payload_mass", "ambient_temperature"]'
    argv = ["run", "--env", "HP-UAV-v0", "--out", str(tmp_path), "--quick", "--no-progress"]
    code, _, result = run_cli([*argv, "--env-kwargs", f"hidden={hidden}"])
    assert code == 0
    names = ["payload_mass", "ambient_temperature"]
    assert list(dict.fromkeys(result.results["parameter"])) == names
    summary = pd.read_csv(tmp_path / "results.csv")
    assert list(dict.fromkeys(summary["parameter"])) == names
    assert len(summary) == 2 * 3 * (QUICK_OVERRIDES["horizon"] + 1)
    assert (tmp_path / "estimation.png").read_bytes()[:8] == PNG_MAGIC
    meta = json.loads((tmp_path / "config.json").read_text())
    assert list(meta["tasks"]) == names and "parameter" not in meta
    report = (tmp_path / "report.md").read_text()
    for name in names:
        assert f"## Results: {name}" in report and f"## Maps: {name}" in report
        assert (tmp_path / f"maps_{name}.png").is_file()
    assert "## How many hidden parameters" in report and "## Disentanglement" in report
    assert report.count("the probe's best") == 2 and set(meta["probe_floor"]) == set(names)
    # both probes on the same trajectories, side by side, with their floors
    both = pd.read_csv(tmp_path / "probe_comparison.csv")
    assert (
        set(both["probe"]) == {"knn", "linear"} and list(dict.fromkeys(both["parameter"])) == names
    )
    assert len(both) == 2 * 3 * 2 and (both["step"] == QUICK_OVERRIDES["horizon"]).all()
    # with several parameters the default probe ("auto") is the linear one; the kNN beside it
    assert meta["config"]["probe"] == "linear"
    linear = both[both["probe"] == "linear"].set_index(["parameter", "features"])["mean"]
    last = summary[summary["step"] == summary["step"].max()]
    assert linear.to_dict() == last.set_index(["parameter", "features"])["mean"].to_dict()
    assert both[both["probe"] == "linear"]["floor"].tolist() == [
        meta["probe_floor"][name] for name in names for _ in range(3)
    ]
    knn_floor = both[both["probe"] == "knn"]["floor"]
    assert (knn_floor > 0.05).all() and (
        knn_floor > both[both["probe"] == "linear"]["floor"].max()
    ).all()
    assert "## The probes side by side" in report and "this run's probe is the linear" in report
    gains = pd.read_csv(tmp_path / "parameter_gains.csv")  # each parameter told alone
    assert list(gains["parameter"]) == names and "Told one at a time: " in report
    assert {f"told_world_model_{name}.safetensors" for name in names} <= {
        p.name for p in (tmp_path / "models").iterdir()
    }
    assert "the default with several parameters" in report
    assert result.probe_comparison is not None
    # explain writes the report again; for a run made before the comparison, it scores it
    (tmp_path / "probe_comparison.csv").unlink()
    assert main(["explain", str(tmp_path), "--no-progress"]) == 0
    assert "## The probes side by side" in (tmp_path / "report.md").read_text()
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "probe_comparison.csv"), both)
    count = pd.read_csv(tmp_path / "count.csv")
    assert list(count["features"]) == list(FEATURE_SETS)
    assert (count["views"] == "episodes").all()  # two episodes of each system
    assert "Two episodes of each of" in report
    scores = pd.read_csv(tmp_path / "disentanglement.csv")
    assert scores["dci_disentanglement"].notna().all()  # defined for two parameters
    effects = pd.read_csv(tmp_path / "state_effects.csv")
    assert {"all"} < set(effects["group"])
    assert any(g.startswith("payload_mass ") for g in effects["group"])
    assert any(g.startswith("ambient_temperature ") for g in effects["group"])


def test_quick_run_with_no_varying_parameter(tmp_path, capsys):
    """HP-PuckPush-v0 with hidden=[]: the features are learnt and counted, nothing is
    estimated, and the report says so."""
    argv = ["run", "--env", "HP-PuckPush-v0", "--out", str(tmp_path), "--quick"]
    code = main([*argv, "--no-progress", "--env-kwargs", "hidden=[]"])
    assert code == 0
    assert "no varying hidden parameter" in capsys.readouterr().out
    assert pd.read_csv(tmp_path / "results.csv").empty
    assert list(pd.read_csv(tmp_path / "results_per_seed.csv").columns) == [
        "seed",
        "parameter",
        "features",
        "step",
        "metric",
        "value",
    ]
    report = (tmp_path / "report.md").read_text()
    assert "No hidden parameter varies in this env" in report
    assert "## How many hidden parameters" in report and "## Disentanglement" not in report
    assert {p.name for p in tmp_path.glob("*.png")} == {"state_effects.png"}  # no estimation
    assert set(pd.read_csv(tmp_path / "state_effects.csv")["group"]) == {"all"}
    assert len(pd.read_csv(tmp_path / "count.csv")) == 3


@pytest.mark.slow
@pytest.mark.parametrize(
    ("env_id", "env_kwargs"),
    [
        ("HP-Pusher-v0", {}),
        ("HP-UAV-v0", {"hidden": "payload_mass"}),
        ("HP-UAV-v0", {"hidden": "ambient_temperature"}),
    ],
)
def test_paper_ordering_at_full_scale_other_envs(tmp_path, env_id, env_kwargs):
    """The issue's targets. Pusher: accuracy >= 0.95 and ordered at step 15; UAV: the
    embedding's error <= 0.05 of the prior's range and at most half the baseline's at the last
    step."""
    config = default_config(env_id, env_kwargs=env_kwargs)
    summary = run_pipeline(config, tmp_path, progress_bar=False).summary
    if env_id == "HP-Pusher-v0":
        at = summary[summary["step"] == 15].set_index("features")["mean"]
        assert at["Baseline"] < at["Time-Invariant"] < at["Time-Invariant + Embedding"]
        assert at["Time-Invariant + Embedding"] >= 0.95
    else:
        at = summary[summary["step"] == summary["step"].max()].set_index("features")["mean"]
        assert at["Time-Invariant + Embedding"] <= 0.5 * at["Baseline"]
        assert at["Time-Invariant + Embedding"] <= 0.05


def test_pipeline_with_a_split_memory(tmp_path):
    """invariant_size gives the time-invariant model the paper's split memory."""
    config = default_config(ENV_ID, quick=True)
    config.invariant_size = 4
    result = run_pipeline(config, tmp_path, progress_bar=False)
    assert result.time_invariant.invariant_size == 4
    assert result.baseline.invariant_size == result.baseline.hidden_size
    assert json.loads((tmp_path / "config.json").read_text())["config"]["invariant_size"] == 4


def test_report_sections_and_html(quick_run):
    """The understanding stage's sections are in report.md, and report.html is one file with
    every figure embedded."""
    _, _, result, out = quick_run
    report = (out / "report.md").read_text()
    for heading in ("## State effects", "## Imagined trajectories", "## Maps"):
        assert heading in report
    for figure in ("state_effects.png", "imagined.png", "maps.png", "accuracy.png"):
        assert f"]({figure})" in report
    page = (out / "report.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "<table>" in page
    assert page.count('src="data:image/png;base64,') == 4
    assert 'src="state_effects.png"' not in page
    effects = pd.read_csv(out / "state_effects.csv")
    assert set(effects["variable"]) == {"position", "velocity"}
    assert result.understanding is not None
    assert result.understanding.state_effects["n_seeds"].max() == 2


def test_explain_fits_only_what_is_missing(quick_run, tmp_path):
    """`hp-analyze explain` reuses the run's models, refits a removed stateless model with the
    same result, and writes the report again."""
    _, _, _, out = quick_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    removed = run / "models" / "mlp_world_model_seed1.safetensors"
    before = load_file(removed)
    removed.unlink()
    (run / "report.html").unlink()
    kept = [
        "baseline_world_model",
        "time_invariant_world_model",
        "embedder",
        "mlp_world_model_seed0",
    ]
    mtimes = {name: (run / "models" / f"{name}.safetensors").stat().st_mtime_ns for name in kept}
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(["explain", str(run), "--no-progress"])
    assert code == 0, stdout.getvalue()
    assert "State effects of gravity_scale" in stdout.getvalue()
    after = load_file(removed)
    assert before.keys() == after.keys()
    assert all(np.array_equal(before[k], after[k]) for k in before)  # the same data, refitted
    assert {
        name: (run / "models" / f"{name}.safetensors").stat().st_mtime_ns for name in kept
    } == mtimes  # loaded, not refitted
    assert (run / "report.html").is_file()
    assert "explain: state_effects" in (run / "report.md").read_text()


def _state_effects_of(run: Path, world_model: str) -> pd.DataFrame:
    """The state-effect table ("all" rows) of ``world_model``'s archive against the run's
    stateless models, on the run's held-out trajectories."""
    _, config = load_run(run)
    stateful = TimeInvariantWorldModel.load(run / "models" / f"{world_model}.safetensors")
    stateless = [
        MLPWorldModel.load(run / "models" / STATELESS_MODEL.format(seed=s))
        for s in range(config.n_stateless_seeds)
    ]
    test = datasets.held_out(config)
    per_seed = pd.concat(
        [state_effects(stateful, m, test).assign(seed=m.seed) for m in stateless],
        ignore_index=True,
    )
    table = summarize_state_effects(per_seed)
    return table[table["group"] == "all"].reset_index(drop=True)


def test_state_effects_use_the_time_invariant_model_unless_told(quick_run, tmp_path):
    """The state-effect table's stateful model is the time-invariant GRU by default (the report
    names it) and the baseline GRU with state_effect_model="baseline"."""
    _, _, result, out = quick_run
    assert result.config.state_effect_model == "time_invariant"
    saved = pd.read_csv(out / "state_effects.csv")
    saved = saved[saved["group"] == "all"].reset_index(drop=True)
    expected = _state_effects_of(out, "time_invariant_world_model")
    pd.testing.assert_frame_equal(saved, expected, check_dtype=False)
    assert "divided by the Time-Invariant (GRU) world model's" in (out / "report.md").read_text()

    run = tmp_path / "run"
    shutil.copytree(out, run)
    meta = json.loads((run / "config.json").read_text())
    meta["config"]["state_effect_model"] = "baseline"
    (run / "config.json").write_text(json.dumps(meta))
    assert main(["explain", str(run), "--no-progress"]) == 0
    told = pd.read_csv(run / "state_effects.csv")
    told = told[told["group"] == "all"].reset_index(drop=True)
    baseline = _state_effects_of(run, "baseline_world_model")
    pd.testing.assert_frame_equal(told, baseline, check_dtype=False)
    assert not np.allclose(told["ratio"], saved["ratio"])  # another stateful model
    report = (run / "report.md").read_text()
    assert "divided by the Baseline (GRU) world model's" in report
    assert "Baseline (GRU) " in report.split("Validation loss drop")[1]


def test_explain_refuses_a_folder_without_a_run(tmp_path, capsys):
    code = main(["explain", str(tmp_path), "--no-progress"])
    assert code == 2
    assert "does not hold a finished run" in capsys.readouterr().err
