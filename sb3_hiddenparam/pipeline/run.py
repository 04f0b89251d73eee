"""run_pipeline: the paper's experiment end to end (collect, fit both world models, the
embedder and the stateless models, then the stages) into a run folder, resumable."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

import pandas as pd

from sb3_hiddenparam.analysis.estimation import plot_estimation
from sb3_hiddenparam.analysis.parameter_value import told_data, told_model
from sb3_hiddenparam.analysis.probes import resolve_probe
from sb3_hiddenparam.analysis.tasks import data_tasks
from sb3_hiddenparam.common import check_int
from sb3_hiddenparam.data.dataset import TrajectoryDataset
from sb3_hiddenparam.models.base import check_device
from sb3_hiddenparam.models.concurrency import fit_concurrently
from sb3_hiddenparam.models.embedding import LatentBisimEmbedder
from sb3_hiddenparam.models.features import FeatureModels
from sb3_hiddenparam.models.precision import resolve_precision
from sb3_hiddenparam.models.recurrent import RecurrentWorldModel, TimeInvariantWorldModel
from sb3_hiddenparam.models.stateless import MLPWorldModel
from sb3_hiddenparam.pipeline import datasets
from sb3_hiddenparam.pipeline.config import PipelineConfig
from sb3_hiddenparam.pipeline.report import package_versions, write_reports
from sb3_hiddenparam.pipeline.run_folder import (
    EMBEDDER,
    STATELESS,
    TIME_INVARIANT_REFIT,
    WORLD_MODELS,
    RunFolder,
    told_name,
    told_sets,
)
from sb3_hiddenparam.pipeline.sections import report_sections
from sb3_hiddenparam.pipeline.stages import (
    EstimationResult,
    ExplainResult,
    StructureResult,
    estimation_stage,
    structure_stage,
    understanding_stage,
)
from sb3_hiddenparam.type_aliases import PathLike

Value = TypeVar("Value")


@dataclass
class PipelineResult:
    """
    What :func:`run_pipeline` produced.

    ``stages`` says, per stage, whether it ran (``"collected"``, ``"read"`` from a file,
    ``"fitted"``), continued from a checkpoint (``"resumed"``) or was taken from the
    unfinished run (``"reused"``).
    """

    config: PipelineConfig
    results: pd.DataFrame
    summary: pd.DataFrame
    baseline: RecurrentWorldModel
    time_invariant: RecurrentWorldModel
    embedder: LatentBisimEmbedder
    timings: dict[str, float]
    out_dir: Path
    stages: dict[str, str] = field(default_factory=dict)
    stateless: list[MLPWorldModel] = field(default_factory=list)
    understanding: ExplainResult | None = None
    structure: StructureResult | None = None
    #: With several parameters: every probe's last-step scores (``probe_comparison.csv``).
    probe_comparison: pd.DataFrame | None = None

    @property
    def models(self) -> FeatureModels:
        """The three fitted models as one bundle."""
        return FeatureModels(self.baseline, self.time_invariant, self.embedder)


def run_pipeline(
    config: PipelineConfig,
    out_dir: PathLike,
    *,
    progress_bar: bool = True,
    resume: bool = False,
    checkpoint_every: int = 1,
) -> PipelineResult:
    """
    Run the paper's experiment and write the run folder (:class:`RunFolder`).

    One world model pair and one embedder serve every hidden parameter the env reports (none,
    one or several: the features are learnt without labels); each parameter is scored by the
    probe. The folder receives ``results.csv`` (mean and spread per parameter, feature set
    and step), ``results_per_seed.csv``, ``accuracy.png`` (or ``error.png`` for a continuous
    parameter; ``estimation.png``, a panel per parameter, for several), the structure stage's
    ``count.csv`` and ``disentanglement.csv``, the understanding stage's files, ``report.md``,
    ``report.html``, ``config.json``, ``training_history.csv``, ``timings.csv`` (seconds per
    stage and per model fit) and ``models/`` (the fitted world models, embedder and stateless
    models as safetensors files). While the run goes on,
    ``checkpoints/`` holds what it has finished, so that ``resume=True`` continues an
    interrupted (even killed) run with the same settings: it reuses the data and the fitted
    models, continues the world-model fits from their last checkpoints and gives the same
    results, bit for bit, as a run that was never interrupted. Nothing is written before the
    settings and the env's hidden parameter are checked.

    :param config: the settings
    :param out_dir: the run folder (created)
    :param progress_bar: show progress bars
    :param resume: continue the unfinished run in ``out_dir`` (if there is none, start one);
        without it, what an unfinished run left there is removed first
    :param checkpoint_every: epochs between world-model checkpoints
    :return: results, models, timings and what each stage did
    """
    config.validate()
    check_device(config.device)  # a CUDA device that is not there stops the run here
    checkpoint_every = check_int(checkpoint_every, "checkpoint_every", low=1)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir must be a folder, but {out} is a file")
    folder = RunFolder(out)
    run = _Run(config, folder, folder.prepare(config, resume), progress_bar, checkpoint_every)
    stages = run.stages
    timings: dict[str, float] = {}
    start_all = time.perf_counter()

    def timed(name: str, fn: Callable[[], Value]) -> Value:
        start = time.perf_counter()
        value = fn()
        timings[name] = time.perf_counter() - start
        return value

    data = timed("collect", run.training_data)
    tasks = data_tasks(data)
    # "auto" becomes the probe it stands for here: the report, config.json and explain see it
    config = replace(config, probe=resolve_probe(config.probe, len(data.hidden_params.columns)))
    run.config = config
    baseline, time_invariant, stateless, told = timed(
        "fit_world_models", lambda: run.world_models(data)
    )
    embedder = timed("fit_embedder", lambda: run.embedder(data, time_invariant))
    models = FeatureModels(baseline, time_invariant, embedder)
    estimation = estimation_stage(config, models, tasks, progress_bar=progress_bar)
    timings.update(estimation.timings)
    out.mkdir(parents=True, exist_ok=True)
    structure = timed("structure", lambda: structure_stage(folder, config, models))
    understanding = None
    if stateless:
        understanding = timed(
            "explain", lambda: understanding_stage(folder, config, models, stateless, told)
        )
    timings["total"] = time.perf_counter() - start_all

    folder.save_models(models, stateless, told)
    history = _write_estimation(folder, config, estimation, models)
    meta = _run_meta(config, estimation, data, timings, stages)
    meta["epochs"] = {  # trained, and kept (early stopping keeps its lowest epoch)
        label: {
            "trained": 0 if model.history_ is None else len(model.history_),
            "kept": model.best_epoch_,
        }
        for label, model in (("Baseline", baseline), ("Time-Invariant", time_invariant))
    }
    meta["fit_timings_s"] = run.fit_timings
    if run.time_invariance:
        meta["time_invariance"] = run.time_invariance
    meta["precision"] = resolve_precision(config.precision, time_invariant.device)
    meta["structure_timings_s"] = structure.timings
    if understanding is not None:
        meta["explain_timings_s"] = understanding.timings
    folder.write_meta(meta)
    sections = report_sections(config, structure, understanding, estimation.comparison)
    write_reports(folder.out, estimation.summary, meta, history, sections)
    folder.finish()
    return PipelineResult(
        config,
        estimation.results,
        estimation.summary,
        baseline,
        time_invariant,
        embedder,
        timings,
        out,
        stages,
        stateless,
        understanding,
        structure,
        estimation.comparison,
    )


def _write_estimation(
    folder: RunFolder, config: PipelineConfig, estimation: EstimationResult, models: FeatureModels
) -> pd.DataFrame:
    """The estimation stage's files and ``training_history.csv``; the history."""
    folder.write_csv("results.csv", estimation.summary)
    folder.write_csv("results_per_seed.csv", estimation.results)
    if estimation.comparison is not None:
        folder.write_csv("probe_comparison.csv", estimation.comparison)
    histories = [models.baseline.history_, models.time_invariant.history_]
    assert histories[0] is not None and histories[1] is not None  # fitted
    history = pd.concat(
        [histories[0].assign(model="Baseline"), histories[1].assign(model="Time-Invariant")],
        ignore_index=True,
    )
    folder.write_csv("training_history.csv", history)
    tasks = estimation.tasks
    if tasks:
        title = config.env_id if len(tasks) > 1 else f"{config.env_id}: {next(iter(tasks))}"
        plot_estimation(estimation.results, tasks, folder.out, title=title, probe=config.probe)
    return history


