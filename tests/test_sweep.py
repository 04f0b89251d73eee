"""``hp-analyze sweep``: a grid of runs on local Ray (1 env x 2 seeds, quick budget; 3 x 3 in
``make test-slow``), resumed after a kill without redoing finished cells; the executor's
backends and failures; the pooled table's stratified-bootstrap interval."""

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
import pytest

from sb3_hiddenparam.analysis import stratified_bootstrap
from sb3_hiddenparam.pipeline.cli import main
from sb3_hiddenparam.pipeline.executor import resolve_backend, run_cells
from sb3_hiddenparam.pipeline.sweep import grid_configurations, sweep_cells

ENVS = ["HP-MountainCar-v0", "HP-Pendulum-v0", "HP-Pusher-v0"]
SEEDS = ["0", "1", "2"]


class Swept(NamedTuple):
    """A sweep killed once and resumed: its folder, the resumed run's exit code and printout, the
    cells finished before the resume (folder -> config.json's mtime), its envs and seeds."""

    out: Path
    code: int
    printed: str
    finished_before: dict[Path, int]
    envs: list[str]
    seeds: list[str]

    def command(self, *extra: str) -> list[str]:
        return _sweep_command(self.out, self.envs, self.seeds, *extra)


def _sweep_command(out: Path, envs: list[str], seeds: list[str], *extra: str) -> list[str]:
    return ["sweep", "--env", *envs, "--seeds", *seeds, "--quick", "--out", str(out), *extra]


@pytest.fixture(
    scope="module",
    params=[
        pytest.param((ENVS[:1], SEEDS[:2]), id="1x2"),
        pytest.param((ENVS, SEEDS), id="3x3", marks=pytest.mark.slow),
    ],
)
def swept(request, tmp_path_factory) -> Swept:
    """The sweep killed once its first cell has finished, then run again on local Ray."""
    pytest.importorskip("ray")
    envs, seeds = request.param
    out = tmp_path_factory.mktemp("sweep")
    argv = [sys.executable, "-m", "sb3_hiddenparam", *_sweep_command(out, envs, seeds)]
    argv += ["--backend", "serial", "--no-progress"]  # the cells in the runner: one import
    killed = subprocess.Popen(argv, start_new_session=True, stdout=subprocess.DEVNULL)

    def finished(folder: Path) -> bool:  # its report written and its checkpoints removed
        return (folder / "config.json").is_file() and not (folder / "checkpoints").exists()

    first = out / envs[0] / "seed0"
    deadline = time.monotonic() + 240
    while not finished(first) and killed.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    os.killpg(killed.pid, signal.SIGKILL)  # the runner, mid-sweep
    killed.wait()
    assert finished(first), "the first cell did not finish before the kill"
    finished_before = {
        path.parent: path.stat().st_mtime_ns
        for path in out.glob("*/seed*/config.json")
        if finished(path.parent)
    }
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        # one cell at a time: the test shares the machine with the rest of the suite
        argv = [*_sweep_command(out, envs, seeds), "--backend", "ray", "--max-workers", "1"]
        code = main([*argv, "--no-progress"])
    return Swept(out, code, printed.getvalue(), finished_before, envs, seeds)


def test_a_killed_sweep_resumes_on_ray_without_redoing_finished_cells(swept):
    out, code, printed, finished_before = swept[:4]
    assert code == 0, printed
    cells = pd.read_csv(out / "cells.csv")
    assert len(cells) == len(swept.envs) * len(swept.seeds)
    kept = cells[cells["status"] == "kept"]
    assert len(kept) == len(finished_before) >= 1
    assert set(cells["status"]) <= {"kept", "finished"}
    for folder, mtime in finished_before.items():  # untouched by the second run
        assert (folder / "config.json").stat().st_mtime_ns == mtime
    assert "local Ray" in printed and f"{len(kept)} kept" in printed
    for folder in cells["folder"]:  # every cell is an ordinary, finished run folder
        assert (Path(folder) / "results.csv").is_file()
        assert not (Path(folder) / "checkpoints").exists()


def test_the_pooled_table_has_every_env_and_feature_set_over_the_seeds(swept):
    out = swept.out
    pooled = pd.read_csv(out / "pooled.csv")
    assert set(pooled["configuration"]) == set(swept.envs)
    assert (pooled["n_seeds"] == len(swept.seeds)).all()
    assert set(pooled["features"]) == {"Baseline", "Time-Invariant", "Time-Invariant + Embedding"}
    assert (pooled["ci_low"] <= pooled["mean"]).all() and (
        pooled["mean"] <= pooled["ci_high"]
    ).all()
    assert (out / "pooled.png").stat().st_size > 10_000
    # the mean is over seeds and evaluation sets of each cell's results_per_seed.csv
    row = pooled[(pooled["configuration"] == swept.envs[0]) & (pooled["features"] == "Baseline")]
    values = []
    for seed in swept.seeds:
        per_set = pd.read_csv(out / swept.envs[0] / f"seed{seed}" / "results_per_seed.csv")
        last = per_set[
            (per_set["features"] == "Baseline") & (per_set["step"] == per_set["step"].max())
        ]
        values.append(last["value"].to_numpy())
    assert row["mean"].iloc[0] == pytest.approx(np.mean(values))
    # a rerun keeps every cell and writes the same table
    again = io.StringIO()
    with contextlib.redirect_stdout(again):
        assert main([*swept.command(), "--summarize-only", "--no-progress"]) == 0
    assert pd.read_csv(out / "pooled.csv").equals(pooled)


