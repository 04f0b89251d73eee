"""What the probe costs: the kNN probe of the paper against a linear one, on a finished run.

With several hidden parameters the paper's probe (kNN, k = 5, 30 labelled trajectories) has a
floor even with perfect features (``probe_floor``: 0.069 for each of two uniform parameters)
and weighs the parameters by how far each moves the features: a parameter the features spread
less is estimated from neighbours chosen mostly by the others. This script measures both on
a run's saved models, at the last step of the evaluation's own trajectories (the run's
evaluation seeds), per parameter and feature set:

- ``knn``: the pipeline's probe (its metric per feature set);
- ``knn_standardised``: the same on features scaled to unit variance per dimension (the
  scales from 1000 unlabelled trajectories, so no label is used);
- ``linear``: the library's linear probe (``linear_scores``, the pipeline's
  ``probe="linear"``): a ridge regression (the penalty by leave-one-out over the same 30
  labels; for a discrete parameter rounded to the nearest value), on the same labelled
  trajectories;

and the ``shift`` of the features per prior range of each parameter (the norm of the
coefficients of a least-squares fit of the features on the parameters, over the unlabelled
trajectories): the scale each parameter has for the kNN.

    python experiments/probe_choice.py runs/count/uav_both/seed0
    python experiments/probe_choice.py runs/mountain_car --quick   # a smoke test

Prints the tables and writes ``probe_choice.csv`` and ``probe_shift.csv`` into ``--out``
(default: the run folder).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch as th

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from sb3_hiddenparam import collect_trajectories
from sb3_hiddenparam.analysis import (
    KNN_METRICS,
    feature_sets,
    knn_scores,
    linear_scores,
    parameter_tasks,
    probe_floor,
    task_range,
)
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.pipeline import SEED_OFFSETS, load_run, load_run_models

#: Seed of the unlabelled trajectories that give the feature scales and the shifts.
UNLABELLED_SEED = 777


def shifts(features: np.ndarray, params: pd.DataFrame, tasks: dict) -> dict[str, float]:
    """The norm of the features' change over each parameter's prior range (linear fit)."""
    spans = np.array([high - low for low, high in (task_range(tasks[n]) for n in params.columns)])
    values = (params.to_numpy(np.float64) - params.to_numpy(np.float64).mean(axis=0)) / spans
    design = np.column_stack([values, np.ones(len(values))])
    coef, *_ = np.linalg.lstsq(design, features.astype(np.float64), rcond=None)
    return {name: float(np.linalg.norm(coef[i])) for i, name in enumerate(params.columns)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--quick", action="store_true", help="one evaluation seed (smoke test)")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    start = time.perf_counter()
    _, config = load_run(args.run_dir)
    baseline, time_invariant, embedder = load_run_models(args.run_dir)
    collect = {
        "policy": config.policy,
        "hold_probability": config.hold_probability,
        "env_kwargs": config.env_kwargs,
        "progress_bar": False,
    }
    unlabelled = collect_trajectories(
        config.env_id, 200 if args.quick else 1000, config.horizon, seed=UNLABELLED_SEED, **collect
    )
    names = list(unlabelled.hidden_params.columns)
    tasks = parameter_tasks(unlabelled.metadata.get("hidden_param_prior"), names)
    if not tasks:
        parser.error(f"the run's env ({config.env_id}) has no varying hidden parameter")
    last = {
        name: f[:, -1]
        for name, f in feature_sets(unlabelled, baseline, time_invariant, embedder).items()
    }
    scales = {name: (f.mean(axis=0), f.std(axis=0) + 1e-8) for name, f in last.items()}
    shift_rows = [
        {"features": name, "parameter": p, "shift": s}
        for name, f in last.items()
        for p, s in shifts(f, unlabelled.hidden_params[list(tasks)], tasks).items()
    ]
    rows = []
    n_seeds = 1 if args.quick else config.n_eval_seeds
    n_l = config.n_labelled
    for i in range(n_seeds):
        data = collect_trajectories(
            config.env_id,
            n_l + config.n_test,
            config.horizon,
            seed=config.seed + SEED_OFFSETS["evaluation"] + i,  # the evaluation's trajectories
            **collect,
        )
        features = feature_sets(data, baseline, time_invariant, embedder)
        for name, task in tasks.items():
            values = data.hidden_params[name].to_numpy()
            for feature_set, array in features.items():
                f = array[:, -1:]
                mean, std = scales[feature_set]
                probes = {
                    "knn": f,
                    "knn_standardised": (f - mean) / std,
                }
                for probe, x in probes.items():
                    score = knn_scores(
                        x[:n_l],
                        values[:n_l],
                        x[n_l:],
                        values[n_l:],
                        task,
                        n_neighbors=config.n_neighbors,
                        metric=KNN_METRICS[feature_set],
                    )[-1]
                    rows.append((i, name, feature_set, probe, float(score)))
                score = linear_scores(f[:n_l], values[:n_l], f[n_l:], values[n_l:], task)[-1]
                rows.append((i, name, feature_set, "linear", float(score)))
    frame = pd.DataFrame(rows, columns=["eval_seed", "parameter", "features", "probe", "score"])
    table = (
        frame.groupby(["parameter", "features", "probe"], sort=False)["score"]
        .agg(["mean", "std"])
        .reset_index()
    )
    floor = probe_floor(tasks, n_labelled=n_l, n_test=config.n_test, n_neighbors=config.n_neighbors)
    table["knn_floor"] = table["parameter"].map(floor)
    shift_table = pd.DataFrame(shift_rows)
    out = args.out or args.run_dir
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "probe_choice.csv", table.to_csv(index=False))
    atomic_write_text(out / "probe_shift.csv", shift_table.to_csv(index=False))
    print(shift_table.pivot(index="features", columns="parameter", values="shift").round(3))
    print(table.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    print(f"{time.perf_counter() - start:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
