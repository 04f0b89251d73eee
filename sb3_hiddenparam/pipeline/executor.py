"""Running independent cells (one function call each) as Ray tasks or in local processes:
what ``hp-analyze sweep`` and ``hp-analyze count`` run their runs with."""

from __future__ import annotations

import functools
import importlib.util
import os
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any

from tqdm.auto import tqdm

from sb3_hiddenparam.common import check_choice, check_int

#: ``"auto"``: Ray when it is installed (``pip install -e ".[ray]"``), else local processes;
#: ``"serial"``: one after the other in this process (for debugging).
BACKENDS = ("auto", "ray", "processes", "serial")


@dataclass
class CellOutcome:
    """
    How one cell went.

    :param key: the cell's name
    :param status: ``"finished"`` or ``"failed"``
    :param seconds: wall time of the call
    :param error: the exception and the end of its traceback (failed cells)
    :param value: what the function returned (finished cells)
    """

    key: str
    status: str
    seconds: float
    error: str = ""
    value: Any = None


def ray_installed() -> bool:
    """Whether ``ray`` can be imported (the ``ray`` extra)."""
    return importlib.util.find_spec("ray") is not None


def resolve_backend(backend: str, address: str | None = None) -> tuple[str, str]:
    """
    The backend ``backend`` stands for, and a line that says what runs where.

    :param backend: one of :data:`BACKENDS`
    :param address: an existing Ray cluster (``ray.init(address=...)``; needs Ray)
    :return: (``"ray"``, ``"processes"`` or ``"serial"``, the line)
    :raises ValueError: for an unknown backend, or Ray asked for (or an address given)
        without Ray installed
    """
    backend = check_choice(backend, "backend", BACKENDS)
    if backend == "auto":
        backend = "ray" if ray_installed() or address else "processes"
        if backend == "processes":
            return backend, (
                "ray is not installed (pip install -e '.[ray]'): the cells run in local processes"
            )
    if backend == "ray" and not ray_installed():
        raise ValueError(
            "backend 'ray' needs Ray: pip install -e '.[ray]' (or backend='processes')"
        )
    if address and backend != "ray":
        raise ValueError(f"address={address!r} is a Ray cluster's; it needs backend 'ray'")
    where = {
        "ray": f"Ray cluster at {address}" if address else "local Ray",
        "processes": "local processes",
        "serial": "this process, one after the other",
    }[backend]
    return backend, f"the cells run on {where}"


def run_cells(
    function: Callable[..., Any],
    cells: Sequence[Any],
    keys: Sequence[str],
    *,
    backend: str = "auto",
    address: str | None = None,
    cpus_per_task: int = 1,
    max_workers: int | None = None,
    progress_bar: bool = True,
    desc: str = "cells",
    log: Callable[[str], Any] = print,
    on_done: Callable[[CellOutcome], Any] | None = None,
) -> list[CellOutcome]:
    """
    Call ``function(cell, threads)`` for every cell, side by side, each with ``cpus_per_task``
    torch threads. A cell that raises (or whose worker dies) is reported as failed, with its
    error, and does not stop the others.

    :param function: a module-level function (local processes pickle it by name) of a cell
        and a thread count
    :param cells: the cells (picklable)
    :param keys: one name per cell, for the outcomes and the log
    :param backend: one of :data:`BACKENDS`
    :param address: an existing Ray cluster (default: a local Ray started here and shut down
        after, with ``max_workers * cpus_per_task`` CPUs if ``max_workers`` is given)
    :param cpus_per_task: CPUs (and torch threads) per cell
    :param max_workers: cells at once (default: the CPUs over ``cpus_per_task``)
    :param progress_bar: a tqdm bar over the cells
    :param desc: the bar's label
    :param log: where the backend line and each failure go
    :param on_done: called with each outcome as its cell ends, in the order they end (e.g. to
        write what has finished so far, so that a killed run keeps it)
    :return: one outcome per cell, in the order of ``cells``
    """
    if len(keys) != len(cells):
        raise ValueError(f"keys must name every cell ({len(cells)}), got {len(keys)}")
    cpus_per_task = check_int(cpus_per_task, "cpus_per_task", low=1)
    if max_workers is not None:
        max_workers = check_int(max_workers, "max_workers", low=1)
    backend, line = resolve_backend(backend, address)
    if not cells:
        return []
    log(line)
    workers = max_workers or max(1, (os.cpu_count() or 1) // cpus_per_task)
    bar = tqdm(total=len(cells), desc=desc, unit="cell", disable=not progress_bar)
    outcomes: dict[int, CellOutcome] = {}

    def done(index: int, outcome: CellOutcome) -> None:
        outcomes[index] = outcome
        if outcome.status == "failed":
            log(f"{outcome.key} failed: {outcome.error.splitlines()[-1]}")
        if on_done is not None:
            on_done(outcome)
        bar.update()

    jobs = list(enumerate(zip(keys, cells, strict=True)))
    if backend == "serial":
        for index, (key, cell) in jobs:
            done(index, guarded_call(function, key, cell, cpus_per_task))
    elif backend == "processes":
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            futures = {
                pool.submit(guarded_call, function, key, cell, cpus_per_task): (index, key)
                for index, (key, cell) in jobs
            }
            for future in as_completed(futures):
                index, key = futures[future]
                done(index, _outcome_of(future.result, key))
    else:
        _run_on_ray(function, jobs, address, cpus_per_task, max_workers, done)
    bar.close()
    return [outcomes[index] for index in range(len(cells))]


def guarded_call(function: Callable[..., Any], key: str, cell: Any, threads: int) -> CellOutcome:
    """``function(cell, threads)`` with ``threads`` torch threads; its exception, if any,
    becomes a failed outcome."""
    import torch as th

    th.set_num_threads(threads)
    start = time.perf_counter()
    try:
        value = function(cell, threads)
    except Exception:  # a failing cell is reported, the others go on
        return CellOutcome(key, "failed", time.perf_counter() - start, _short_traceback())
    return CellOutcome(key, "finished", time.perf_counter() - start, value=value)


def _short_traceback(lines: int = 12) -> str:
    return "".join(traceback.format_exc().splitlines(keepends=True)[-lines:]).rstrip()


def _outcome_of(result: Callable[[], Any], key: str) -> CellOutcome:
    """A worker's outcome, or a failed one where the worker itself died."""
    try:
        return result()
    except Exception as error:  # e.g. BrokenProcessPool, RayTaskError, WorkerCrashedError
        return CellOutcome(key, "failed", 0.0, f"the worker died: {type(error).__name__}: {error}")


def _run_on_ray(
    function: Callable[..., Any],
    jobs: Sequence[tuple[int, tuple[str, Any]]],
    address: str | None,
    cpus_per_task: int,
    max_workers: int | None,
    done: Callable[[int, CellOutcome], None],
) -> None:
    """The cells as Ray tasks of ``cpus_per_task`` CPUs each."""
    import ray

    started = not ray.is_initialized()
    if started:
        options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address:
            options["address"] = address
        elif max_workers:
            options["num_cpus"] = max_workers * cpus_per_task
        ray.init(**options)
    try:
        task = ray.remote(num_cpus=cpus_per_task, max_retries=0)(guarded_call)
        pending = {
            task.remote(function, key, cell, cpus_per_task): (index, key)
            for index, (key, cell) in jobs
        }
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            index, key = pending.pop(ready[0])
            done(index, _outcome_of(functools.partial(ray.get, ready[0]), key))
    finally:
        if started:
            ray.shutdown()
