"""The disentanglement scores on synthetic features whose answers are known, and their cost.

How much the scores depend on the choices behind them: DCI on its regressor (features that are
the parameters rotated by 15 degrees, scored with gradient boosting and with the Lasso), MIG's
binned estimate on its bias (features that are the parameters themselves), and the time of a
:func:`~sb3_hiddenparam.analysis.disentanglement_scores` call on features of the pipeline's
size, ``(1000, 64)``, and of DCI with each regressor. Writes the docs' table:

    python scripts/disentanglement_checks.py --csv docs/results/disentanglement_checks.csv
    python scripts/disentanglement_checks.py --quick      # 300 rows, a smoke run
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from sb3_hiddenparam.analysis import dci, disentanglement_scores, mig
from sb3_hiddenparam.io import atomic_write_text


def uniform_params(n: int, k: int, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    return pd.DataFrame({name: rng.uniform(size=n) for name in "abc"[:k]})


def rotated(params: pd.DataFrame, degrees: float) -> np.ndarray:
    """The first two parameters rotated by ``degrees`` in their plane."""
    angle = math.radians(degrees)
    rotation = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    return params.to_numpy()[:, :2] @ rotation.T


def mixed_features(params: pd.DataFrame, dims: int = 64, seed: int = 1) -> np.ndarray:
    """``dims`` features: random mixtures of the parameters plus noise (a feature set's size)."""
    rng = np.random.default_rng(seed)
    mixing = rng.normal(size=(params.shape[1], dims))
    return params.to_numpy() @ mixing + 0.1 * rng.normal(size=(len(params), dims))


def seconds(call: Callable[[], object], repeats: int) -> float:
    """The best of ``repeats`` timings of ``call``."""
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - start)
    return best


def checks(n: int = 1000, repeats: int = 3) -> pd.DataFrame:
    """The table: one row per check."""
    two, three = uniform_params(n, 2), uniform_params(n, 3)
    turned = rotated(two, 15.0)
    rows = [
        (
            "DCI disentanglement of features rotated by 15 degrees, gradient boosting",
            f"{dci(turned, two).disentanglement:.2f}",
        ),
        ("the same with the Lasso", f"{dci(turned, two, regressor='lasso').disentanglement:.2f}"),
        (
            "MIG of features that are the parameters themselves, "
            f"N = {n} (the binned estimate's bias)",
            f"{mig(two.to_numpy(), two).mig:.2f}",
        ),
    ]
    features2, features3 = mixed_features(two), mixed_features(three)
    timings = [
        (
            f"disentanglement_scores on ({n}, 64) features and two parameters, one CPU core",
            lambda: disentanglement_scores({"features": features2}, two),
        ),
        (
            "the same with three parameters",
            lambda: disentanglement_scores({"features": features3}, three),
        ),
        ("of it, DCI's gradient boosting", lambda: dci(features2, two)),
        ("DCI with the random forest instead", lambda: dci(features2, two, regressor="forest")),
        ("DCI with the Lasso instead", lambda: dci(features2, two, regressor="lasso")),
    ]
    rows += [(check, f"{seconds(call, repeats):.2f} s") for check, call in timings]
    return pd.DataFrame(rows, columns=["check", "value"])


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--csv", type=Path, help="write the table here")
    parser.add_argument("--quick", action="store_true", help="300 rows, one timing, a smoke run")
    args = parser.parse_args(argv)
    table = checks(n=300, repeats=1) if args.quick else checks()
    print(table.to_markdown(index=False))
    if args.csv is not None:
        atomic_write_text(args.csv, table.to_csv(index=False))
    return table


if __name__ == "__main__":
    main()