def test_the_pooled_state_effects_are_the_geometric_mean_over_seeds(swept, tmp_path):
    out = swept.out
    pooled = pd.read_csv(out / "pooled_state_effects.csv", dtype={"group": str})
    assert set(pooled["configuration"]) == set(swept.envs)
    overall = pooled["group"] == "all"  # a group of values may be missing from a seed's run
    assert (pooled.loc[overall, "n_seeds"] == len(swept.seeds)).all()
    assert pooled["n_seeds"].between(1, len(swept.seeds)).all()
    assert (pooled["ratio_min"] <= pooled["ratio"]).all()
    assert (pooled["ratio"] <= pooled["ratio_max"]).all()
    ratios = [
        pd.read_csv(
            out / swept.envs[0] / f"seed{seed}" / "state_effects.csv", dtype={"group": str}
        ).set_index(["variable", "group"])["ratio"]
        for seed in swept.seeds
    ]
    first = pooled[(pooled["configuration"] == swept.envs[0]) & overall].iloc[0]
    key = (first["variable"], first["group"])
    expected = np.exp(np.mean([np.log(r.loc[key]) for r in ratios]))
    assert first["ratio"] == pytest.approx(expected)
    written = tmp_path / "effects.csv"
    with contextlib.redirect_stdout(io.StringIO()):
        argv = [*swept.command(), "--summarize-only", "--no-progress"]
        assert main([*argv, "--pooled-state-effects-csv", str(written)]) == 0
    overall = pooled[pooled["group"] == "all"].drop(columns="group").reset_index(drop=True)
    assert pd.read_csv(written).equals(overall.round(3))


def test_the_pooled_imagined_check_is_the_mean_over_seeds_with_the_lowest(swept, tmp_path):
    out = swept.out
    pooled = pd.read_csv(out / "pooled_imagined.csv")
    drawn = {  # a run with several hidden parameters draws none
        env for env in swept.envs if (out / env / "seed0" / "imagined_summary.csv").is_file()
    }
    assert set(pooled["configuration"]) == drawn and swept.envs[0] in drawn
    # each seed's run picks the variable it checks: a row per variable, every seed in one
    assert (pooled.groupby("configuration")["n_seeds"].sum() == len(swept.seeds)).all()
    summaries = pd.concat(
        [
            pd.read_csv(out / swept.envs[0] / f"seed{seed}" / "imagined_summary.csv")
            for seed in swept.seeds
        ]
    )
    first = pooled[pooled["configuration"] == swept.envs[0]].iloc[0]
    summaries = summaries[summaries["variable"] == first["variable"]]
    assert first["n_seeds"] == len(summaries)
    assert first["fraction_closer"] == pytest.approx(summaries["fraction_closer"].mean())
    assert first["fraction_closer_min"] == pytest.approx(summaries["fraction_closer"].min())
    assert first["spearman_mean_min"] == pytest.approx(summaries["spearman_mean"].min())
    assert (pooled["fraction_closer_min"] <= pooled["fraction_closer"]).all()
    written = tmp_path / "imagined.csv"
    with contextlib.redirect_stdout(io.StringIO()):
        argv = [*swept.command(), "--summarize-only", "--no-progress"]
        assert main([*argv, "--pooled-imagined-csv", str(written)]) == 0
    assert pd.read_csv(written).equals(pooled.round(3))


def test_grid_configurations_name_each_combination():
    configurations = grid_configurations(
        ["HP-MountainCar-v0"],
        settings={"n_train": 100},
        settings_grid={"n_epochs": [2, 3], "decoder_sizes": [[8, 8]]},
        env_kwargs_grid={"goal_velocity": [0.01]},
    )
    assert list(configurations) == [
        "HP-MountainCar-v0,n_epochs=2,decoder_sizes=[8,8],goal_velocity=0.01",
        "HP-MountainCar-v0,n_epochs=3,decoder_sizes=[8,8],goal_velocity=0.01",
    ]
    first = next(iter(configurations.values()))
    assert first["settings"] == {"n_train": 100, "n_epochs": 2, "decoder_sizes": [8, 8]}
    assert first["env_kwargs"] == {"goal_velocity": 0.01}
    cells = sweep_cells(configurations, [0, 1], "/tmp/x")
    assert [cell.key for cell in cells][:2] == [f"{name}/seed0" for name in configurations]
    with pytest.raises(ValueError, match=r"settings_grid\['n_epochs'\] must be a non-empty list"):
        grid_configurations(["HP-MountainCar-v0"], settings_grid={"n_epochs": 3})
    with pytest.raises(ValueError, match="seeds must name at least one"):
        sweep_cells(configurations, [], "/tmp/x")


