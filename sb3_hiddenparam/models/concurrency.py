"""Fitting several models at once on a few CPU cores: one Python thread and one torch thread
each."""

from __future__ import annotations

import time
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any, TypeVar

import torch as th

from sb3_hiddenparam.common import check_int
from sb3_hiddenparam.data.dataset import TrajectoryDataset

#: A model with ``fit(data, **kwargs)`` and a ``_progress_position`` (its tqdm row).
FittedModel = TypeVar("FittedModel")


@contextmanager
def torch_threads(n_threads: int) -> Iterator[None]:
    """Run a block with ``n_threads`` torch intra-op threads, restoring the setting after."""
    previous = th.get_num_threads()
    th.set_num_threads(n_threads)
    try:
        yield
    finally:
        th.set_num_threads(previous)


def fit_concurrently(
    models: Sequence[FittedModel],
    data: TrajectoryDataset,
    fit_kwargs: Sequence[Mapping[str, Any]] | None = None,
    durations: list[float] | None = None,
    max_workers: int | None = None,
) -> list[FittedModel]:
    """
    Fit several world models (stateful or stateless) side by side, one Python thread and one
    torch thread each, as many at once as torch has threads (cores).

    The networks are small, so torch gains little from splitting one operation over cores,
    while independent models keep every core busy (torch releases the GIL inside its
    operations): on 2 cores this is about twice as fast as fitting them one after the other.
    Each model has its own seeded generators, so results do not depend on the scheduling.

    :param models: unfitted models
    :param data: training trajectories
    :param fit_kwargs: keyword arguments of each model's ``fit`` (e.g. ``checkpoint_path``,
        ``resume_from``), one mapping per model (default: none); a ``"data"`` entry fits that
        model on those trajectories instead (e.g. told the hidden parameters), and a ``"then"``
        entry is called with the fitted model in the same thread right after its fit (e.g. to
        fit the embedder on the time-invariant model while the others still fit; not counted
        in ``durations``)
    :param durations: if given, filled with each model's fit time in seconds, in the order of
        ``models`` (the fits run side by side, so their times overlap)
    :param max_workers: models fitted at once, in the order given (default: torch's thread
        count when called, i.e. the cores it would use: more threads than cores only make
        them wait for each other; in a sweep cell of one CPU the models go one after the other)
    :return: the fitted models
    """
    kwargs = list(fit_kwargs) if fit_kwargs is not None else [{} for _ in models]
    if len(kwargs) != len(models):
        raise ValueError(f"fit_kwargs must hold one mapping per model ({len(models)})")
    for position, model in enumerate(models):
        model._progress_position = position  # type: ignore[attr-defined]
    if not models:
        return []
    workers = check_int(max_workers, "max_workers", low=1) if max_workers else th.get_num_threads()
    with torch_threads(1), ThreadPoolExecutor(max_workers=min(len(models), workers)) as pool:
        jobs = zip(models, kwargs, strict=True)
        timed = list(pool.map(lambda job: fit_with_options(job[0], data, dict(job[1])), jobs))
    if durations is not None:
        durations[:] = [seconds for _, seconds in timed]
    return [model for model, _ in timed]


def fit_with_options(
    model: FittedModel, data: TrajectoryDataset, options: dict[str, Any]
) -> tuple[FittedModel, float]:
    """
    One model's fit as :func:`fit_concurrently` runs it, in this thread.

    :param model: the unfitted model
    :param data: training trajectories (unless ``options`` has ``"data"``)
    :param options: its ``fit_kwargs`` entry (consumed: ``"data"`` and ``"then"`` as in
        :func:`fit_concurrently`, the rest passed to ``fit``)
    :return: the fitted model and its fit time in seconds (without ``"then"``)
    """
    then = options.pop("then", None)
    start = time.perf_counter()
    fitted = model.fit(options.pop("data", data), **options)  # type: ignore[attr-defined]
    seconds = time.perf_counter() - start
    if then is not None:
        then(fitted)
    return fitted, seconds
