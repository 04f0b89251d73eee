"""``hp-analyze count``: how many hidden parameters, over configurations (env, env kwargs,
settings) and training seeds: one run per configuration and seed, then the tables."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from sb3_hiddenparam.pipeline.executor import run_cells
from sb3_hiddenparam.pipeline.run_folder import RunFolder
from sb3_hiddenparam.pipeline.stages import count_run
from sb3_hiddenparam.pipeline.sweep import (
    check_configurations,
    folder_name,
    load_configurations,
    run_sweep_cell,
    sweep_cells,
)
from sb3_hiddenparam.type_aliases import PathLike

__all__ = [
    "check_configurations",
    "count_configurations",
    "load_configurations",
    "summarize_counts",
]

#: The disentanglement scores the tables show.
_SCORES = (
    "dci_disentanglement",
    "dci_completeness",
    "dci_informativeness",
    "mig",
    "ica_matched",
    "ica_off_diagonal",
)


def count_configurations(
    configurations: Mapping[str, Any],
    out: PathLike,
    seeds: Sequence[int],
    *,
    quick: bool = False,
    recount: bool = False,
    summarize_only: bool = False,
    backend: str = "auto",
    log: Callable[[str], Any] = print,
) -> dict[str, pd.DataFrame]:
    """
    The run of every configuration and seed (``<out>/<name>/seed<s>``, without the stateless
    models of the state effects), side by side as the sweep runs them
    (:func:`~.executor.run_cells`), reused when finished and continued from its checkpoints
    when interrupted, then the tables: the count (Time-Invariant + Embedding) per configuration and
    seed against the number of parameters the env varies, the count of every feature set, the
    estimation at the last step, the disentanglement scores (mean ± sd over the seeds) and the
    run times.

    :param configurations: name -> configuration (:func:`check_configurations`)
    :param out: the folder of the runs
    :param seeds: training seeds
    :param quick: the tiny budget of ``--quick`` (a smoke test)
    :param recount: run nothing; count the finished runs again from their saved models (a few
        seconds each) and rewrite their ``count.csv``
    :param summarize_only: run nothing; only the tables of the finished runs
    :param backend: how the runs are run (:data:`~.executor.BACKENDS`)
    :param log: where progress lines go
    :return: table name -> table (``count``, ``count_all_features``, ``estimation``,
        ``disentanglement``, ``seconds``; those with no finished run are left out)
    """
    configurations = check_configurations(configurations)
    out = Path(out)
    if recount:
        _recount(out, configurations, seeds, log)
    elif not summarize_only:
        without_stateless = {
            name: {**c, "settings": {"n_stateless_seeds": 0, **c["settings"]}}
            for name, c in configurations.items()
        }
        cells = sweep_cells(without_stateless, seeds, out, quick=quick)
        todo = [cell for cell in cells if not cell.finished()]
        outcomes = run_cells(
            run_sweep_cell,
            todo,
            [f"{cell.configuration} seed {cell.seed}" for cell in todo],
            backend=backend,
            progress_bar=False,
            log=log,
        )
        for outcome in outcomes:
            if outcome.status == "finished":
                log(f"{outcome.key}: {outcome.seconds:.0f} s")
    return summarize_counts(out, list(configurations), seeds)


def _recount(
    out: Path,
    configurations: Mapping[str, Any],
    seeds: Sequence[int],
    log: Callable[[str], Any],
) -> None:
    """Count every finished run under ``out`` again from its saved models."""
    for name in configurations:
        for seed in seeds:
            folder = RunFolder(out / folder_name(name) / f"seed{seed}")
            if not folder.file("count.csv").is_file():
                continue
            start = time.perf_counter()
            _, config = folder.read()
            count = count_run(config, folder.load_models())
            folder.write_csv("count.csv", count)
            ours = count.set_index("features").loc["Time-Invariant + Embedding", "count"]
            log(f"{name} seed {seed}: count {ours} ({time.perf_counter() - start:.0f} s)")


def summarize_counts(
    out: PathLike, names: Sequence[str], seeds: Sequence[int]
) -> dict[str, pd.DataFrame]:
    """
    The tables of :func:`count_configurations` from the finished runs under ``out``.

    :param out: the folder of the runs
    :param names: the configurations, in table order
    :param seeds: the training seeds
    :return: table name -> table
    """
    counts, estimates, scores, times = [], [], [], []
    for name in names:
        for seed in seeds:
            folder = RunFolder(Path(out) / folder_name(name) / f"seed{seed}")
            if not folder.file("count.csv").is_file():
                continue
            meta = json.loads(folder.file("config.json").read_text())
            truth = len(meta.get("tasks") or {})
            counts.append(folder.read_csv("count.csv").assign(config=name, seed=seed, truth=truth))
            times.append({"config": name, "seed": seed, "seconds": meta["timings_s"]["total"]})
            results = folder.read_csv("results.csv")
            if len(results):
                last = results[results["step"] == results["step"].max()]
                estimates.append(last.assign(config=name, seed=seed))
            path = folder.file("disentanglement.csv")
            dis = pd.read_csv(path) if path.stat().st_size > 1 else pd.DataFrame()
            if len(dis):
                scores.append(dis.assign(config=name, seed=seed))
    tables: dict[str, pd.DataFrame] = {}
    if counts:
        tables.update(_count_tables(pd.concat(counts, ignore_index=True), names))
    if estimates:
        est = pd.concat(estimates, ignore_index=True)
        grouped = est.groupby(["config", "parameter", "metric", "features"], sort=False)["mean"]
        table = grouped.agg(["mean", "std", "count"]).round(3).reset_index()
        tables["estimation"] = table.rename(columns={"count": "n_seeds"})
    if scores:
        tables["disentanglement"] = _score_table(pd.concat(scores, ignore_index=True))
    if times:
        frame = pd.DataFrame(times).groupby("config", sort=False)["seconds"]
        tables["seconds"] = frame.agg(["mean", "max"])
    return tables


def _count_tables(count: pd.DataFrame, names: Sequence[str]) -> dict[str, pd.DataFrame]:
    """The count of Time-Invariant + Embedding per configuration and seed (right / runs, and
    the naive TwoNN beside it), and of every feature set."""
    ours = count[count["features"] == "Time-Invariant + Embedding"]
    wide = ours.pivot_table(index=["config", "truth"], columns="seed", values="count")
    wide = wide.astype("Int64")  # counts (a seed without its run stays empty)
    wide.columns = [f"seed {s}" for s in wide.columns]
    wide["right"] = [
        f"{int((ours[ours['config'] == c]['count'] == t).sum())}/{int((ours['config'] == c).sum())}"
        for c, t in wide.index
    ]
    naive = ours.groupby("config")["twonn_dimension"].agg(["mean", "std"])
    wide["TwoNN (naive)"] = [
        f"{naive.loc[c, 'mean']:.1f} ± {naive.loc[c, 'std']:.1f}" for c, _ in wide.index
    ]
    return {
        "count": wide.reindex([i for n in names for i in wide.index if i[0] == n]),
        "count_all_features": count.pivot_table(
            index=["config", "truth"], columns="features", values="count", aggfunc="mean"
        ),
    }


def _score_table(dis: pd.DataFrame) -> pd.DataFrame:
    """The disentanglement scores per configuration and feature set, ``mean ± sd``."""
    grouped = dis.groupby(["config", "features"], sort=False)[list(_SCORES)]
    mean, std = grouped.mean(), grouped.std()
    cells = mean.copy().astype(object)
    for column in _SCORES:
        cells[column] = [
            "—" if pd.isna(m) else f"{m:.3f}" if pd.isna(sd) else f"{m:.3f} ± {sd:.3f}"
            for m, sd in zip(mean[column], std[column], strict=True)
        ]
    return cells.reset_index()
