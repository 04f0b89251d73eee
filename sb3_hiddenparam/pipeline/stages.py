"""The stages of a run, shared by ``hp-analyze run`` and ``explain``: estimation (the paper's
evaluation), structure (how many parameters, how disentangled) and understanding (state
effects, imagined trajectories, maps). Each collects its datasets (:mod:`.datasets`), calls
the analysis and writes its files into the run folder; the report module writes the text."""

from __future__ import annotations

import contextvars
import functools
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import gymnasium as gym
import pandas as pd
import torch as th
from threadpoolctl import threadpool_limits

from sb3_hiddenparam.analysis.count import count_for_models
from sb3_hiddenparam.analysis.disentanglement import DISENTANGLEMENT_COLUMNS, disentanglement_scores
from sb3_hiddenparam.analysis.estimation import (
    compare_probes,
    evaluate_hidden_param_estimation,
    summarize_estimation,
)
from sb3_hiddenparam.analysis.imagine import (
    check_imagination,
    imagine_first_draw,
    plot_imagined_trajectories,
)
from sb3_hiddenparam.analysis.maps import maps_for_models, plot_feature_maps
from sb3_hiddenparam.analysis.parameter_value import parameter_gains, parameter_value
from sb3_hiddenparam.analysis.probes import PROBES, probe_floor, resolve_probe
from sb3_hiddenparam.analysis.state_effects import (
    convergence,
    plot_state_effects,
    state_effects,
    summarize_state_effects,
)
from sb3_hiddenparam.analysis.tasks import parameter_task
from sb3_hiddenparam.data.dataset import TrajectoryDataset
from sb3_hiddenparam.io import save_figure
from sb3_hiddenparam.models.features import FeatureModels
from sb3_hiddenparam.models.recurrent import RecurrentWorldModel
from sb3_hiddenparam.models.stateless import MLPWorldModel
from sb3_hiddenparam.pipeline import datasets
from sb3_hiddenparam.pipeline.config import PipelineConfig
from sb3_hiddenparam.pipeline.run_folder import RunFolder

#: Draws and horizon of the imagined-vs-real check.
IMAGINE_DRAWS = 50
IMAGINE_HORIZON = 20
#: The report's name of each :attr:`PipelineConfig.state_effect_model`.
STATE_EFFECT_LABELS = {"time_invariant": "Time-Invariant (GRU)", "baseline": "Baseline (GRU)"}
#: BLAS and OpenMP threads of the analysis libraries (scikit-learn's t-SNE, kNN, NumPy) in a
#: stage: their problems are small, and a library that starts a thread per core stalls when
#: the cores are busy (t-SNE took minutes instead of seconds beside another run).
LIBRARY_THREADS = 1
#: Threads of :data:`LIBRARY_THREADS` each that a bounded stage may run at once (its CPUs,
#: torch's thread count when it started, over that bound; 1 where the libraries are left
#: unbounded to start their own): the t-SNE panels of the maps are drawn that many at once.
STAGE_CPUS: contextvars.ContextVar[int] = contextvars.ContextVar("STAGE_CPUS", default=1)

Stage = TypeVar("Stage", bound=Callable[..., Any])