def test_a_bad_setting_stops_the_sweep_before_any_run(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(
            [
                "sweep",
                "--env",
                "HP-MountainCar-v0",
                "--out",
                str(tmp_path),
                "--grid",
                "n_epochs=[0]",
            ]
        )
    assert "n_epochs" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def _square_or_fail(cell: int, threads: int) -> int:
    if cell < 0:
        raise RuntimeError(f"cell {cell} is negative")
    return cell * cell + threads


@pytest.mark.parametrize("backend", ["serial", "processes"])
def test_a_failing_cell_is_reported_and_the_others_go_on(backend):
    lines = []
    outcomes = run_cells(
        _square_or_fail,
        [2, -1, 3],
        ["a", "b", "c"],
        backend=backend,
        max_workers=1,  # one spawned process: it imports the package once
        progress_bar=False,
        log=lines.append,
    )
    assert [o.status for o in outcomes] == ["finished", "failed", "finished"]
    assert [o.value for o in outcomes] == [5, None, 10]
    assert "RuntimeError: cell -1 is negative" in outcomes[1].error
    assert any(line.startswith("b failed: RuntimeError") for line in lines)


def test_the_backend_is_resolved_with_a_clear_line():
    assert resolve_backend("serial") == (
        "serial",
        "the cells run on this process, one after the other",
    )
    backend, line = resolve_backend("processes")
    assert backend == "processes" and "local processes" in line
    with pytest.raises(ValueError, match="backend must be one of"):
        resolve_backend("threads")
    with pytest.raises(ValueError, match="needs backend 'ray'"):
        resolve_backend("processes", address="ray://head:10001")


def test_without_ray_auto_runs_local_processes_and_says_so(monkeypatch):
    from sb3_hiddenparam.pipeline import executor

    monkeypatch.setattr(executor, "ray_installed", lambda: False)
    backend, line = resolve_backend("auto")
    assert backend == "processes" and "ray is not installed" in line
    with pytest.raises(ValueError, match=r"needs Ray: pip install -e '\.\[ray\]'"):
        resolve_backend("ray")


def test_stratified_bootstrap_resamples_runs_within_each_task():
    scores = np.array([[0.9, 0.8], [0.7, 0.6], [0.8, 0.7]])
    point, low, high = stratified_bootstrap(scores, reps=500)
    assert point == pytest.approx(scores.mean())
    assert low < point < high
    assert low >= scores.mean(axis=1).min() and high <= scores.mean(axis=1).max()
    assert stratified_bootstrap(scores, reps=500) == (point, low, high)  # seeded
    assert stratified_bootstrap([[0.5, 0.7]]) == (0.6, 0.6, 0.6)  # one run: the point
    with pytest.raises(ValueError, match="scores must be finite"):
        stratified_bootstrap([[np.nan]])
    with pytest.raises(ValueError, match="confidence"):
        stratified_bootstrap(scores, confidence=1.0)
    json.dumps(stratified_bootstrap(scores, reps=10))  # plain floats


def test_a_finished_cell_with_other_settings_is_not_kept_silently(swept):
    out = swept.out
    configurations = grid_configurations([swept.envs[0]], settings={"n_epochs": 3})
    cell = sweep_cells(configurations, [0], out, quick=True)[0]
    with pytest.raises(ValueError, match=r"other settings \(n_epochs=2 there, 3 here\)"):
        cell.finished()


def test_a_finished_cell_matches_precision_auto_by_what_it_resolves_to(swept, monkeypatch):
    """A run in float32 is kept for a cell asking ``"auto"`` where ``"auto"`` means float32,
    and not where it means bfloat16."""
    from sb3_hiddenparam.pipeline import sweep

    out = swept.out
    configurations = grid_configurations([swept.envs[0]], settings={"precision": "auto"})
    cell = sweep_cells(configurations, [0], out, quick=True)[0]
    for meaning in ("float32", "bfloat16"):
        monkeypatch.setattr(
            sweep, "resolve_precision", lambda p, d, m=meaning: m if p == "auto" else p
        )
        if meaning == "float32":
            assert cell.finished()
        else:
            with pytest.raises(ValueError, match="precision='float32' there, 'auto' here"):
                cell.finished()
