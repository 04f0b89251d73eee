"""``hp-analyze sweep``: runs over configurations (envs x settings x env kwargs) and training
seeds, as Ray tasks or local processes, each an ordinary run folder; finished cells are kept on
a rerun; then the pooled tables (:mod:`~sb3_hiddenparam.pipeline.pooling`) and the figure."""

from __future__ import annotations

import dataclasses
import itertools
import json
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.models.base import check_device
from sb3_hiddenparam.models.precision import resolve_precision
from sb3_hiddenparam.pipeline.config import PipelineConfig, default_config
from sb3_hiddenparam.pipeline.executor import run_cells
from sb3_hiddenparam.pipeline.pooling import (  # noqa: F401  (their names here before)
    BOOTSTRAP_REPS,
    POOLED_COLUMNS,
    STATE_EFFECT_COLUMNS,
    _pool_imagined,
    _pool_state_effects,
    _pool_sweep,
    plot_pooled,
    pool_imagined,
    pool_state_effects,
    pool_sweep,
)
from sb3_hiddenparam.pipeline.run import run_pipeline
from sb3_hiddenparam.pipeline.run_folder import CHECKPOINT_DIR
from sb3_hiddenparam.type_aliases import PathLike

#: The keys of one configuration: the env id, and optionally its kwargs, settings and a
#: description (for the reader; not used).
CONFIGURATION_KEYS = ("env", "env_kwargs", "settings", "description")
#: The files a sweep writes into its folder, beside one folder per configuration.
SWEEP_FILES = (
    "cells.csv",
    "pooled.csv",
    "pooled.png",
    "pooled_state_effects.csv",
    "pooled_imagined.csv",
)


def check_configurations(configurations: Any) -> dict[str, dict[str, Any]]:
    """
    Check configurations as ``hp-analyze sweep --configs`` and ``count --configs`` read them
    (a JSON object, e.g. from a file): name -> ``{"env": id, "env_kwargs": {...},
    "settings": {...}, "description": ...}`` (``experiments/count_configs.json`` holds those
    of the docs' count).

    :param configurations: the mapping
    :return: name -> configuration with every key (empty kwargs and settings where not given)
    :raises ValueError: naming the configuration and the key that is wrong
    """
    if not isinstance(configurations, Mapping) or not configurations:
        raise ValueError(
            'configurations must be a non-empty JSON object: name -> {"env": "<id>", '
            '"env_kwargs": {...}, "settings": {...}}'
        )
    checked = {}
    for name, configuration in configurations.items():
        if not isinstance(configuration, Mapping) or not isinstance(configuration.get("env"), str):
            raise ValueError(f'configuration {name!r} must be an object with an "env" id')
        unknown = sorted(set(configuration) - set(CONFIGURATION_KEYS))
        if unknown:
            raise ValueError(
                f"configuration {name!r} has unknown keys {unknown}; its keys are "
                f"{list(CONFIGURATION_KEYS)}"
            )
        for key in ("env_kwargs", "settings"):
            if not isinstance(configuration.get(key, {}), Mapping):
                raise ValueError(f"configuration {name!r}: {key!r} must be an object")
        checked[str(name)] = {
            "env": configuration["env"],
            "env_kwargs": dict(configuration.get("env_kwargs", {})),
            "settings": dict(configuration.get("settings", {})),
        }
    return checked


def load_configurations(*paths: PathLike) -> dict[str, dict[str, Any]]:
    """
    The configurations of JSON files (:func:`check_configurations`), in order, e.g.
    ``load_configurations(*sorted(Path("experiments").glob("count_configs*.json")))``.

    :param paths: the files
    :return: name -> configuration
    :raises ValueError: naming the file, for a name given twice or a bad configuration
    """
    configurations: dict[str, dict[str, Any]] = {}
    for path in paths:
        try:
            found = check_configurations(json.loads(Path(path).read_text()))
        except (OSError, json.JSONDecodeError, ValueError) as error:
            raise ValueError(f"{path}: {error}") from error
        twice = sorted(set(found) & set(configurations))
        if twice:
            raise ValueError(f"{path}: the configurations {twice} are named in an earlier file")
        configurations.update(found)
    return configurations


