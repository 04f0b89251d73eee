"""
The stages of a fixed small HP-MountainCar-v0 run, against the obvious way to run them.

Both arms run ``run_pipeline`` on the same settings (1000 training trajectories, 20 epochs, 600
embedding steps, 2 stateless models, 2 evaluation sets, 150 map trajectories), one after the
other in the same process, and give the same results (checked):

- **ours**: the package as it runs: the world models, the stateless models and the told model
  fitted side by side (``fit_concurrently``: one Python thread and one torch thread each), the
  analysis libraries bounded to one BLAS/OpenMP thread in each stage;
- **reference**: each model fitted after the other with torch's default threads, and the
  analysis libraries left to start a thread per core.

The table gives each part's seconds (``timings.csv`` of each run) and the speed-up; a
regression in one stage shows as its row. ``--csv`` writes it as the docs' Results table
(``docs/results/benchmarks_pipeline.csv``); ``--quick`` runs ``hp-analyze run --quick``'s
settings (a smoke test whose numbers mean nothing).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from unittest import mock

import pandas as pd
import torch as th

import gym_hp_envs  # noqa: F401  (registers HP-MountainCar-v0)
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.models.concurrency import fit_with_options
from sb3_hiddenparam.pipeline import default_config, run_pipeline, stages
from sb3_hiddenparam.pipeline import run as run_module

ENV_ID = "HP-MountainCar-v0"
#: The fixed small run (over HP-MountainCar-v0's preset).
SETTINGS: dict[str, Any] = {
    "n_train": 1000,
    "n_epochs": 20,
    "embedding_steps": 600,
    "n_stateless_seeds": 2,
    "n_eval_seeds": 2,
    "n_effect_trajectories": 200,
    "n_map_trajectories": 150,
}


def one_after_the_other(
    models: Sequence[Any],
    data: Any,
    fit_kwargs: Sequence[dict[str, Any]] | None = None,
    durations: list[float] | None = None,
    max_workers: int | None = None,
) -> list[Any]:
    """The reference's fits: each model after the other, with torch's default threads (and
    what comes after one, the embedder after the time-invariant model, right after it)."""
    seconds = [
        fit_with_options(model, data, dict(options))[1]
        for model, options in zip(models, fit_kwargs or [{} for _ in models], strict=True)
    ]
    if durations is not None:
        durations[:] = seconds
    return list(models)


def run_arm(quick: bool, reference: bool) -> tuple[pd.DataFrame, pd.DataFrame]:
    """One run of the fixed config (``--quick``: the pipeline's quick one): timings, results."""
    config = default_config(ENV_ID, quick=quick, overrides=None if quick else SETTINGS)
    with tempfile.TemporaryDirectory() as out:
        if reference:
            with (
                mock.patch.object(run_module, "fit_concurrently", one_after_the_other),
                mock.patch.object(stages, "LIBRARY_THREADS", None),
            ):
                run_pipeline(config, out, progress_bar=False)
        else:
            run_pipeline(config, out, progress_bar=False)
        timings = pd.read_csv(Path(out) / "timings.csv")
        results = pd.read_csv(Path(out) / "results.csv")
    return timings, results


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].strip())
    parser.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    parser.add_argument("--csv", metavar="FILE", help="also write the table as CSV")
    args = parser.parse_args(argv)
    settings = "hp-analyze run --quick's settings" if args.quick else SETTINGS
    start = time.perf_counter()
    print("[bench] ours", file=sys.stderr, flush=True)
    ours, ours_results = run_arm(args.quick, reference=False)
    print("[bench] reference", file=sys.stderr, flush=True)
    reference, reference_results = run_arm(args.quick, reference=True)
    table = ours.rename(columns={"seconds": "ours (s)"}).merge(
        reference.rename(columns={"seconds": "reference (s)"}), on="part", how="left"
    )
    table["speed-up"] = table["reference (s)"] / table["ours (s)"]
    difference = (ours_results["mean"] - reference_results["mean"]).abs().max()
    header = (
        f"torch {th.__version__} (threads: {th.get_num_threads()}), CPUs: {os.cpu_count()}, "
        f"python {platform.python_version()}, {platform.machine()}"
        f"{', QUICK (not meaningful)' if args.quick else ''}\n"
        f"{ENV_ID} with {settings}; ours: fits side by side, analysis threads bounded; "
        f"reference: fits one after the other, threads unbounded. The results differ by at "
        f"most {difference:.3g} (torch's threads sum in another order)"
    )
    if args.csv:  # the docs' Results table (docs/results/benchmarks_pipeline.csv)
        atomic_write_text(args.csv, table.round(3).to_csv(index=False))
    print(header, table.to_markdown(index=False, floatfmt=".2f"), sep="\n\n")
    print(f"\ntime: {time.perf_counter() - start:.0f} s")
    return 0 if difference <= 0.05 else 1


if __name__ == "__main__":
    raise SystemExit(main())
