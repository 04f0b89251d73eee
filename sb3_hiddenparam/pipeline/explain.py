"""``hp-analyze explain RUN_DIR``: the structure and understanding stages of a finished run
from its saved models, and the state-effect checks (the parameter held, the GRU's seed
varied)."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import pandas as pd

from sb3_hiddenparam.analysis.state_effects import (
    check_same_training_data,
    state_effects,
    summarize_state_effects,
)
from sb3_hiddenparam.data.dataset import TrajectoryDataset
from sb3_hiddenparam.models.concurrency import fit_concurrently
from sb3_hiddenparam.models.recurrent import RecurrentWorldModel
from sb3_hiddenparam.models.stateless import MLPWorldModel
from sb3_hiddenparam.pipeline import datasets
from sb3_hiddenparam.pipeline.config import PipelineConfig
from sb3_hiddenparam.pipeline.report import report_tasks, write_reports
from sb3_hiddenparam.pipeline.run_folder import RunFolder
from sb3_hiddenparam.pipeline.sections import report_sections, state_effect_check_lines
from sb3_hiddenparam.pipeline.stages import (
    ExplainResult,
    compare_probes_for_models,
    run_probe_floor,
    state_effect_model,
    structure_stage,
    understanding_stage,
)
from sb3_hiddenparam.type_aliases import PathLike

#: The held parameter's range, as a share of its prior's span (a prior needs two ends).
HELD_WIDTH = 1e-6


def stateless_models(
    run_dir: PathLike | RunFolder,
    config: PipelineConfig,
    world_model: RecurrentWorldModel,
    *,
    data: TrajectoryDataset | None = None,
    progress_bar: bool = False,
    fit: Callable[[Sequence[MLPWorldModel], TrajectoryDataset], Any] | None = None,
) -> list[MLPWorldModel]:
    """
    The run's stateless models, one per seed ``0 .. n_stateless_seeds - 1``: loaded from
    ``models/`` where saved, else fitted with the world model's budget on its training data
    (``data``, or collected again with the run's settings: collection is seeded, so it is the
    same data) and saved.

    :param run_dir: the run folder (or its :class:`RunFolder`)
    :param config: the run's settings
    :param world_model: the stateful model they are compared with
    :param data: the training data (default: collected again)
    :param progress_bar: show progress bars
    :param fit: fits several models on the data (default: ``fit_concurrently``, one thread
        each)
    :return: the models
    :raises ValueError: if a saved model or the data is not the world model's (the data is
        checked before any model is fitted: collected again after the env's dynamics changed,
        it is other data)
    """
    folder = run_dir if isinstance(run_dir, RunFolder) else RunFolder(run_dir)
    seeds = range(config.n_stateless_seeds)
    saved = folder.load_stateless(seeds)
    for model in saved.values():
        check_same_training_data(world_model, model)
    todo = [seed for seed in seeds if seed not in saved]
    if todo:
        if data is None:
            data = datasets.collect(config, "train", config.n_train, progress_bar=progress_bar)
        _check_training_data(world_model, data)
        new = [MLPWorldModel.matching(world_model, seed=s, progress_bar=progress_bar) for s in todo]
        (fit or fit_concurrently)(new, data)
        for model in new:
            check_same_training_data(world_model, model)
            model.save(folder.stateless_file(model.seed))
            saved[model.seed] = model
    return [saved[seed] for seed in seeds]


def _check_training_data(world_model: RecurrentWorldModel, data: TrajectoryDataset) -> None:
    """That ``data`` is the data ``world_model`` was fitted on, where the model keeps its
    digest: checked before the stateless models are fitted, not after."""
    expected = (world_model.data_metadata_ or {}).get("digest")
    found = data.digest()
    if expected is not None and found != expected:
        raise ValueError(
            f"the stateless models need the world model's training data, and these "
            f"trajectories are other data (digest {found[:12]}... against the world model's "
            f"{expected[:12]}...): collected again with the run's settings, they differ when "
            "the env's dynamics or the collection changed since the run (e.g. a newer version "
            "of the env); run `hp-analyze run` again to refit the run with the present env"
        )


def explain_run(
    run_dir: PathLike,
    *,
    progress_bar: bool = True,
    null: bool = False,
    null_value: float | None = None,
    seeds: Sequence[int] | None = None,
) -> ExplainResult:
    """
    ``hp-analyze explain RUN_DIR``: the structure and understanding stages from a finished
    run's saved models, fitting only what is missing (the stateless models, saved into
    ``models/``; with several parameters, ``probe_comparison.csv`` if the run has none), then
    ``report.md`` and ``report.html`` written again with their sections. Optionally the
    state-effect checks, each with its own fits: ``null`` (:func:`state_effect_null`) and
    ``seeds`` (:func:`state_effect_seeds`), whose tables join the report.

    :param run_dir: the report folder of a finished ``hp-analyze run``
    :param progress_bar: show progress bars
    :param null: also measure the state effects with the hidden parameter held fixed
    :param null_value: the held value (default: the middle of the prior)
    :param seeds: also pool the state effects over these stateful-model seeds
    :return: the understanding stage's result
    """
    folder = RunFolder(run_dir)
    meta, config = folder.read()
    if config.n_stateless_seeds < 1:
        config.n_stateless_seeds = 3  # a run without the stage: explain with the default
    models = folder.load_models()
    start = time.perf_counter()
    stateless = stateless_models(folder, config, models.baseline, progress_bar=progress_bar)
    fit_s = time.perf_counter() - start
    structure = structure_stage(folder, config, models)
    told = folder.load_told(list(meta.get("tasks") or {}))
    result = understanding_stage(folder, config, models, stateless, told)
    result.timings = {"fit_stateless": fit_s, **result.timings}
    checks = result.checks
    if null:
        start = time.perf_counter()
        checks["null"] = state_effect_null(folder, value=null_value)
        result.timings["state_effect_null"] = time.perf_counter() - start
    if seeds:
        start = time.perf_counter()
        checks["seeds"] = state_effect_seeds(folder, seeds)
        result.timings["state_effect_seeds"] = time.perf_counter() - start
    meta["structure_timings_s"] = structure.timings
    meta.setdefault("timings_s", {})
    meta["explain_timings_s"] = result.timings
    folder.write_meta(meta)
    summary = folder.read_csv("results.csv")
    history = folder.read_csv("training_history.csv")
    tasks = report_tasks(meta)
    comparison = None
    if len(tasks) > 1:  # several parameters: every probe (scored here for an older run)
        if folder.file("probe_comparison.csv").is_file():
            comparison = folder.read_csv("probe_comparison.csv")
        else:
            floor = meta.get("probe_floor") or run_probe_floor(config, tasks)
            comparison = compare_probes_for_models(config, tasks, summary, floor, models)
            folder.write_csv("probe_comparison.csv", comparison)
    sections = report_sections(config, structure, result, comparison)
    sections += state_effect_check_lines(checks, config)
    write_reports(folder.out, summary, meta, history, sections)
    return result


def held_env_kwargs(
    env_kwargs: Mapping[str, Any], task: Mapping[str, Any], name: str, value: float | None
) -> tuple[dict[str, Any], float]:
    """
    The run's env kwargs with ``name`` held at ``value`` (default: the middle of its prior,
    the middle value of a discrete one): a range of width :data:`HELD_WIDTH` of its span.

    :param env_kwargs: the run's env kwargs
    :param task: the parameter's task (``config.json``'s ``tasks``)
    :param name: the parameter
    :param value: the held value
    :return: ``(env_kwargs, value)``
    :raises ValueError: if the value lies outside the prior
    """
    if task["kind"] == "classification":
        classes = sorted(task["classes"])
        low, high = float(classes[0]), float(classes[-1])
        middle = float(classes[len(classes) // 2])
    else:
        low, high = float(task["low"]), float(task["high"])
        middle = (low + high) / 2
    held = middle if value is None else float(value)
    if not low <= held <= high:
        raise ValueError(f"the held value {held:g} lies outside {name}'s prior [{low:g}, {high:g}]")
    width = HELD_WIDTH * (high - low)
    kwargs = {key: v for key, v in env_kwargs.items() if key != "hidden_param_values"}
    kwargs["hidden_param_range"] = {
        **dict(env_kwargs.get("hidden_param_range") or {}),
        name: (held, held + width),
    }
    return kwargs, held


def state_effect_null(folder: RunFolder, *, value: float | None = None) -> pd.DataFrame:
    """
    The state effects with nothing to infer: the run's training data collected again with the
    hidden parameter held at one value (:func:`held_env_kwargs`), the run's stateful model
    (``state_effect_model``) and a stateless one fitted on it with the run's settings, and
    each variable's ratio there (``null_ratio``) beside the run's (``run_ratio``). A variable
    whose run ratio is its null ratio owes it to the memory, not to the parameter. Writes
    ``state_effect_null.csv`` (every group) and ``state_effect_null_compare.csv``.

    :param folder: a finished run with one hidden parameter and its state effects
    :param value: the held value (default: the middle of the prior)
    :return: per variable: the run's and the null ratio with their intervals, and their ratio
    :raises ValueError: for a run without exactly one hidden parameter
    """
    meta, config = folder.read()
    tasks = meta.get("tasks") or {}
    if len(tasks) != 1:
        raise ValueError(
            f"{folder.out}: the null comparison needs a run with one hidden parameter and its "
            f"prior, got {sorted(tasks)}"
        )
    ((name, task),) = tasks.items()
    env_kwargs, held = held_env_kwargs(dict(config.env_kwargs), task, name, value)
    run_gru, _ = state_effect_model(config, folder.load_models())
    data = datasets.collect(config, "train", config.n_train, env_kwargs=env_kwargs)
    gru = type(run_gru)(**{**run_gru.get_params(), "progress_bar": False})
    stateless = MLPWorldModel.matching(gru)
    fit_concurrently([gru, stateless], data)
    test = datasets.held_out(config, env_kwargs=env_kwargs)
    null = summarize_state_effects(state_effects(gru, stateless, test).assign(seed=stateless.seed))
    folder.write_csv("state_effect_null.csv", null)
    keep = ["ratio", "ratio_low", "ratio_high"]
    run_table = folder.read_csv("state_effects.csv")
    run_all = run_table[run_table["group"] == "all"].set_index("variable")[keep]
    null_all = null[null["group"] == "all"].set_index("variable")[keep]
    table = run_all.add_prefix("run_").join(null_all.add_prefix("null_"))
    table["run_over_null"] = table["run_ratio"] / table["null_ratio"]
    table.attrs.update(parameter=name, held=held, n_trajectories=len(data))
    folder.write_csv("state_effect_null_compare.csv", table, index=True)
    return table


def state_effect_seeds(folder: RunFolder, seeds: Sequence[int]) -> pd.DataFrame:
    """
    The state effects with the stateful model's seed varied too: stateful models of other
    seeds fitted on the run's training data (collected again: the same data), GRU seed ``s``
    paired with the stateless model of seed ``s`` (the run's own where saved), the pairs
    pooled, so that the interval covers both models' seeds. Writes ``state_effect_seeds.csv``
    (the pooled table) and ``state_effect_seeds_per_seed.csv``.

    :param folder: a finished run
    :param seeds: the seeds (at least one)
    :return: the pooled table, group "all", with the run's ratio beside it
    """
    seeds = [int(seed) for seed in seeds]
    if not seeds:
        raise ValueError("seeds must name at least one seed")
    _, config = folder.read()
    run_gru, _ = state_effect_model(config, folder.load_models())
    data = datasets.collect(config, "train", config.n_train)
    saved = folder.load_stateless(seeds)
    grus: dict[int, RecurrentWorldModel] = {}
    stateless: dict[int, MLPWorldModel] = {}
    to_fit: list[RecurrentWorldModel | MLPWorldModel] = []
    for seed in seeds:
        if seed == run_gru.seed:
            grus[seed] = run_gru
        else:
            params = {**run_gru.get_params(), "seed": seed, "progress_bar": False}
            grus[seed] = type(run_gru)(**params)
            to_fit.append(grus[seed])
        if grus[seed] is run_gru and seed in saved:
            stateless[seed] = saved[seed]
        else:
            stateless[seed] = MLPWorldModel.matching(grus[seed])
            to_fit.append(stateless[seed])
    fit_concurrently(to_fit, data)
    test = datasets.held_out(config)
    tables = [state_effects(grus[s], stateless[s], test).assign(seed=s) for s in seeds]
    per_seed = pd.concat(tables, ignore_index=True)
    per_seed.attrs.update(tables[0].attrs)
    pooled = summarize_state_effects(per_seed)
    folder.write_csv("state_effect_seeds.csv", pooled)
    folder.write_csv("state_effect_seeds_per_seed.csv", per_seed)
    table = pooled[pooled["group"] == "all"].set_index("variable").drop(columns="group")
    if folder.file("state_effects.csv").is_file():
        run_table = folder.read_csv("state_effects.csv")
        run_table = run_table[run_table["group"] == "all"].set_index("variable")
        table[f"run: GRU seed {run_gru.seed} only"] = run_table["ratio"]
    table.attrs.update(per_seed.attrs, seeds=seeds)
    return table
