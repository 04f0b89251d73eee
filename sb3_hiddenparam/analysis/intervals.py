"""Interval estimates over training seeds: the stratified bootstrap of ``rliable``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from sb3_hiddenparam.common import as_float_array, check_float, check_int


def stratified_bootstrap(
    scores: Any,
    statistic: Callable[[np.ndarray], float] = np.mean,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """
    A statistic of ``(n_runs, n_tasks)`` scores and its stratified-bootstrap interval: the
    runs (e.g. training seeds) are resampled with replacement within each task (column, e.g.
    an evaluation set or an env), as ``rliable.library.StratifiedBootstrap`` does, and the
    interval is the percentile interval of the statistic over the resamples. (``rliable``'s
    ``library`` module needs ``arch<8``, which does not import with pandas 3, so the
    resampling is done here.)

    :param scores: (n_runs, n_tasks) scores; one task may be given as a 1-D array of runs
    :param statistic: maps a (n_runs, n_tasks) array to a number (default: the mean; e.g.
        ``rliable.metrics.aggregate_iqm``)
    :param reps: bootstrap resamples
    :param confidence: coverage of the interval
    :param seed: seed of the resampling
    :return: (the statistic of ``scores``, interval low, interval high); with one run the
        interval is the point
    """
    as_float_array(scores, "scores")  # finite numbers, or an error naming the field
    values = np.asarray(scores, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2 or values.size == 0:
        raise ValueError(f"scores must be a non-empty (n_runs, n_tasks) array, got {values.shape}")
    reps = check_int(reps, "reps", low=1)
    confidence = check_float(
        confidence, "confidence", low=0.0, high=1.0, low_open=True, high_open=True
    )
    point = float(statistic(values))
    n_runs, n_tasks = values.shape
    if n_runs == 1:
        return point, point, point
    rng = np.random.default_rng(seed)
    columns = np.arange(n_tasks)
    draws = [
        statistic(values[rng.integers(0, n_runs, (n_runs, n_tasks)), columns]) for _ in range(reps)
    ]
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(draws, [tail, 100 - tail])
    return point, float(low), float(high)
