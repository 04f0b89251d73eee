"""
The understanding stage of a run: state effects, imagined trajectories and maps, from a run's
fitted models, written into its report folder (``hp-analyze explain RUN_DIR``; ``hp-analyze
run`` ends with it).
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import pandas as pd

from sb3_hiddenparam.analysis.count import count_for_models
from sb3_hiddenparam.analysis.disentanglement import (
    DISENTANGLEMENT_COLUMNS,
    disentanglement_scores,
)
from sb3_hiddenparam.analysis.imagine import (
    check_imagination,
    imagine_for_values,
    plot_imagined_trajectories,
)
from sb3_hiddenparam.analysis.maps import maps_for_models, plot_feature_maps
from sb3_hiddenparam.analysis.probe import (
    FEATURE_SETS,
    PROBES,
    compare_probes,
    evaluate_hidden_param_estimation,
    feature_sets,
    parameter_task,
    probe_floor,
    resolve_probe,
    summarize_estimation,
)
from sb3_hiddenparam.analysis.state_effects import (
    check_same_training_data,
    convergence,
    held_out_trajectories,
    plot_state_effects,
    state_effects,
    summarize_state_effects,
)
from sb3_hiddenparam.collect import HiddenParamsNotTaken, collect_trajectories
from sb3_hiddenparam.concurrency import fit_concurrently
from sb3_hiddenparam.config import PipelineConfig
from sb3_hiddenparam.data import TrajectoryDataset
from sb3_hiddenparam.embedding import LatentBisimEmbedder
from sb3_hiddenparam.io import atomic_write_text, save_figure
from sb3_hiddenparam.mlp_world_model import MLPWorldModel
from sb3_hiddenparam.type_aliases import PathLike
from sb3_hiddenparam.world_model import TimeInvariantWorldModel

#: File name of the stateless model of seed ``s`` in a run's ``models/`` folder.
STATELESS_MODEL = "mlp_world_model_seed{seed}.safetensors"
#: The files the understanding stage writes into the report folder.
EXPLAIN_FILES = (
    "state_effects.csv",
    "state_effects_per_seed.csv",
    "state_effects.png",
    "imagined.png",
    "imagined_summary.csv",
    "imagined_draws.csv",
    "imagined_per_step.csv",
    "maps.png",
    "maps_scores.csv",
)
#: The files the structure stage (count and disentanglement) writes into the report folder.
STRUCTURE_FILES = ("count.csv", "disentanglement.csv")
#: Labelled trajectories of the disentanglement scores: collected with seed
#: ``seed + DISENTANGLEMENT_SEED_OFFSET``.
DISENTANGLEMENT_SEED_OFFSET = 60_000
#: Labelled trajectories for the imagined trajectories' memories: this many per value (a
#: discrete prior) or in all (continuous), collected with seed ``seed + IMAGINE_SEED_OFFSET``.
IMAGINE_PER_VALUE = 30
IMAGINE_CONTINUOUS = 150
IMAGINE_SEED_OFFSET = 40_000
#: Draws and horizon of the imagined-vs-real check.
IMAGINE_DRAWS = 50
IMAGINE_HORIZON = 20


@dataclass
class ExplainResult:
    """
    What :func:`explain_models` produced.

    :param state_effects: :func:`summarize_state_effects`' table
    :param state_effects_per_seed: one :func:`state_effects` table per stateless seed
    :param convergence: relative validation-loss drop over the last 20 % of the epochs, per model
    :param imagination: :func:`check_imagination`'s summary row (empty unless the env has
        one hidden parameter)
    :param map_scores: the maps' scores, with a ``parameter`` column (empty for an env with
        no varying parameter)
    :param timings: seconds per part
    :param sections: Markdown lines for the report
    """

    state_effects: pd.DataFrame
    state_effects_per_seed: pd.DataFrame
    convergence: dict[str, float]
    imagination: pd.DataFrame
    map_scores: pd.DataFrame
    timings: dict[str, float] = field(default_factory=dict)
    sections: list[str] = field(default_factory=list)


def close_and_save(fig: Any, path: Path, dpi: int = 110) -> None:
    """Save a (pyplot) figure as PNG atomically (:func:`~sb3_hiddenparam.io.save_figure`) and
    close it."""
    import matplotlib.pyplot as plt

    save_figure(fig, path, dpi=dpi)
    plt.close(fig)


def load_run(run_dir: PathLike) -> tuple[dict[str, Any], PipelineConfig]:
    """
    A finished run's ``config.json`` and settings.

    :param run_dir: the report folder of ``hp-analyze run``
    :return: ``(meta, config)``
    :raises ValueError: if the folder holds no finished run
    """
    run = Path(run_dir)
    path = run / "config.json"
    models = [run / "models" / f"{name}.safetensors" for name in _RUN_MODELS]
    missing = [str(p) for p in [path, *models] if not p.is_file()]
    if missing:
        raise ValueError(
            f"{run} does not hold a finished run of hp-analyze run: missing {', '.join(missing)}"
        )
    meta = json.loads(path.read_text())
    if not isinstance(meta, dict) or "config" not in meta:
        raise ValueError(f"{path} is not the config.json of a finished run (no 'config')")
    return meta, PipelineConfig.from_dict(meta["config"])


_RUN_MODELS = ("baseline_world_model", "time_invariant_world_model", "embedder")


def load_run_models(
    run_dir: PathLike,
) -> tuple[TimeInvariantWorldModel, TimeInvariantWorldModel, LatentBisimEmbedder]:
    """
    A finished run's three fitted models, from ``<run>/models`` (safetensors and JSON only).

    :param run_dir: the report folder of ``hp-analyze run``
    :return: ``(baseline, time_invariant, embedder)``
    """
    models = Path(run_dir) / "models"
    baseline = TimeInvariantWorldModel.load(models / "baseline_world_model.safetensors")
    time_invariant = TimeInvariantWorldModel.load(models / "time_invariant_world_model.safetensors")
    embedder = LatentBisimEmbedder.load(models / "embedder.safetensors", time_invariant)
    return baseline, time_invariant, embedder


def stateless_models(
    run_dir: PathLike,
    config: PipelineConfig,
    world_model: TimeInvariantWorldModel,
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

    :param run_dir: the report folder
    :param config: the run's settings
    :param world_model: the stateful model they are compared with
    :param data: the training data (default: collected again)
    :param progress_bar: show progress bars
    :param fit: fits several models on the data (default: :func:`fit_concurrently`, one
        thread each)
    :return: the models
    :raises ValueError: if a saved model or the data is not the world model's (the data is
        checked before any model is fitted: collected again after the env's dynamics changed,
        it is other data)
    """
    folder = Path(run_dir) / "models"
    paths = [folder / STATELESS_MODEL.format(seed=s) for s in range(config.n_stateless_seeds)]
    models: list[MLPWorldModel | None] = [
        MLPWorldModel.load(p) if p.is_file() else None for p in paths
    ]
    for model in models:
        if model is not None:
            check_same_training_data(world_model, model)
    todo = [i for i, model in enumerate(models) if model is None]
    if todo:
        if data is None:
            data = collect_trajectories(
                config.env_id, **config.collection_kwargs(), progress_bar=progress_bar
            )
        _check_training_data(world_model, data)
        new = [MLPWorldModel.matching(world_model, seed=i, progress_bar=progress_bar) for i in todo]
        (fit or fit_concurrently)(new, data)
        for i, model in zip(todo, new, strict=True):
            check_same_training_data(world_model, model)
            model.save(paths[i])
            models[i] = model
    return [m for m in models if m is not None]


