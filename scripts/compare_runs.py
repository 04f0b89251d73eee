"""Compare two finished run folders: the fitted models (every tensor and the metadata of each
safetensors file in ``models/``) and the estimation tables, e.g. a run on an env and the run on
the file ``hp-analyze collect`` wrote for it (they must be the same, bit for bit):

    hp-analyze collect --env HP-MountainCar-v0 --out runs/mc.safetensors
    hp-analyze run --env HP-MountainCar-v0 --out runs/mc_env
    hp-analyze run --data runs/mc.safetensors --out runs/mc_data
    python scripts/compare_runs.py runs/mc_env runs/mc_data

It prints one row per file and exits 1 if any differs. (The files' bytes may differ where the
contents do not: safetensors writes the metadata's keys in no fixed order.)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from safetensors import safe_open

#: The estimation tables compared, besides the models.
TABLES = ("results.csv", "results_per_seed.csv")


def _model_row(first: Path, second: Path) -> dict[str, object]:
    if not second.is_file():
        return {"file": f"models/{first.name}", "identical": False, "detail": "missing"}
    with safe_open(first, "numpy") as a, safe_open(second, "numpy") as b:
        keys = sorted(a.keys())
        if keys != sorted(b.keys()):
            detail = "other tensors"
        elif a.metadata() != b.metadata():
            detail = "other metadata"
        else:
            differ = [k for k in keys if not np.array_equal(a.get_tensor(k), b.get_tensor(k))]
            detail = f"{len(differ)} of {len(keys)} tensors differ" if differ else ""
    detail = detail or f"{len(keys)} tensors and the metadata identical"
    return {"file": f"models/{first.name}", "identical": "identical" in detail, "detail": detail}


def compare_runs(first: Path, second: Path) -> pd.DataFrame:
    """
    One row per model file and table of ``first``: whether ``second`` holds the same.

    :param first: a finished run folder
    :param second: another
    :return: columns ``file``, ``identical``, ``detail``
    """
    rows = [_model_row(p, second / "models" / p.name) for p in sorted(first.glob("models/*"))]
    for name in TABLES:
        if (first / name).is_file():
            same = (second / name).is_file() and pd.read_csv(first / name).equals(
                pd.read_csv(second / name)
            )
            rows.append({"file": name, "identical": same, "detail": "" if same else "differs"})
    if not rows:
        raise ValueError(f"{first} holds no models/ and no {TABLES}: not a finished run")
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("first", type=Path, help="a finished run folder")
    parser.add_argument("second", type=Path, help="another")
    args = parser.parse_args(argv)
    table = compare_runs(args.first, args.second)
    print(table.to_markdown(index=False))
    return 0 if table["identical"].all() else 1


if __name__ == "__main__":
    sys.exit(main())