def bounded_threads(stage: Stage) -> Stage:
    """Run ``stage`` with at most :data:`LIBRARY_THREADS` BLAS and OpenMP threads
    (``threadpoolctl``; torch's inference in the stage follows, as it shares the OpenMP
    runtime), restored after."""

    @functools.wraps(stage)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        cpus = th.get_num_threads()  # the budget, before it is bounded
        token = STAGE_CPUS.set(max(1, cpus // LIBRARY_THREADS) if LIBRARY_THREADS else 1)
        try:
            with threadpool_limits(limits=LIBRARY_THREADS):
                return stage(*args, **kwargs)
        finally:
            STAGE_CPUS.reset(token)

    return wrapper  # type: ignore[return-value]


@dataclass
class EstimationResult:
    """
    What :func:`estimation_stage` produced.

    :param results: per evaluation set, parameter, feature set and step (``results_per_seed.csv``)
    :param summary: mean and spread over the sets (``results.csv``)
    :param tasks: ``{parameter: task}``
    :param floor: the run's probe's floor per parameter
    :param comparison: with several parameters, every probe's last step (``probe_comparison.csv``)
    :param timings: seconds per part
    """

    results: pd.DataFrame
    summary: pd.DataFrame
    tasks: dict[str, Any]
    floor: dict[str, float]
    comparison: pd.DataFrame | None = None
    timings: dict[str, float] = field(default_factory=dict)


@dataclass
class StructureResult:
    """
    What :func:`structure_stage` produced.

    :param count: :func:`~sb3_hiddenparam.analysis.count_for_models`' table
    :param disentanglement: the scores per feature set (empty for an env with no varying
        parameter)
    :param parameters: the env's varying hidden parameters
    :param timings: seconds per part
    :param count_skipped: why there is no count (empty ``count``), e.g. a run on recorded data
    """

    count: pd.DataFrame
    disentanglement: pd.DataFrame
    parameters: list[str]
    timings: dict[str, float] = field(default_factory=dict)
    count_skipped: str = ""


@dataclass
class ExplainResult:
    """
    What :func:`understanding_stage` produced.

    :param state_effects: :func:`~sb3_hiddenparam.analysis.summarize_state_effects`' table
    :param state_effects_per_seed: one :func:`~sb3_hiddenparam.analysis.state_effects` table
        per stateless seed
    :param convergence: relative validation-loss drop over the last 20 % of the epochs, per model
    :param imagination: the imagined-vs-real check's summary row (empty unless the env has
        one hidden parameter)
    :param map_scores: the maps' scores, with a ``parameter`` column (empty for an env with
        no varying parameter)
    :param stateful_label: the report's name of the state-effect table's stateful model
    :param parameters: the env's varying hidden parameters
    :param maps: ``(parameter, figure file)`` of each map figure
    :param timings: seconds per part
    :param checks: the state-effect checks of ``hp-analyze explain --null`` and ``--seeds``
        (``"null"``, ``"seeds"``: their tables), when asked for
    :param imagination_skipped: why the imagined-vs-real check was not drawn for an env with
        one hidden parameter (its env refuses ``options["initial_state"]``)
    :param parameter_value: what knowing the hidden parameters is worth to the one-step loss
        (:func:`~sb3_hiddenparam.analysis.parameter_value.parameter_value`; empty without the
        model told them)
    :param parameter_gains: with several parameters, the oracle gain of each told alone
        (:func:`~sb3_hiddenparam.analysis.parameter_value.parameter_gains`)
    """

    state_effects: pd.DataFrame
    state_effects_per_seed: pd.DataFrame
    convergence: dict[str, float]
    imagination: pd.DataFrame
    map_scores: pd.DataFrame
    stateful_label: str = ""
    parameters: list[str] = field(default_factory=list)
    maps: list[tuple[str, str]] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    checks: dict[str, pd.DataFrame] = field(default_factory=dict)
    imagination_skipped: str = ""
    parameter_value: pd.DataFrame = field(default_factory=pd.DataFrame)
    parameter_gains: pd.DataFrame = field(default_factory=pd.DataFrame)


class _Timer:
    """Seconds per named part, in the order the parts ran."""

    def __init__(self) -> None:
        self.timings: dict[str, float] = {}
        self._start = time.perf_counter()

    def lap(self, name: str) -> None:
        """The time since the last lap (or the start) is part ``name``'s."""
        now = time.perf_counter()
        self.timings[name] = now - self._start
        self._start = now


# ---------------------------------------------------------------------------- estimation
def run_probe_floor(
    config: PipelineConfig, tasks: Mapping[str, Any], probe: str | None = None
) -> dict[str, float]:
    """
    :func:`~sb3_hiddenparam.analysis.probe_floor` with a run's labelled and test sizes, k and
    seed (``config.json``'s ``probe_floor``).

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


def evaluate(
    config: PipelineConfig,
    models: FeatureModels,
    sets: Sequence[TrajectoryDataset],
    *,
    probe: str | None = None,
    progress_bar: bool = False,
) -> pd.DataFrame:
    """The paper's evaluation of ``models`` on the run's evaluation ``sets``, with its sizes."""
    return evaluate_hidden_param_estimation(
        sets,
        models,
        n_labelled=config.n_labelled,
        n_neighbors=config.n_neighbors,
        probe=config.probe if probe is None else probe,
        progress_bar=progress_bar,
    )


def compare_probes_for_models(
    config: PipelineConfig,
    tasks: Mapping[str, Any],
    summary: pd.DataFrame,
    floor: Mapping[str, float],
    models: FeatureModels,
    sets: Sequence[TrajectoryDataset] | None = None,
) -> pd.DataFrame:
    """
    The run's probe and every other registered probe on the same evaluation trajectories, at
    the last step, with their floors (:func:`~sb3_hiddenparam.analysis.compare_probes`).

    :param config: the run's settings (its ``probe`` is the one that gave ``summary``)
    :param tasks: ``{parameter: task}`` of the run
    :param summary: the run's ``summarize_estimation`` (``results.csv``)
    :param floor: the run's probe's floor per parameter (:func:`run_probe_floor`)
    :param models: the run's fitted models
    :param sets: the evaluation sets (default: collected again, the same trajectories)
    :return: the comparison table (``probe_comparison.csv``)
    """
    used = resolve_probe(config.probe, len(tasks))
    sets = datasets.evaluation_sets(config) if sets is None else sets
    summaries, floors = {used: summary}, {used: dict(floor)}
    for other in PROBES:
        if other != used:
            summaries[other] = summarize_estimation(evaluate(config, models, sets, probe=other))
            floors[other] = run_probe_floor(config, tasks, other)
    return compare_probes(summaries, floors)


@bounded_threads
def estimation_stage(
    config: PipelineConfig,
    models: FeatureModels,
    tasks: Mapping[str, Any],
    *,
    progress_bar: bool = False,
) -> EstimationResult:
    """
    The paper's evaluation: each hidden parameter estimated by the run's probe at every step
    on the evaluation sets, the probe's floor, and with several parameters every other probe
    on the same sets.

    :param config: the run's settings (its ``probe`` resolved)
    :param models: the fitted models
    :param tasks: ``{parameter: task}`` of the run
    :param progress_bar: show progress bars
    :return: the tables and timings
    """
    timer = _Timer()
    sets = datasets.evaluation_sets(config)
    results = evaluate(config, models, sets, progress_bar=progress_bar)
    summary = summarize_estimation(results)
    floor = run_probe_floor(config, tasks) if tasks else {}
    timer.lap("evaluate")
    comparison = None
    if len(tasks) > 1:  # several parameters: the other probes on the same trajectories too
        comparison = compare_probes_for_models(config, tasks, summary, floor, models, sets)
        timer.lap("evaluate_other_probe")
    return EstimationResult(results, summary, dict(tasks), floor, comparison, timer.timings)


# ---------------------------------------------------------------------------- structure
def count_run(config: PipelineConfig, models: FeatureModels) -> pd.DataFrame:
    """
    The count of a run (``count.csv``) on :func:`~.datasets.count_views`: two episodes of
    each system, or two parts of one trajectory for an env whose resets do not take the
    hidden parameters.

    :param config: the run's settings
    :param models: the fitted models
    :return: :func:`~sb3_hiddenparam.analysis.count_for_models`' table
    """
    first, second, window = datasets.count_views(config)
    return count_for_models(first, models, second=second, window=window, seed=config.seed)


@bounded_threads
def structure_stage(
    folder: RunFolder, config: PipelineConfig, models: FeatureModels
) -> StructureResult:
    """
    How many hidden parameters the features show (from no label), and how disentangled they
    are (against the true values at the last step of fresh labelled trajectories):
    ``count.csv`` and ``disentanglement.csv``.

    :param folder: the run folder
    :param config: the run's settings
    :param models: the fitted models
    :return: the tables and timings
    """
    timer = _Timer()
    count, skipped = pd.DataFrame(), ""
    if config.data is None:
        count = count_run(config, models)
        folder.write_csv("count.csv", count)
        timer.lap("count")
    else:
        skipped = (
            "the count compares two episodes of each system, from other starts with the same "
            f"hidden parameters, which needs a simulator; this run reads recorded data "
            f"({config.data})"
        )
    labelled = datasets.disentanglement_data(config)
    scores = pd.DataFrame(columns=["features", *DISENTANGLEMENT_COLUMNS])
    if len(labelled.hidden_params.columns):
        last = labelled.lengths == labelled.horizon  # the features after every transition
        features = {name: array[last, -1] for name, array in models.features(labelled).items()}
        params = labelled.hidden_params[last].reset_index(drop=True)
        scores = disentanglement_scores(features, params, seed=config.seed).reset_index()
    folder.write_csv("disentanglement.csv", scores)
    timer.lap("disentanglement")
    parameters = [str(name) for name in labelled.hidden_params.columns]
    return StructureResult(count, scores, parameters, timer.timings, count_skipped=skipped)


# ---------------------------------------------------------------------------- understanding
def state_effect_model(
    config: PipelineConfig, models: FeatureModels
) -> tuple[RecurrentWorldModel, str]:
    """
    The stateful world model of the state-effect table (``config.state_effect_model``) and
    its name in the report.

    :param config: the run's settings
    :param models: the fitted models
    :return: ``(model, label)``
    """
    choice = config.state_effect_model
    model = models.time_invariant if choice == "time_invariant" else models.baseline
    return model, STATE_EFFECT_LABELS[choice]


@bounded_threads
def understanding_stage(
    folder: RunFolder,
    config: PipelineConfig,
    models: FeatureModels,
    stateless: Sequence[MLPWorldModel],
    told: Mapping[str, MLPWorldModel] | None = None,
) -> ExplainResult:
    """
    The paper's understanding tools for fitted models: with ``told``, first what knowing the
    hidden parameters is worth to the one-step loss (``parameter_value.csv``: "can this be
    learned here"); the state-effect table and figure (the
    stateful model of ``config.state_effect_model``, by default the time-invariant GRU,
    against each stateless model, on ``n_effect_trajectories`` held-out trajectories, split by
    the value of each hidden parameter), the imagined-vs-real check (for one hidden
    parameter; the only part that runs the env) and the maps of the three feature sets (one
    figure per parameter: ``maps_<name>.png`` for several).

    :param folder: the run folder
    :param config: the run's settings
    :param models: the fitted models
    :param stateless: fitted stateless models (at least one)
    :param told: the fitted stateless models told the hidden parameters
        (:func:`~sb3_hiddenparam.analysis.parameter_value.told_model`), by
        :func:`~.run_folder.told_sets` key: ``"all"``, and with several each parameter
        alone (``parameter_gains.csv``); ``None``: not measured
    :return: tables and timings
    """
    if not stateless:
        raise ValueError("stateless must hold at least one fitted MLPWorldModel")
    timer = _Timer()
    stateful, label = state_effect_model(config, models)
    test = datasets.held_out(config)
    value, gains = pd.DataFrame(), pd.DataFrame()
    told = dict(told or {})
    if "all" in told and len(test.hidden_params.columns):
        value = parameter_value(stateless[0], told.pop("all"), models.time_invariant, test)
        folder.write_csv("parameter_value.csv", value)
        if told:
            gains = parameter_gains(stateless[0], told, test)
            folder.write_csv("parameter_gains.csv", gains)
        timer.lap("parameter_value")
    tables = [state_effects(stateful, model, test).assign(seed=model.seed) for model in stateless]
    per_seed = pd.concat(tables, ignore_index=True)
    per_seed.attrs.update(tables[0].attrs)
    summary = summarize_state_effects(per_seed)
    folder.write_csv("state_effects.csv", summary)
    folder.write_csv("state_effects_per_seed.csv", per_seed)
    title = f"{config.env_id}: state effects of {per_seed.attrs['parameter']}"
    plot_state_effects(summary, folder.file("state_effects.png"), title=title)
    conv = {label: convergence(stateful)}
    conv.update({f"MLP seed {m.seed}": convergence(m) for m in stateless})
    timer.lap("state_effects")
    parameters = [str(name) for name in test.hidden_params.columns]
    imagination, skipped = pd.DataFrame(), ""
    if len(parameters) == 1:
        skipped = _refuses_initial_state(config, test)
    if len(parameters) == 1 and not skipped:
        ranked = summary[summary["group"] == "all"].dropna(subset=["ratio"])
        variable = str(ranked.loc[ranked["ratio"].idxmax(), "variable"])
        imagination = _imagination(folder, config, models.time_invariant, test, variable)
        timer.lap("imagined_trajectories")
    maps, all_scores = [], []
    data = datasets.map_data(config) if parameters else test
    for name in parameters:
        coords, scores = maps_for_models(
            data,
            models,
            seed=config.seed,
            method=config.map_method,
            parameter=name,
            n_jobs=STAGE_CPUS.get(),
            iterations=config.map_iterations,
        )
        figure = "maps.png" if len(parameters) == 1 else f"maps_{name}.png"
        plot_feature_maps(coords, scores, folder.file(figure), title=f"{config.env_id}: {name}")
        all_scores.append(scores.assign(parameter=name))
        maps.append((name, figure))
    scores = pd.concat(all_scores, ignore_index=True) if all_scores else pd.DataFrame()
    if all_scores:
        folder.write_csv("maps_scores.csv", scores)
        timer.lap("maps")
    return ExplainResult(
        summary,
        per_seed,
        conv,
        imagination,
        scores,
        label,
        parameters,
        maps,
        timer.timings,
        imagination_skipped=skipped,
        parameter_value=value,
        parameter_gains=gains,
    )


def _refuses_initial_state(config: PipelineConfig, data: TrajectoryDataset) -> str:
    """Why the run's env cannot start from a recorded observation (empty when it can): the
    imagined-vs-real check needs ``reset(options={"initial_state": obs})``."""
    if config.data is not None:
        return f"the run reads recorded data ({config.data}), with no simulator to run"
    env = gym.make(config.env_id, **config.env_kwargs)
    try:
        env.reset(seed=config.seed, options={"initial_state": data.observations[0, 0]})
    except (ValueError, TypeError, NotImplementedError) as error:
        return f"the env cannot start from a recorded observation ({error})"
    finally:
        env.close()
    return ""


def _imagination(
    folder: RunFolder,
    config: PipelineConfig,
    world_model: RecurrentWorldModel,
    held_out: TrajectoryDataset,
    variable: str,
) -> pd.DataFrame:
    """The imagined-vs-real check and the figure of its first draw; the summary row."""
    import matplotlib.pyplot as plt

    (parameter,) = held_out.hidden_params.columns
    task = parameter_task(held_out.metadata.get("hidden_param_prior"), parameter)
    labelled = datasets.imagine_labelled(config, task)
    horizon = min(IMAGINE_HORIZON, int(held_out.lengths.max()))
    env = gym.make(config.env_id, **config.env_kwargs)
    try:
        results = check_imagination(
            world_model,
            labelled,
            held_out,
            env,
            variable=variable,
            n_draws=IMAGINE_DRAWS,
            horizon=horizon,
            name=parameter,
            seed=config.seed,
        )
        for key in ("summary", "draws", "per_step"):
            folder.write_csv(f"imagined_{key}.csv", results[key])
        frame = imagine_first_draw(
            world_model, labelled, held_out, results["draws"], horizon, name=parameter, env=env
        )
        names = list(held_out.observation_names)
        units = env.unwrapped.metadata.get("observation_units") or [""] * len(names)
    finally:
        env.close()
    fig = plot_imagined_trajectories(frame, units=dict(zip(names, units, strict=False)))
    save_figure(fig, folder.file("imagined.png"), dpi=110)
    plt.close(fig)
    return results["summary"]
