"""The probes' floor: their score when the features are the true hidden parameters.

With several hidden parameters the kNN estimates each from neighbours that must be close in
every parameter, so even perfect features leave it an error
(:func:`sb3_hiddenparam.analysis.probe_floor`). This measures it for one to three uniform
parameters with the paper's protocol (30 labelled and 100 test trajectories, k = 5), for the
kNN and the linear probe, and writes the docs' table:

    python scripts/probe_floor.py --csv docs/results/probe_floor.csv
    python scripts/probe_floor.py --quick                 # 5 draws, a smoke run
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from sb3_hiddenparam.analysis import probe_floor
from sb3_hiddenparam.io import atomic_write_text

#: The uniform parameters, in the order they are added (their ranges do not change a
#: normalised score; they differ to show it).
RANGES = {"a": (0.0, 1.0), "b": (-20.0, 20.0), "c": (0.0, 0.5)}
PROBES = {"knn": "kNN", "linear": "linear"}
FLOOR = "floor: normalised MAE of each parameter"


def floor_table(
    *, n_draws: int = 200, n_labelled: int = 30, n_test: int = 100, n_neighbors: int = 5
) -> pd.DataFrame:
    """One row per (number of parameters, probe): the mean of the parameters' floors."""
    rows = []
    for probe, label in PROBES.items():
        for count in range(1, len(RANGES) + 1):
            tasks = {
                name: {"kind": "regression", "low": low, "high": high}
                for name, (low, high) in list(RANGES.items())[:count]
            }
            floor = probe_floor(
                tasks,
                n_labelled=n_labelled,
                n_test=n_test,
                n_neighbors=n_neighbors,
                n_draws=n_draws,
                probe=probe,
            )
            rows.append(
                {
                    "hidden parameters (each uniform)": count,
                    "probe": label,
                    "k": n_neighbors if probe == "knn" else "",
                    "labelled": n_labelled,
                    "test": n_test,
                    FLOOR: f"{float(np.mean(floor)):.3f}",
                }
            )
    return pd.DataFrame(rows)


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=200, help="draws averaged (200)")
    parser.add_argument("--csv", type=Path, help="write the table here")
    parser.add_argument("--quick", action="store_true", help="5 draws, a smoke run")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    table = floor_table(n_draws=5 if args.quick else args.draws)
    print(table.to_markdown(index=False))
    print(f"({time.perf_counter() - start:.1f} s)")
    if args.csv is not None:
        atomic_write_text(args.csv, table.to_csv(index=False))
    return table


if __name__ == "__main__":
    main()