def _check_training_data(world_model: TimeInvariantWorldModel, data: TrajectoryDataset) -> None:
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


#: The report's name of each :attr:`PipelineConfig.state_effect_model`.
STATE_EFFECT_LABELS = {"time_invariant": "Time-Invariant (GRU)", "baseline": "Baseline (GRU)"}
#: The archive in ``<run>/models`` of each :attr:`PipelineConfig.state_effect_model`.
_STATE_EFFECT_ARCHIVES = {
    "time_invariant": "time_invariant_world_model",
    "baseline": "baseline_world_model",
}


def state_effect_model(
    config: PipelineConfig,
    baseline: TimeInvariantWorldModel,
    time_invariant: TimeInvariantWorldModel,
) -> tuple[TimeInvariantWorldModel, str]:
    """
    The stateful world model of the state-effect table (``config.state_effect_model``) and
    its name in the report.

    :param config: the run's settings
    :param baseline: the baseline world model
    :param time_invariant: the time-invariant world model
    :return: ``(model, label)``
    """
    choice = config.state_effect_model
    model = time_invariant if choice == "time_invariant" else baseline
    return model, STATE_EFFECT_LABELS[choice]


def state_effect_model_path(run_dir: PathLike, config: PipelineConfig) -> Path:
    """
    Where a finished run keeps the stateful world model of its state-effect table.

    :param run_dir: the report folder
    :param config: the run's settings
    :return: the time-invariant or the baseline world model's archive in ``<run>/models``
    """
    archive = _STATE_EFFECT_ARCHIVES[config.state_effect_model]
    return Path(run_dir) / "models" / f"{archive}.safetensors"


