"""Values never trained on: does the features' distance follow the hidden parameter's?

A user trains on a few values or a range and meets others. For a finished run (its saved
models), this draws fresh trajectories whose parameter takes values *between* the training ones
(a discrete prior: uniform between its lowest and highest value; a continuous one: fresh draws
from its range, none of them a training value), takes each feature set at the last step, and
reports the Spearman correlation, over all pairs of trajectories, between the features' L1
distance and the parameter's absolute difference (1: the features order the systems as the
parameter does).

    python scripts/unseen_values.py runs/mountain_car
    python scripts/unseen_values.py runs/mountain_car runs/pendulum --csv unseen_values.csv
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.distance import pdist
from scipy.stats import spearmanr

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from sb3_hiddenparam import collect_trajectories
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.pipeline import RunFolder, datasets
from sb3_hiddenparam.pipeline.report import env_label

#: Trajectories drawn per run (pairs: n (n - 1) / 2).
N_TRAJECTORIES = 300
#: The seed plan's offset of these trajectories (none of the run's datasets uses it).
SEED_OFFSET = 90_000


def between_kwargs(env_kwargs: dict, tasks: dict) -> dict:
    """The run's env kwargs with each discrete parameter drawn uniformly between its lowest
    and highest value (``hidden_param_range``); continuous ones keep their range."""
    ranges = {
        name: (min(task["classes"]), max(task["classes"]))
        for name, task in tasks.items()
        if task["kind"] == "classification"
    }
    if not ranges:
        return dict(env_kwargs)
    kwargs = {k: v for k, v in env_kwargs.items() if k != "hidden_param_values"}
    kwargs["hidden_param_range"] = {**dict(env_kwargs.get("hidden_param_range") or {}), **ranges}
    return kwargs


def distance_correlations(run: Path, n_trajectories: int = N_TRAJECTORIES) -> pd.DataFrame:
    """
    One row per (parameter, feature set): the Spearman correlation of the features' L1
    distance with the parameter's difference, over the pairs of fresh trajectories.

    :param run: a finished run folder
    :param n_trajectories: trajectories drawn
    :return: columns ``run``, ``env``, ``parameter``, ``values``, ``features``, ``spearman``,
        ``n_trajectories``
    """
    folder = RunFolder(run)
    meta, config = folder.read()
    tasks = meta.get("tasks") or {}
    if not tasks:
        raise ValueError(f"{run} has no hidden parameter to compare with")
    models = folder.load_models()
    kwargs = between_kwargs(config.env_kwargs, tasks)
    data = collect_trajectories(
        config.env_id,
        n_trajectories,
        config.horizon,
        policy=datasets.collection_policy(config),
        seed=config.seed + SEED_OFFSET,
        env_kwargs=kwargs,
        hold_probability=config.hold_probability,
        progress_bar=False,
    )
    full = data.lengths == data.horizon
    features = {name: array[full, -1] for name, array in models.features(data).items()}
    rows = []
    for name, task in tasks.items():
        values = data.hidden_params[name].to_numpy(np.float64)[full]
        between = "between the training values" if task["kind"] == "classification" else "fresh"
        for label, array in features.items():
            rho = spearmanr(pdist(array, "cityblock"), pdist(values[:, None], "cityblock"))[0]
            rows.append(
                {
                    "run": run.name,
                    "env": env_label(config.to_dict()),
                    "parameter": name,
                    "values": between,
                    "features": label,
                    "spearman": round(float(rho), 3),
                    "n_trajectories": int(full.sum()),
                }
            )
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="finished run folders")
    parser.add_argument("--n-trajectories", type=int, default=N_TRAJECTORIES)
    parser.add_argument("--csv", type=Path, default=None, help="write the table here too")
    args = parser.parse_args(argv)
    table = pd.concat(
        [distance_correlations(run, args.n_trajectories) for run in args.runs], ignore_index=True
    )
    print(table.to_markdown(index=False))
    if args.csv is not None:
        atomic_write_text(args.csv, table.to_csv(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