def grid_configurations(
    envs: Sequence[str],
    *,
    settings: Mapping[str, Any] | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    settings_grid: Mapping[str, Sequence[Any]] | None = None,
    env_kwargs_grid: Mapping[str, Sequence[Any]] | None = None,
) -> dict[str, dict[str, Any]]:
    """
    The configurations of a grid: every env with every combination of the grid's values,
    named by the env and the grid values (``"HP-MountainCar-v0,n_epochs=60"``).

    :param envs: env ids
    :param settings: settings of every configuration (``PipelineConfig`` fields)
    :param env_kwargs: env kwargs of every configuration
    :param settings_grid: setting -> the values to try
    :param env_kwargs_grid: env kwarg -> the values to try
    :return: name -> configuration (:func:`check_configurations`)
    """
    if isinstance(envs, str) or not envs:
        raise ValueError(f"envs must be a non-empty list of env ids, got {envs!r}")
    grids = []
    for label, grid in (("settings_grid", settings_grid), ("env_kwargs_grid", env_kwargs_grid)):
        grid = dict(grid or {})
        for key, values in grid.items():
            if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or not values:
                raise ValueError(
                    f"{label}[{key!r}] must be a non-empty list of values, got {values!r}"
                )
        grids.append(grid)
    configurations = {}
    for env in envs:
        for values in itertools.product(*grids[0].values(), *grids[1].values()):
            chosen = dict(zip([*grids[0], *grids[1]], values, strict=True))
            name = env + "".join(f",{key}={_compact(value)}" for key, value in chosen.items())
            configurations[name] = {
                "env": env,
                "env_kwargs": {**(env_kwargs or {}), **{k: chosen[k] for k in grids[1]}},
                "settings": {**(settings or {}), **{k: chosen[k] for k in grids[0]}},
            }
    return check_configurations(configurations)


def _compact(value: Any) -> str:
    return json.dumps(value, separators=(",", ":"))


@dataclass(frozen=True)
class SweepCell:
    """
    One run of a sweep: a configuration and a training seed, and its run folder.

    :param configuration: the configuration's name
    :param env: the env id
    :param seed: the training seed
    :param folder: the run folder
    :param env_kwargs: the env's kwargs
    :param settings: ``PipelineConfig`` fields over the env's preset
    :param quick: the tiny budget of ``--quick``
    :param auto: the automatic settings instead of the env's preset
    """

    configuration: str
    env: str
    seed: int
    folder: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    quick: bool = False
    auto: bool = False

    @property
    def key(self) -> str:
        """``<configuration>/seed<s>``."""
        return f"{self.configuration}/seed{self.seed}"

    def config(self) -> PipelineConfig:
        """The run's settings."""
        return default_config(
            self.env,
            quick=self.quick,
            seed=self.seed,
            env_kwargs=self.env_kwargs,
            overrides=self.settings,
            auto=self.auto,
        )

    def finished(self) -> bool:
        """
        Whether the run folder holds a finished run (its report, and no checkpoints) of this
        cell's settings. A ``precision`` of ``"auto"`` on either side matches the precision it
        resolves to here, as the run recorded it.

        :raises ValueError: if it holds a finished run with other settings (naming them)
        """
        folder = Path(self.folder)
        if not (folder / "config.json").is_file() or (folder / CHECKPOINT_DIR).exists():
            return False
        meta = json.loads((folder / "config.json").read_text())
        saved = PipelineConfig.from_saved(meta["config"])
        wanted = self.config()
        if wanted.probe == "auto":  # a run records the probe "auto" stood for
            wanted = dataclasses.replace(wanted, probe=saved.probe)
        if "auto" in (wanted.precision, saved.precision):  # the same arithmetic, however named
            here = resolve_precision(wanted.precision, check_device(wanted.device))
            if here == meta.get("precision", saved.precision):
                wanted = dataclasses.replace(wanted, precision=saved.precision)
        differ = saved.differences(wanted, now="here")
        if differ:
            raise ValueError(
                f"{folder} holds a finished run with other settings ({'; '.join(differ)}): "
                "remove it, or sweep into another --out"
            )
        return True


def folder_name(configuration: str) -> str:
    """A configuration's folder name: its name with characters a path may not hold as ``_``."""
    return re.sub(r"[^A-Za-z0-9._,=+\-\[\]]", "_", configuration)


def sweep_cells(
    configurations: Mapping[str, Any],
    seeds: Sequence[int],
    out: PathLike,
    *,
    quick: bool = False,
    auto: bool = False,
) -> list[SweepCell]:
    """
    The cells of a sweep, every configuration once before the next seed, each in
    ``<out>/<configuration>/seed<s>``.

    :param configurations: name -> configuration (:func:`check_configurations`)
    :param seeds: training seeds
    :param out: the sweep's folder
    :param quick: the tiny budget of ``--quick``
    :param auto: the automatic settings instead of the presets
    :return: the cells
    """
    configurations = check_configurations(configurations)
    if not seeds:
        raise ValueError("seeds must name at least one training seed")
    names = {folder_name(name) for name in configurations}
    if len(names) < len(configurations):
        raise ValueError("two configurations share a folder name; name them apart")
    return [
        SweepCell(
            name,
            configuration["env"],
            int(seed),
            str(Path(out) / folder_name(name) / f"seed{int(seed)}"),
            configuration["env_kwargs"],
            configuration["settings"],
            quick,
            auto,
        )
        for seed in seeds
        for name, configuration in configurations.items()
    ]