def _run_meta(
    config: PipelineConfig,
    estimation: EstimationResult,
    data: TrajectoryDataset,
    timings: dict[str, float],
    stages: dict[str, str],
) -> dict[str, Any]:
    """``config.json``: the settings, timings, what each stage did, the tasks and versions."""
    from sb3_hiddenparam.analysis.estimation import estimation_figure_name

    tasks = estimation.tasks
    meta: dict[str, Any] = {
        "config": config.to_dict(),
        "timings_s": timings,
        "stages": stages,
        "tasks": tasks,
        "figure": estimation_figure_name(tasks) if tasks else "",
        "versions": package_versions(),
        "data": {
            "n_trajectories": len(data),
            "mean_length": float(data.lengths.mean()),
            **datasets.split_description(config),
        },
    }
    if tasks:
        meta["probe_floor"] = estimation.floor
    if len(tasks) == 1:  # as in runs of 0.1, which had one parameter
        meta["parameter"], meta["task"] = next(iter(tasks.items()))
    return meta


class _Run:
    """
    The steps of one run that fit or reuse what an unfinished run left: its settings, folder,
    whether it resumes, and what each step did (``stages``).
    """

    def __init__(
        self,
        config: PipelineConfig,
        folder: RunFolder,
        resuming: bool,
        progress_bar: bool,
        checkpoint_every: int,
    ) -> None:
        self.config = config
        self.folder = folder
        self.resuming = resuming
        self.progress_bar = progress_bar
        self.checkpoint_every = checkpoint_every
        self.stages: dict[str, str] = {}
        #: seconds each model's fit took, by archive name (fitted side by side: they overlap)
        self.fit_timings: dict[str, float] = {}
        self._embedder: LatentBisimEmbedder | None = None
        #: the time-invariance check (:meth:`_checked_ratio`): its limit, the ratio, and, after
        #: a refit, the refit's ratio, both permuted losses and which fit was kept
        self.time_invariance: dict[str, Any] = {}

    def training_data(self) -> TrajectoryDataset:
        """Collect the training data, or reuse the unfinished run's; check its hidden
        parameters."""
        folder = self.folder
        if self.resuming and folder.pending_data.is_file():
            self.stages["collect"] = "reused"
            return TrajectoryDataset.load(folder.pending_data)
        data = datasets.training_data(self.config, progress_bar=self.progress_bar)
        if not self.resuming:
            folder.start(self.config)
        data.save(folder.pending_data)
        self.stages["collect"] = "collected" if self.config.data is None else "read"
        return data

    def world_models(
        self, data: TrajectoryDataset
    ) -> tuple[RecurrentWorldModel, RecurrentWorldModel, list[MLPWorldModel], Any]:
        """Fit the baseline and time-invariant world models, the stateless models and, for
        labelled data, the stateless model told the hidden parameters (all at once), or reuse
        them."""
        config, folder, stages = self.config, self.folder, self.stages
        common = {**config.world_model_kwargs(), "progress_bar": self.progress_bar}
        spaces_ = (data.observation_space, data.action_space)
        models: dict[str, RecurrentWorldModel] = {
            WORLD_MODELS[0]: RecurrentWorldModel(*spaces_, time_invariant=False, **common),
            WORLD_MODELS[1]: TimeInvariantWorldModel(
                *spaces_,
                invariant_size=config.invariant_size,
                ordinary_loss_weight=config.ordinary_loss_weight,
                **common,
            ),
        }
        stateless = {
            STATELESS.format(seed=seed): MLPWorldModel.matching(
                models[WORLD_MODELS[0]], seed=seed, progress_bar=self.progress_bar
            )
            for seed in range(config.n_stateless_seeds)
        }
        told_options: dict[str, dict[str, Any]] = {}
        parameters = [str(c) for c in data.hidden_params.columns]
        if stateless and parameters:  # "can this be learned here": all told, each alone
            for key, names in told_sets(parameters).items():
                stateless[told_name(key)] = told_model(models[WORLD_MODELS[0]], data, names)
                told_options[told_name(key)] = {"data": told_data(data, names)}
        to_fit: list[str] = []
        fit_kwargs: list[dict[str, Any]] = []
        for name in stateless:
            if folder.pending_model(name).is_file():
                stateless[name] = MLPWorldModel.load(folder.pending_model(name))
                stages[name] = "reused"
            else:
                to_fit.append(name)
                fit_kwargs.append(told_options.get(name, {}))
                stages[name] = "fitted"
        for name in WORLD_MODELS:
            reused = self._reused_world_model(name)
            if reused is not None:
                models[name] = reused
                continue
            to_fit.append(name)
            fit_kwargs.append(self._checkpoint_options(name))
            if name == WORLD_MODELS[1]:  # the embedder next, beside the models still fitting
                fit_kwargs[-1]["then"] = lambda model: (
                    None if self._needs_refit(model) else self.embedder(data, model)
                )
        every: dict[str, Any] = {**models, **stateless}
        # the world models first: they take longest, so they start first on the cores
        order = sorted(to_fit, key=lambda name: name not in models)
        durations: list[float] = []
        fit_concurrently(
            [every[name] for name in order],
            data,
            [fit_kwargs[to_fit.index(n)] for n in order],
            durations=durations,
        )
        self.fit_timings.update(zip(order, durations, strict=True))
        for name in order:
            every[name].save(folder.pending_model(name))
            if name in models:
                folder.fit_checkpoint(name).unlink(missing_ok=True)
        time_invariant = models[WORLD_MODELS[1]]
        ratio = self._checked_ratio(time_invariant)
        if ratio is not None:
            self.time_invariance = {"limit": self.config.time_invariance_limit, "ratio": ratio}
            if self._needs_refit(time_invariant):
                models[WORLD_MODELS[1]] = self._refit_time_invariant(data, time_invariant)
        told = {
            key: stateless.pop(told_name(key))
            for key in told_sets(parameters)
            if told_name(key) in stateless
        }
        return models[WORLD_MODELS[0]], models[WORLD_MODELS[1]], list(stateless.values()), told

    def _reused_world_model(self, name: str) -> RecurrentWorldModel | None:
        """The world model ``name`` an unfinished run saved (its stage ``"reused"``), or
        ``None``."""
        path = self.folder.pending_model(name)
        if not path.is_file():
            return None
        self.stages[name] = "reused"
        return RecurrentWorldModel.load(path)

    def _checkpoint_options(self, name: str) -> dict[str, Any]:
        """The fit options of the world model ``name``: its checkpoints, continued from the
        unfinished run's (its stage ``"resumed"``, else ``"fitted"``)."""
        checkpoint = self.folder.fit_checkpoint(name)
        resume_from = checkpoint if checkpoint.is_file() else None
        self.stages[name] = "resumed" if resume_from is not None else "fitted"
        return {
            "checkpoint_path": checkpoint,
            "checkpoint_every": self.checkpoint_every,
            "resume_from": resume_from,
        }

    def _checked_ratio(self, model: RecurrentWorldModel) -> float | None:
        """The time-invariant model's :func:`permuted_loss_ratio` where the time-invariance
        check applies (a limit is set and the model has the ordinary loss), else ``None``."""
        if self.config.time_invariance_limit is None or model.ordinary_loss_weight == 0:
            return None
        return permuted_loss_ratio(model)

    def _needs_refit(self, model: RecurrentWorldModel) -> bool:
        """Whether the time-invariant model's memory held transient state: its checked ratio
        above the config's limit (see :attr:`PipelineConfig.time_invariance_limit`)."""
        ratio, limit = self._checked_ratio(model), self.config.time_invariance_limit
        return ratio is not None and limit is not None and ratio > limit

    def _refit_time_invariant(
        self, data: TrajectoryDataset, first: RecurrentWorldModel
    ) -> RecurrentWorldModel:
        """Fit the time-invariant model again without the ordinary loss (or reuse the
        unfinished run's refit); keep the fit whose permuted validation loss is lower."""
        name = TIME_INVARIANT_REFIT
        refit = self._reused_world_model(name)
        if refit is None:
            refit = type(first)(**{**first.get_params(), "ordinary_loss_weight": 0.0})
            start = time.perf_counter()
            refit.fit(data, **self._checkpoint_options(name))
            self.fit_timings[name] = time.perf_counter() - start
            refit.save(self.folder.pending_model(name))
            self.folder.fit_checkpoint(name).unlink(missing_ok=True)
        losses = [_kept_epoch(model)["val_loss_permuted"] for model in (first, refit)]
        kept = refit if losses[1] < losses[0] else first
        self.time_invariance.update(
            refit_ratio=permuted_loss_ratio(refit),
            val_loss_permuted=losses[0],
            refit_val_loss_permuted=losses[1],
            kept="refit" if kept is refit else "first",
        )
        return kept

    def embedder(
        self, data: TrajectoryDataset, time_invariant: RecurrentWorldModel
    ) -> LatentBisimEmbedder:
        """Fit the embedder on the time-invariant world model (once: :meth:`world_models` fits
        it right after that model, beside the others), or reuse it."""
        if self._embedder is not None:
            return self._embedder
        path = self.folder.pending_model(EMBEDDER)
        if path.is_file():
            self.stages[EMBEDDER] = "reused"
            self._embedder = LatentBisimEmbedder.load(path, time_invariant)
            return self._embedder
        start = time.perf_counter()
        embedder = LatentBisimEmbedder(
            time_invariant, **self.config.embedder_kwargs(), progress_bar=self.progress_bar
        ).fit(data)
        self.fit_timings[EMBEDDER] = time.perf_counter() - start
        embedder.save(path)
        self.stages[EMBEDDER] = "fitted"
        self._embedder = embedder
        return embedder


def _kept_epoch(model: RecurrentWorldModel) -> pd.Series:
    """The training history's row of the epoch whose weights ``model`` keeps."""
    history = model.history_
    assert history is not None
    return history.set_index("epoch").loc[model.best_epoch_ or int(history["epoch"].max())]


def permuted_loss_ratio(model: RecurrentWorldModel) -> float | None:
    """
    The time-invariant model's validation loss with permuted memories over the one with the
    true memories, at the epoch whose weights it keeps (about 1 when the memory holds only
    what is constant along a trajectory).

    :param model: a fitted time-invariant world model
    :return: the ratio (``None`` without a validation loss)
    """
    if model.history_ is None or "val_loss_permuted" not in model.history_:
        return None
    row = _kept_epoch(model)
    return float(row["val_loss_permuted"] / row["val_loss"])
