"""What the signal directions of the count's two parts of one trajectory hold, in finished
runs of ``hp-analyze run``.

The count (``sb3_hiddenparam.analysis.count``) counts what two views of each system share.
With two parts of one trajectory (``views="within"``: what the count read before, and
still reads for envs whose resets do not take the hidden parameters) a parameter is one such
thing, but so is a slow state that stays nearly constant over the trajectory (a puck that
has come to rest); that is why the count now reads two episodes of each system by default.
For each run and feature set this script takes fresh trajectories as ``views="within"``
does (same seed, window and gap), finds its signal directions and regresses each on three
candidate sources with the count's kNN (:func:`~sb3_hiddenparam.analysis.signal_sources`):

- ``parameters``: the true hidden parameters (never used by the count itself);
- ``constants``: the observed trajectory constants (a goal, a visible parameter);
- ``view_ends``: the observation at the end of each view (the state a stopped body keeps).

A direction that ``parameters`` does not explain, but ``view_ends`` does, counts a state.

    python experiments/count_directions.py runs/count_puck/puck_both/seed0 [RUN_DIR ...]
    python experiments/count_directions.py RUN_DIR --n-trajectories 100   # smaller, faster
    python experiments/count_directions.py RUN_DIR --snr-threshold 2      # the weak ones too
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from sb3_hiddenparam.io import atomic_write_text


def directions_of_run(
    run_dir: Path, n_trajectories: int, snr_threshold: float = 20.0
) -> pd.DataFrame:
    """The directions of every feature set of the run in ``run_dir`` with a signal-to-noise
    ratio above ``snr_threshold`` (the count's: 20) and the R^2 of each from the three
    sources, one row per (features, direction)."""
    from sb3_hiddenparam.analysis import observed_constants, signal_sources, split_views
    from sb3_hiddenparam.pipeline import RunFolder, datasets

    folder = RunFolder(run_dir)
    _, config = folder.read()
    models = folder.load_models()
    window = datasets.count_window(config)  # as the count reads two parts of a trajectory
    data = datasets.collect(config, "count", n_trajectories, horizon=3 * window)
    first, second, kept = split_views(data, window, window)
    sources = {
        "parameters": data.hidden_params.to_numpy(np.float64)[kept],
        "constants": observed_constants(data)[kept],
        "view_ends": np.c_[
            first.observations[:, -1].astype(np.float64),
            second.observations[:, -1].astype(np.float64),
        ],
    }
    views = [models.features(view) for view in (first, second)]
    tables = []
    for name in views[0]:
        table = signal_sources(
            views[0][name][:, -1],
            views[1][name][:, -1],
            sources,
            snr_threshold=snr_threshold,
            seed=config.seed,
        )
        tables.append(table.assign(run=str(run_dir), features=name))
    return pd.concat(tables, ignore_index=True)


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="report folders of hp-analyze run")
    parser.add_argument("--n-trajectories", type=int, default=1000, help="as the count (1000)")
    parser.add_argument("--out", type=Path, help="also write the table as CSV")
    parser.add_argument(
        "--snr-threshold",
        type=float,
        default=20.0,
        help="list the directions above this ratio (the count's: 20; lower shows the weak ones)",
    )
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    table = pd.concat(
        [directions_of_run(run, args.n_trajectories, args.snr_threshold) for run in args.runs]
    )
    columns = ["run", "features", "direction", "snr", *[c for c in table if c.startswith("r2_")]]
    table = table[columns]
    if args.out is not None:
        atomic_write_text(args.out, table.to_csv(index=False))
    with pd.option_context("display.width", 160, "display.max_rows", 200):
        print(table.round(2).to_string(index=False))
    return table


if __name__ == "__main__":
    main()
    sys.exit(0)