def explain_models(
    out_dir: PathLike,
    config: PipelineConfig,
    baseline: TimeInvariantWorldModel,
    time_invariant: TimeInvariantWorldModel,
    embedder: LatentBisimEmbedder,
    stateless: Sequence[MLPWorldModel],
    *,
    progress_bar: bool = False,
) -> ExplainResult:
    """
    The understanding stage for fitted models: the state-effect table and figure (the stateful
    model of ``config.state_effect_model``, by default the time-invariant GRU, against each
    stateless model, on ``n_effect_trajectories`` held-out trajectories,
    split by the value of each hidden parameter), the imagined-vs-real check (for one hidden
    parameter) and the maps of the three feature sets (one figure per parameter:
    ``maps_<name>.png`` for several); files (:data:`EXPLAIN_FILES`) into ``out_dir``.

    :param out_dir: the report folder
    :param config: the run's settings
    :param baseline: the baseline world model
    :param time_invariant: the time-invariant world model
    :param embedder: the embedder
    :param stateless: fitted stateless models (at least one)
    :param progress_bar: show progress bars
    :return: tables, timings and the report's Markdown lines
    """
    if not stateless:
        raise ValueError("stateless must hold at least one fitted MLPWorldModel")
    out = Path(out_dir)
    timings: dict[str, float] = {}
    start = time.perf_counter()
    stateful, stateful_label = state_effect_model(config, baseline, time_invariant)
    test = held_out_trajectories(
        config.env_id,
        stateful,
        n_trajectories=config.n_effect_trajectories,
        seed=config.seed,
        env_kwargs=config.env_kwargs,
    )
    tables = [state_effects(stateful, model, test).assign(seed=model.seed) for model in stateless]
    per_seed = pd.concat(tables, ignore_index=True)
    per_seed.attrs.update(tables[0].attrs)
    summary = summarize_state_effects(per_seed)
    parameter = str(per_seed.attrs["parameter"])
    atomic_write_text(out / "state_effects.csv", summary.to_csv(index=False))
    atomic_write_text(out / "state_effects_per_seed.csv", per_seed.to_csv(index=False))
    plot_state_effects(
        summary, out / "state_effects.png", title=f"{config.env_id}: state effects of {parameter}"
    )
    conv = {stateful_label: convergence(stateful)}
    conv.update({f"MLP seed {m.seed}": convergence(m) for m in stateless})
    timings["state_effects"] = time.perf_counter() - start

    parameters = [str(name) for name in test.hidden_params.columns]
    sections = _state_effect_lines(summary, conv, config, len(stateless), stateful_label)
    imagination = pd.DataFrame()
    if len(parameters) == 1:
        start = time.perf_counter()
        ranked = summary[summary["group"] == "all"].dropna(subset=["ratio"])
        variable = str(ranked.loc[ranked["ratio"].idxmax(), "variable"])
        imagination = _imagination(out, config, time_invariant, test, parameter, variable)
        timings["imagined_trajectories"] = time.perf_counter() - start
        sections += _imagination_lines(imagination)
    else:
        sections += _no_imagination_lines(parameters)

    start = time.perf_counter()
    all_scores = []
    for name in parameters:
        coords, scores = maps_for_models(
            config.env_id,
            baseline,
            time_invariant,
            embedder,
            seed=config.seed,
            method=config.map_method,
            n_trajectories=config.n_map_trajectories,
            parameter=name,
            env_kwargs=config.env_kwargs,
        )
        figure = "maps.png" if len(parameters) == 1 else f"maps_{name}.png"
        plot_feature_maps(coords, scores, out / figure, title=f"{config.env_id}: {name}")
        all_scores.append(scores.assign(parameter=name))
        sections += _map_lines(scores, config, figure, name if len(parameters) > 1 else None)
    scores = pd.concat(all_scores, ignore_index=True) if all_scores else pd.DataFrame()
    if all_scores:
        atomic_write_text(out / "maps_scores.csv", scores.to_csv(index=False))
        timings["maps"] = time.perf_counter() - start
    return ExplainResult(summary, per_seed, conv, imagination, scores, timings, sections)