def run_sweep_cell(cell: SweepCell, threads: int) -> float:
    """
    One cell's run (``run_pipeline``, continuing an interrupted one from its checkpoints).

    :param cell: the cell
    :param threads: torch threads (set by the executor)
    :return: the run's total seconds
    """
    import gym_hp_envs  # noqa: F401  (registers the HP-* ids in a fresh worker)

    result = run_pipeline(cell.config(), cell.folder, progress_bar=False, resume=True)
    return float(result.timings["total"])


@dataclass
class SweepResult:
    """
    What :func:`run_sweep` produced.

    :param cells: one row per cell: ``configuration``, ``env``, ``seed``, ``status``
        (``"kept"``: finished before; ``"finished"``, ``"failed"``), ``seconds``, ``error``,
        ``folder`` (``cells.csv``)
    :param pooled: :func:`pool_sweep` (``pooled.csv``)
    :param figure: the pooled figure (``None`` when nothing is pooled)
    :param state_effects: :func:`pool_state_effects` (``pooled_state_effects.csv``)
    :param imagined: :func:`pool_imagined` (``pooled_imagined.csv``)
    """

    cells: pd.DataFrame
    pooled: pd.DataFrame
    figure: Path | None
    state_effects: pd.DataFrame
    imagined: pd.DataFrame


def run_sweep(
    cells: Sequence[SweepCell],
    out: PathLike,
    *,
    backend: str = "auto",
    address: str | None = None,
    cpus_per_task: int = 1,
    max_workers: int | None = None,
    progress_bar: bool = True,
    summarize_only: bool = False,
    log: Callable[[str], Any] = print,
) -> SweepResult:
    """
    Run the unfinished cells (:func:`~.executor.run_cells`: Ray tasks by default, local
    processes without Ray), keep the finished ones, then write ``cells.csv``, ``pooled.csv``,
    ``pooled.png``, ``pooled_state_effects.csv`` and ``pooled_imagined.csv`` into ``out``. An
    interrupted cell continues from its checkpoints; a failing cell is reported and does not
    stop the others.

    :param cells: from :func:`sweep_cells`
    :param out: the sweep's folder
    :param backend: ``"auto"``, ``"ray"``, ``"processes"`` or ``"serial"``
    :param address: an existing Ray cluster
    :param cpus_per_task: CPUs (torch threads) per cell
    :param max_workers: cells at once (default: the CPUs over ``cpus_per_task``)
    :param progress_bar: a bar over the cells
    :param summarize_only: run nothing; pool the finished cells
    :param log: where progress lines go
    :return: the tables and the figure
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    done = [cell.finished() for cell in cells]
    kept = [cell for cell, finished in zip(cells, done, strict=True) if finished]
    todo = [] if summarize_only else [c for c, f in zip(cells, done, strict=True) if not f]
    if kept:
        log(f"{len(kept)} of {len(cells)} cells finished before: kept")
    outcomes = {
        outcome.key: outcome
        for outcome in run_cells(
            run_sweep_cell,
            todo,
            [cell.key for cell in todo],
            backend=backend,
            address=address,
            cpus_per_task=cpus_per_task,
            max_workers=max_workers,
            progress_bar=progress_bar,
            desc="sweep",
            log=log,
        )
    }
    rows = []
    for cell, finished in zip(cells, done, strict=True):
        outcome = outcomes.get(cell.key)
        status = "kept" if finished else "not run" if outcome is None else outcome.status
        rows.append(
            {
                "configuration": cell.configuration,
                "env": cell.env,
                "seed": cell.seed,
                "status": status,
                "seconds": np.nan if outcome is None else outcome.seconds,
                "error": "" if outcome is None else outcome.error,
                "folder": cell.folder,
            }
        )
    table = pd.DataFrame(rows)
    atomic_write_text(out / "cells.csv", table.to_csv(index=False))
    # the cells kept or finished now: read once, not again by each pooled table
    ready = [row["status"] in ("kept", "finished") for row in rows]
    finished_cells = [cell for cell, ok in zip(cells, ready, strict=True) if ok]
    pooled = _pool_sweep(finished_cells)
    atomic_write_text(out / "pooled.csv", pooled.to_csv(index=False))
    figure = plot_pooled(pooled, out / "pooled.png") if len(pooled) else None
    effects = _pool_state_effects(finished_cells)
    atomic_write_text(out / "pooled_state_effects.csv", effects.to_csv(index=False))
    imagined = _pool_imagined(finished_cells)
    atomic_write_text(out / "pooled_imagined.csv", imagined.to_csv(index=False))
    return SweepResult(table, pooled, figure, effects, imagined)