@dataclass
class StructureResult:
    """
    What :func:`structure_models` produced.

    :param count: :func:`~sb3_hiddenparam.analysis.count.count_for_models`' table
    :param disentanglement: the scores per feature set (empty for an env with no varying
        parameter)
    :param timings: seconds per part
    :param sections: Markdown lines for the report
    """

    count: pd.DataFrame
    disentanglement: pd.DataFrame
    timings: dict[str, float] = field(default_factory=dict)
    sections: list[str] = field(default_factory=list)


def structure_trajectories(config: PipelineConfig) -> int:
    """Trajectories of the count and of the disentanglement scores: ``n_train / 5``, within
    [100, 1000]."""
    return min(1000, max(100, config.n_train // 5))


def count_window(config: PipelineConfig) -> int:
    """Transitions per part of a trajectory of the count's ``views="within"`` (for an env
    whose resets do not take the hidden parameters): half the training horizon, or a third
    of the env's episode limit (``gymnasium.spec(env_id).max_episode_steps``) where the two
    parts and the gap between them (``3 * window``) would not fit in an episode. The count's
    two episodes (``views="episodes"``) each last the training horizon."""
    window = max(1, config.horizon // 2)
    try:
        limit = gym.spec(config.env_id).max_episode_steps
    except gym.error.Error:  # an env id the registry does not know: no limit known
        limit = None
    if limit is not None and 3 * window > limit:
        window = max(1, limit // 3)
    return window


def count_run(
    config: PipelineConfig,
    baseline: TimeInvariantWorldModel,
    time_invariant: TimeInvariantWorldModel,
    embedder: LatentBisimEmbedder,
) -> pd.DataFrame:
    """
    The count of a run (:func:`structure_models`' ``count.csv``): two episodes of each of
    :func:`structure_trajectories` systems, each as long as the training trajectories
    (``views="episodes"``), or two parts of one trajectory (:func:`count_window`) for an env
    whose resets do not take the hidden parameters (with a warning).

    :param config: the run's settings
    :param baseline: the baseline world model
    :param time_invariant: the time-invariant world model
    :param embedder: the embedder
    :return: :func:`~sb3_hiddenparam.analysis.count.count_for_models`' table
    """
    models = (config.env_id, baseline, time_invariant, embedder)
    settings: dict[str, Any] = {
        "n_trajectories": structure_trajectories(config),
        "seed": config.seed,
        "env_kwargs": config.env_kwargs,
    }
    try:
        return count_for_models(*models, window=config.horizon, views="episodes", **settings)
    except HiddenParamsNotTaken as error:
        warnings.warn(
            f"{error}; the count reads two parts of one trajectory instead (views='within')",
            stacklevel=2,
        )
        return count_for_models(*models, window=count_window(config), views="within", **settings)


def structure_models(
    out_dir: PathLike,
    config: PipelineConfig,
    baseline: TimeInvariantWorldModel,
    time_invariant: TimeInvariantWorldModel,
    embedder: LatentBisimEmbedder,
) -> StructureResult:
    """
    How many hidden parameters the features show (from no label), and how disentangled they
    are (against the true values): ``count.csv`` and ``disentanglement.csv`` (the scores of
    the three feature sets at the last step of fresh labelled trajectories) into ``out_dir``.

    :param out_dir: the report folder
    :param config: the run's settings
    :param baseline: the baseline world model
    :param time_invariant: the time-invariant world model
    :param embedder: the embedder
    :return: the tables, timings and the report's Markdown lines
    """
    out = Path(out_dir)
    n = structure_trajectories(config)
    start = time.perf_counter()
    count = count_run(config, baseline, time_invariant, embedder)
    atomic_write_text(out / "count.csv", count.to_csv(index=False))
    timings = {"count": time.perf_counter() - start}
    start = time.perf_counter()
    labelled = _fresh_trajectories(config, n, DISENTANGLEMENT_SEED_OFFSET)
    scores = pd.DataFrame(columns=["features", *DISENTANGLEMENT_COLUMNS])
    if len(labelled.hidden_params.columns):
        last = labelled.lengths == labelled.horizon  # the features after every transition
        features = {
            name: array[last, -1]
            for name, array in feature_sets(labelled, baseline, time_invariant, embedder).items()
        }
        params = labelled.hidden_params[last].reset_index(drop=True)
        scores = disentanglement_scores(features, params, seed=config.seed).reset_index()
    atomic_write_text(out / "disentanglement.csv", scores.to_csv(index=False))
    timings["disentanglement"] = time.perf_counter() - start
    sections = _count_lines(count, len(labelled.hidden_params.columns))
    sections += _disentanglement_lines(scores, list(labelled.hidden_params.columns))
    return StructureResult(count, scores, timings, sections)


def _fresh_trajectories(config: PipelineConfig, n: int, seed_offset: int) -> TrajectoryDataset:
    """``n`` labelled trajectories collected as the run's training data was, with seed
    ``config.seed + seed_offset``."""
    collection = {
        **config.collection_kwargs(),
        "n_trajectories": n,
        "seed": config.seed + seed_offset,
    }
    return collect_trajectories(config.env_id, **collection, progress_bar=False)


def _count_lines(count: pd.DataFrame, n_true: int) -> list[str]:
    table = count.set_index("features")
    ours = int(table.loc["Time-Invariant + Embedding", "count"])
    return [
        "## How many hidden parameters",
        "",
        f"Estimated from the features alone (no label): **{ours}** with Time-Invariant + "
        f"Embedding (the env reports {n_true}). {_views_sentence(count)} The count is the "
        "number of nonlinear coordinates that explain what the two views share (see the docs' "
        "How many hidden parameters); null_snr is the chance level of the signal-to-noise "
        "ratios (the views paired at random). TwoNN is scikit-dimension's intrinsic dimension "
        "of the features at the last step, the naive estimate, for comparison.",
        "",
        table.round(2).to_markdown(),
        "",
    ]


def _views_sentence(count: pd.DataFrame) -> str:
    n = int(count["n_trajectories"].iloc[0])
    if count["views"].iloc[0] == "episodes":
        return (
            f"Two episodes of each of {n} systems (the second from another start, with the "
            "first one's hidden parameters given to the reset) share what the hidden "
            "parameters set, and nothing else."
        )
    return (
        f"Two views of each of {n} fresh trajectories (the first part and a later part, the "
        "memory started afresh) share what the hidden parameters set, and what persists "
        "between them; the observation entries constant within a trajectory are set aside."
    )


def _disentanglement_lines(scores: pd.DataFrame, parameters: Sequence[str]) -> list[str]:
    if scores.empty:
        return []
    several = len(parameters) > 1
    return [
        "## Disentanglement",
        "",
        "The three feature sets at the last step of fresh labelled trajectories against the "
        f"true {', '.join(parameters)} (1 is best): DCI disentanglement, completeness and "
        "informativeness (held-out R²; gradient-boosted trees), MIG, and how well the axes "
        "of an unsupervised ICA (or PCA) with one axis per parameter each track one "
        "parameter (|Spearman| of the matched pairs, and the largest of the others)."
        + ("" if several else " With one parameter, DCI disentanglement is not defined."),
        "",
        scores.set_index("features").round(3).to_markdown(),
        "",
    ]


def _imagination(
    out: Path,
    config: PipelineConfig,
    world_model: TimeInvariantWorldModel,
    held_out: TrajectoryDataset,
    parameter: str,
    variable: str,
) -> pd.DataFrame:
    """The imagined-vs-real check and the figure of its first draw; the summary row."""
    import gymnasium as gym

    task = parameter_task(held_out.metadata.get("hidden_param_prior"), parameter)
    discrete = task["kind"] == "classification"
    n = IMAGINE_PER_VALUE * len(task["classes"]) if discrete else IMAGINE_CONTINUOUS
    labelled = _fresh_trajectories(config, n, IMAGINE_SEED_OFFSET)
    horizon = min(IMAGINE_HORIZON, int(held_out.lengths.max()))
    results = check_imagination(
        world_model,
        labelled,
        held_out,
        variable=variable,
        n_draws=IMAGINE_DRAWS,
        horizon=horizon,
        name=parameter,
        seed=config.seed,
    )
    for key in ("summary", "draws", "per_step"):
        atomic_write_text(out / f"imagined_{key}.csv", results[key].to_csv(index=False))
    first = results["draws"].iloc[0]
    i, t0 = int(first["trajectory"]), int(first["start_step"])
    frame = imagine_for_values(
        world_model,
        labelled,
        held_out.observations[i, t0],
        held_out.actions[i, t0 : t0 + horizon],
        name=parameter,
    )
    env = gym.make(config.env_id, **config.env_kwargs)
    names = list(held_out.observation_names)
    units = env.unwrapped.metadata.get("observation_units") or [""] * len(names)
    env.close()
    fig = plot_imagined_trajectories(frame, units=dict(zip(names, units, strict=False)))
    close_and_save(fig, out / "imagined.png")
    return results["summary"]


def run_probe_floor(
    config: PipelineConfig, tasks: Mapping[str, Any], probe: str | None = None
) -> dict[str, float]:
    """
    :func:`~sb3_hiddenparam.analysis.probe.probe_floor` with a run's labelled and test sizes,
    k and seed (``config.json``'s ``probe_floor``).

    :param config: the run's settings
    :param tasks: ``{parameter: task}`` of the run
    :param probe: the probe (default: the run's)
    :return: the floor per parameter
    """
    floor = probe_floor(
        tasks,
        n_labelled=config.n_labelled,
        n_test=config.n_test,
        n_neighbors=config.n_neighbors,
        seed=config.seed,
        probe=config.probe if probe is None else probe,
    )
    return {name: float(value) for name, value in floor.items()}


def compare_probes_for_models(
    config: PipelineConfig,
    tasks: Mapping[str, Any],
    summary: pd.DataFrame,
    floor: Mapping[str, float],
    baseline: TimeInvariantWorldModel,
    time_invariant: TimeInvariantWorldModel,
    embedder: LatentBisimEmbedder,
) -> pd.DataFrame:
    """
    The run's probe and the other one on the same evaluation trajectories (the same seeds),
    at the last step, with their floors (:func:`~sb3_hiddenparam.analysis.probe.compare_probes`).

    :param config: the run's settings (its ``probe`` is the one that gave ``summary``)
    :param tasks: ``{parameter: task}`` of the run
    :param summary: the run's ``summarize_estimation`` (``results.csv``)
    :param floor: the run's probe's floor per parameter (:func:`run_probe_floor`)
    :param baseline: the run's baseline world model
    :param time_invariant: its time-invariant world model
    :param embedder: its embedder
    :return: the comparison table (``probe_comparison.csv``)
    """
    used = resolve_probe(config.probe, len(tasks))
    other = next(probe for probe in PROBES if probe != used)
    other_results = evaluate_hidden_param_estimation(
        config.env_id,
        baseline,
        time_invariant,
        embedder,
        progress_bar=False,
        **{**config.evaluation_kwargs(), "probe": other},
    )
    floors = {used: floor, other: run_probe_floor(config, tasks, other)}
    return compare_probes({used: summary, other: summarize_estimation(other_results)}, floors)


def explain_run(run_dir: PathLike, *, progress_bar: bool = True) -> ExplainResult:
    """
    ``hp-analyze explain RUN_DIR``: the structure and understanding stages from a finished
    run's saved models, fitting only what is missing (the stateless models, saved into
    ``models/``; with several parameters, ``probe_comparison.csv`` if the run has none), then
    ``report.md`` and ``report.html`` written again with its sections.

    :param run_dir: the report folder of a finished ``hp-analyze run``
    :param progress_bar: show progress bars
    :return: the stage's result
    """
    from sb3_hiddenparam.report import (
        estimation_figure_name,
        probe_comparison_lines,
        report_tasks,
        write_html_report,
        write_report,
    )

    run = Path(run_dir)
    meta, config = load_run(run)
    if config.n_stateless_seeds < 1:
        config.n_stateless_seeds = 3  # a run without the stage: explain with the default
    baseline, time_invariant, embedder = load_run_models(run)
    start = time.perf_counter()
    stateless = stateless_models(run, config, baseline, progress_bar=progress_bar)
    fit_s = time.perf_counter() - start
    structure = structure_models(run, config, baseline, time_invariant, embedder)
    result = explain_models(
        run, config, baseline, time_invariant, embedder, stateless, progress_bar=progress_bar
    )
    result.timings = {"fit_stateless": fit_s, **result.timings}
    meta["structure_timings_s"] = structure.timings
    meta.setdefault("timings_s", {})
    meta["explain_timings_s"] = result.timings
    atomic_write_text(run / "config.json", json.dumps(meta, indent=2))
    summary = pd.read_csv(run / "results.csv")
    history = pd.read_csv(run / "training_history.csv")
    tasks = report_tasks(meta)
    figure = meta.get("figure", estimation_figure_name(tasks) if tasks else "")
    sections = structure.sections + result.sections
    if len(tasks) > 1:  # several parameters: both probes (scored here for an older run)
        path = run / "probe_comparison.csv"
        if path.is_file():
            comparison = pd.read_csv(path)
        else:
            floor = meta.get("probe_floor") or run_probe_floor(config, tasks)
            comparison = compare_probes_for_models(
                config, tasks, summary, floor, baseline, time_invariant, embedder
            )
            atomic_write_text(path, comparison.to_csv(index=False))
        sections = probe_comparison_lines(comparison, config.probe) + sections
    write_report(run / "report.md", summary, meta, history, figure, extra=sections)
    write_html_report(run / "report.md", run / "report.html")
    return result


def _state_effect_lines(
    summary: pd.DataFrame,
    conv: dict[str, float],
    config: PipelineConfig,
    n_seeds: int,
    stateful_label: str,
) -> list[str]:
    parameter = summary.attrs.get("parameter", "the parameter")
    groups = list(dict.fromkeys(summary["group"]))
    wide = summary.pivot(index="variable", columns="group", values="ratio")
    wide = wide.loc[list(dict.fromkeys(summary["variable"])), groups]
    overall = summary[summary["group"] == "all"].set_index("variable")
    cells = pd.DataFrame(index=wide.index)
    for group in groups:
        part = summary[summary["group"] == group].set_index("variable")
        several = len(summary.attrs.get("parameters", [parameter])) > 1  # labels named
        cells[group if group == "all" or several else f"{parameter} {group}"] = [
            "constant"
            if pd.isna(part.loc[v, "ratio"])
            else (
                f"{part.loc[v, 'ratio']:.2f} [{part.loc[v, 'ratio_low']:.2f}, "
                f"{part.loc[v, 'ratio_high']:.2f}]"
                if group == "all" and n_seeds > 1
                else f"{part.loc[v, 'ratio']:.2f}"
            )
            for v in wide.index
        ]
    ranked = overall["ratio"].dropna().sort_values(ascending=False)
    top = ", ".join(f"{v} {r:.2f}" for v, r in ranked.head(3).items())
    conv_text = ", ".join(f"{k} {v:.1%}" for k, v in conv.items())
    return [
        "## State effects",
        "",
        f"Which state variables **{parameter}** acts on: per variable, the mean one-step "
        "prediction error of a stateless world model (an MLP with the same decoder and training "
        f"budget, which cannot know the parameter) divided by the {stateful_label} world "
        f"model's, on {config.n_effect_trajectories} held-out trajectories (> 1: knowing the "
        f"parameter helps predict it). {_STATEFUL_WHY[config.state_effect_model]} Geometric "
        f"mean over {n_seeds} stateless seeds [95 % t-interval]; "
        "split by value in the other columns. A variable that never changes has nothing to "
        "predict (*constant*).",
        "",
        f"Largest: {top}.",
        "",
        "![state effects](state_effects.png)",
        "",
        cells.to_markdown(),
        "",
        f"Validation loss drop over the last 20 % of the epochs (flat is 0): {conv_text}.",
        "",
    ]


#: Why the report's stateful model of the state effects is the one it is.
_STATEFUL_WHY = {
    "time_invariant": "The time-invariant model's memory is trained to serve every step of its "
    "trajectory, so it keeps what stays constant along it and gains little from the last "
    "transitions where no parameter acts (`state_effect_model`).",
    "baseline": "The baseline GRU's memory also keeps the last transitions, which can help it "
    "where no parameter acts (`state_effect_model=time_invariant` rules that out).",
}


def _imagination_lines(summary: pd.DataFrame) -> list[str]:
    row = summary.iloc[0]
    return [
        "## Imagined trajectories",
        "",
        "The time-invariant world model rolled forward on its own predictions from one "
        "observation and one action sequence, with the memory of each hidden-parameter value "
        f"held fixed (the mean memory of labelled trajectories with that value), against the "
        "real env run from the same state with the same actions and the true value (dashed). "
        f"Over {int(row['n_draws'])} draws of (start, {int(row['horizon'])} actions) from "
        "held-out trajectories:",
        "",
        f"- the imagined trajectory with the matching value's memory is closer to the real one "
        f"than with the farthest value's memory on **{row['fraction_closer']:.1%}** of (draw, "
        f"value) pairs (normalised error {row['mean_matching_error']:.3f} against "
        f"{row['mean_farthest_error']:.3f}; the real runs of the two values are "
        f"{row['mean_real_separation']:.3f} apart on average, and a pair closer than the "
        "model's error cannot be told apart);",
        f"- the imagined final **{row['variable']}** (the state-effect table's first variable) "
        f"is ordered across the values as the real one: Spearman mean "
        f"**{row['spearman_mean']:.2f}**, median {row['spearman_median']:.2f} "
        f"({int(row['spearman_defined'])} draws with an ordering).",
        "",
        "![imagined trajectories](imagined.png)",
        "",
    ]


def _no_imagination_lines(parameters: Sequence[str]) -> list[str]:
    why = (
        "the env has no varying hidden parameter"
        if not parameters
        else f"the env has {len(parameters)} hidden parameters ({', '.join(parameters)}): "
        "the real env needs every value, and a memory per value of one parameter averages "
        "over the others"
    )
    return [
        "## Imagined trajectories",
        "",
        f"Not drawn: {why}. The check is defined for one hidden parameter at a time.",
        "",
    ]


def _map_lines(
    scores: pd.DataFrame, config: PipelineConfig, figure: str, parameter: str | None
) -> list[str]:
    main = scores[(scores["space"] == "map")]
    pivot = main.pivot_table(index="features", columns=["score_name", "step"], values="score")
    pivot = pivot.reindex([f for f in FEATURE_SETS if f in pivot.index])
    pivot.columns = [f"{name} step {step}" for name, step in pivot.columns]
    return [
        f"## Maps: {parameter}" if parameter else "## Maps",
        "",
        f"{'t-SNE' if config.map_method == 'tsne' else 'UMAP'} maps of the three feature sets "
        "at steps 5, 10 and 15 of fresh trajectories"
        + (f", coloured by {parameter}" if parameter else "")
        + "; each panel's score is measured on the map (see the docs' Maps section).",
        "",
        f"![maps]({figure})",
        "",
        pivot.round(3).to_markdown(),
        "",
    ]
