"""The paper's experiment as one function: collect, fit both world models and the embedder,
evaluate, and write a report folder."""

from __future__ import annotations

import contextlib
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import pandas as pd

from sb3_hiddenparam.analysis.probe import (
    evaluate_hidden_param_estimation,
    parameter_tasks,
    resolve_probe,
    summarize_estimation,
)
from sb3_hiddenparam.collect import collect_trajectories
from sb3_hiddenparam.common import check_int
from sb3_hiddenparam.concurrency import fit_concurrently, torch_threads
from sb3_hiddenparam.config import (
    ENV_PRESETS,
    QUICK_OVERRIDES,
    RENAMED_FIELDS,
    PipelineConfig,
    default_config,
)
from sb3_hiddenparam.data import TrajectoryDataset
from sb3_hiddenparam.embedding import LatentBisimEmbedder
from sb3_hiddenparam.explain import (
    STATELESS_MODEL,
    ExplainResult,
    StructureResult,
    compare_probes_for_models,
    explain_models,
    run_probe_floor,
    structure_models,
)
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.mlp_world_model import MLPWorldModel
from sb3_hiddenparam.report import (
    estimation_figure_name,
    package_versions,
    plot_estimation,
    probe_comparison_lines,
    write_html_report,
    write_report,
)
from sb3_hiddenparam.type_aliases import PathLike
from sb3_hiddenparam.world_model import TimeInvariantWorldModel

__all__ = [
    "CHECKPOINT_DIR",
    "ENV_PRESETS",
    "QUICK_OVERRIDES",
    "RENAMED_FIELDS",
    "WORLD_MODELS",
    "PipelineConfig",
    "PipelineResult",
    "RunFolder",
    "default_config",
    "fit_concurrently",
    "run_pipeline",
    "torch_threads",
]


#: The folder, inside the report folder, that holds what an unfinished run has done so far.
CHECKPOINT_DIR = "checkpoints"
#: The world models the pipeline fits, by file name.
WORLD_MODELS = ("baseline_world_model", "time_invariant_world_model")


class RunFolder:
    """
    The files of a run that is not finished yet, in ``<report folder>/checkpoints/``: the
    settings (``config.json``, written first), the training data, world-model fit checkpoints
    (``<model>.checkpoint.safetensors``, while a fit runs) and the fitted models (as each
    stage finishes). ``hp-analyze run --resume`` reuses them; a finished run removes them (and
    the folder, unless it holds files of someone else's, which are never touched).

    :param out_dir: the report folder
    """

    def __init__(self, out_dir: PathLike) -> None:
        self.out = Path(out_dir)
        self.root = self.out / CHECKPOINT_DIR
        self.config = self.root / "config.json"
        self.data = self.root / "train_data.safetensors"

    def model(self, name: str) -> Path:
        """
        Where a fitted model is kept until the run finishes.

        :param name: ``"baseline_world_model"``, ``"time_invariant_world_model"`` or
            ``"embedder"``
        :return: its path
        """
        return self.root / f"{name}.safetensors"

    def fit_checkpoint(self, name: str) -> Path:
        """
        Where the fit of a world model saves its checkpoints.

        :param name: one of :data:`WORLD_MODELS`
        :return: its path
        """
        return self.root / f"{name}.checkpoint.safetensors"

    def prepare(self, config: PipelineConfig, resume: bool) -> bool:
        """
        Without ``resume``, remove what an earlier unfinished run left. With it, check that
        the unfinished run had the same settings.

        :param config: this run's settings
        :param resume: reuse what an unfinished run with the same settings did
        :return: whether there is an unfinished run to resume
        :raises ValueError: if the unfinished run had other settings (the message names them)
        """
        if not resume or not self.config.is_file():
            self.remove()
            return False
        try:
            saved = PipelineConfig.from_dict(json.loads(self.config.read_text())).to_dict()
        except (ValueError, TypeError) as error:
            raise ValueError(
                f"cannot resume: {self.config} is unreadable ({error}); run without --resume "
                "to start over"
            ) from error
        current = config.to_dict()
        differ = [
            f"{key}={saved.get(key)!r} there, {current.get(key)!r} now"
            for key in current
            if saved.get(key) != current.get(key)
        ]
        if differ:
            raise ValueError(
                f"cannot resume the run in {self.out}: it has other settings "
                f"({'; '.join(differ)}); resume with the same settings, or run without "
                "--resume to start over"
            )
        return True

    def start(self, config: PipelineConfig) -> None:
        """
        Begin a new unfinished run: write its settings (the folder's first file).

        :param config: the run's settings
        """
        atomic_write_text(self.config, json.dumps(config.to_dict(), indent=2))

    def files(self) -> list[Path]:
        """Every file a run may keep here (the settings last: they mark an unfinished run)."""
        names = [*WORLD_MODELS, "embedder"]
        stateless = sorted(self.root.glob("mlp_world_model_seed*.safetensors"))
        return [
            *stateless,
            self.data,
            *(self.fit_checkpoint(name) for name in WORLD_MODELS),
            *(self.model(name) for name in names),
            self.config,
        ]

    def remove(self) -> None:
        """
        Remove the run's files, and the folder if nothing else is in it: files of anyone
        else's in a ``checkpoints/`` folder of the report folder are left alone.
        """
        if not self.root.is_dir():
            return
        for path in self.files():
            for leftover in self.root.glob(f".{path.name}.*.tmp"):  # of a killed atomic write
                leftover.unlink(missing_ok=True)
            path.unlink(missing_ok=True)
        with contextlib.suppress(OSError):  # not empty: not only ours
            self.root.rmdir()

    def finish(self) -> None:
        """The run is complete and its report written: remove its files (:meth:`remove`)."""
        self.remove()


@dataclass
class PipelineResult:
    """
    What :func:`run_pipeline` produced.

    ``stages`` says, per stage, whether it ran (``"collected"``, ``"fitted"``), continued
    from a checkpoint (``"resumed"``) or was taken from the unfinished run (``"reused"``).
    """

    config: PipelineConfig
    results: pd.DataFrame
    summary: pd.DataFrame
    baseline: TimeInvariantWorldModel
    time_invariant: TimeInvariantWorldModel
    embedder: LatentBisimEmbedder
    timings: dict[str, float]
    out_dir: Path
    stages: dict[str, str] = field(default_factory=dict)
    stateless: list[MLPWorldModel] = field(default_factory=list)
    understanding: ExplainResult | None = None
    structure: StructureResult | None = None
    #: With several parameters: both probes' last-step scores (:func:`compare_probes`).
    probe_comparison: pd.DataFrame | None = None


def run_pipeline(
    config: PipelineConfig,
    out_dir: PathLike,
    *,
    progress_bar: bool = True,
    resume: bool = False,
    checkpoint_every: int = 1,
) -> PipelineResult:
    """
    Run the paper's experiment and write the report folder.

    One world model pair and one embedder serve every hidden parameter the env reports (none,
    one or several: the features are learnt without labels); each parameter is scored by the
    probe. ``out_dir`` receives ``results.csv`` (mean and spread per parameter, feature set
    and step), ``results_per_seed.csv``, ``accuracy.png`` (or ``error.png`` for a continuous
    parameter; ``estimation.png``, a panel per parameter, for several),
    ``count.csv`` (how many hidden parameters the features show, from no label),
    ``disentanglement.csv``, ``report.md``, ``config.json``, ``training_history.csv`` and
    ``models/`` (the fitted
    world models and embedder as safetensors files). While the run goes on, ``checkpoints/``
    holds what it has finished (see :class:`RunFolder`), so that ``resume=True`` continues an
    interrupted (even killed) run with the same settings: it reuses the data and the fitted
    models, continues the world-model fits from their last checkpoints and gives the same
    results, bit for bit, as a run that was never interrupted. Nothing is written before the
    settings and the env's hidden parameter are checked.

    :param config: the settings
    :param out_dir: the report folder (created)
    :param progress_bar: show progress bars
    :param resume: continue the unfinished run in ``out_dir`` (if there is none, start one);
        without it, what an unfinished run left there is removed first
    :param checkpoint_every: epochs between world-model checkpoints
    :return: results, models, timings and what each stage did
    """
    config.validate()
    checkpoint_every = check_int(checkpoint_every, "checkpoint_every", low=1)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir must be a folder, but {out} is a file")
    folder = RunFolder(out)
    resuming = folder.prepare(config, resume)
    stages: dict[str, str] = {}
    timings: dict[str, float] = {}
    start_all = time.perf_counter()

    def timed(name: str, fn: Any) -> Any:
        start = time.perf_counter()
        value = fn()
        timings[name] = time.perf_counter() - start
        return value

    data = timed("collect", lambda: _training_data(config, folder, resuming, stages, progress_bar))
    tasks = parameter_tasks(data.metadata.get("hidden_param_prior"), data.hidden_params.columns)
    # "auto" becomes the probe it stands for here: the report, config.json and explain see it
    config = replace(config, probe=resolve_probe(config.probe, len(data.hidden_params.columns)))
    baseline, time_invariant, stateless = timed(
        "fit_world_models",
        lambda: _world_models(config, data, folder, stages, progress_bar, checkpoint_every),
    )
    embedder = timed(
        "fit_embedder",
        lambda: _embedder(config, data, time_invariant, folder, stages, progress_bar),
    )
    results = timed(
        "evaluate",
        lambda: evaluate_hidden_param_estimation(
            config.env_id,
            baseline,
            time_invariant,
            embedder,
            progress_bar=progress_bar,
            **config.evaluation_kwargs(),
        ),
    )
    summary = summarize_estimation(results)
    floor = run_probe_floor(config, tasks) if tasks else {}
    comparison = None
    if len(tasks) > 1:  # several parameters: the other probe on the same trajectories too
        comparison = timed(
            "evaluate_other_probe",
            lambda: compare_probes_for_models(
                config, tasks, summary, floor, baseline, time_invariant, embedder
            ),
        )
    out.mkdir(parents=True, exist_ok=True)
    structure = timed(
        "structure",
        lambda: structure_models(out, config, baseline, time_invariant, embedder),
    )
    understanding = None
    if stateless:
        understanding = timed(
            "explain",
            lambda: explain_models(
                out,
                config,
                baseline,
                time_invariant,
                embedder,
                stateless,
                progress_bar=progress_bar,
            ),
        )
    timings["total"] = time.perf_counter() - start_all

    baseline.save(out / "models" / "baseline_world_model.safetensors")
    time_invariant.save(out / "models" / "time_invariant_world_model.safetensors")
    embedder.save(out / "models" / "embedder.safetensors")
    for model in stateless:
        model.save(out / "models" / STATELESS_MODEL.format(seed=model.seed))
    atomic_write_text(out / "results.csv", summary.to_csv(index=False))
    atomic_write_text(out / "results_per_seed.csv", results.to_csv(index=False))
    if comparison is not None:
        atomic_write_text(out / "probe_comparison.csv", comparison.to_csv(index=False))
    history = pd.concat(
        [
            baseline.history_.assign(model="Baseline"),
            time_invariant.history_.assign(model="Time-Invariant"),
        ],
        ignore_index=True,
    )
    atomic_write_text(out / "training_history.csv", history.to_csv(index=False))
    figure = estimation_figure_name(tasks) if tasks else ""
    if tasks:
        title = config.env_id if len(tasks) > 1 else f"{config.env_id}: {next(iter(tasks))}"
        plot_estimation(results, tasks, out, title=title, probe=config.probe)
    meta: dict[str, Any] = {
        "config": config.to_dict(),
        "timings_s": timings,
        "stages": stages,
        "tasks": tasks,
        "figure": figure,
        "versions": package_versions(),
        "data": {"n_trajectories": len(data), "mean_length": float(data.lengths.mean())},
    }
    if tasks:
        meta["probe_floor"] = floor
    if len(tasks) == 1:  # as in runs of 0.1, which had one parameter
        meta["parameter"], meta["task"] = next(iter(tasks.items()))
    meta["structure_timings_s"] = structure.timings
    if understanding is not None:
        meta["explain_timings_s"] = understanding.timings
    atomic_write_text(out / "config.json", json.dumps(meta, indent=2))
    sections = structure.sections + (understanding.sections if understanding is not None else [])
    if comparison is not None:
        sections = probe_comparison_lines(comparison, config.probe) + sections
    write_report(out / "report.md", summary, meta, history, figure, extra=sections)
    write_html_report(out / "report.md", out / "report.html")
    folder.finish()
    return PipelineResult(
        config,
        results,
        summary,
        baseline,
        time_invariant,
        embedder,
        timings,
        out,
        stages,
        stateless,
        understanding,
        structure,
        comparison,
    )


def _training_data(
    config: PipelineConfig,
    folder: RunFolder,
    resuming: bool,
    stages: dict[str, str],
    progress_bar: bool,
) -> TrajectoryDataset:
    """Collect the training data, or reuse the unfinished run's; check its hidden parameter."""
    if resuming and folder.data.is_file():
        stages["collect"] = "reused"
        return TrajectoryDataset.load(folder.data)
    data = collect_trajectories(
        config.env_id, **config.collection_kwargs(), progress_bar=progress_bar
    )
    # fail before training (and before writing anything) if the env does not keep the
    # hidden-parameter contract, or a hidden parameter has no prior or does not vary
    prior = data.metadata.get("hidden_param_prior")
    if prior is None:
        raise ValueError(
            f"{config.env_id} has no hidden_param_prior (it reports "
            f"{list(data.hidden_params.columns)} in info['hidden_params']): the pipeline needs "
            "an env that keeps the hidden-parameter contract (an env attribute "
            "hidden_param_prior, empty for an env with no varying parameter, and "
            "info['hidden_params'] on reset and every step)"
        )
    parameter_tasks(prior, data.hidden_params.columns)
    if not resuming:
        folder.start(config)
    data.save(folder.data)
    stages["collect"] = "collected"
    return data


def _world_models(
    config: PipelineConfig,
    data: TrajectoryDataset,
    folder: RunFolder,
    stages: dict[str, str],
    progress_bar: bool,
    checkpoint_every: int,
) -> tuple[TimeInvariantWorldModel, TimeInvariantWorldModel, list[MLPWorldModel]]:
    """Fit the baseline and time-invariant world models and the stateless models (all at
    once), or reuse them."""
    common: dict[str, Any] = {
        "hidden_size": config.hidden_size,
        "decoder_sizes": tuple(config.decoder_sizes),
        "n_epochs": config.n_epochs,
        "batch_size": config.batch_size,
        "learning_rate": config.learning_rate,
        "seed": config.seed,
        "progress_bar": progress_bar,
    }
    spaces_ = (data.observation_space, data.action_space)
    models = {
        "baseline_world_model": TimeInvariantWorldModel(*spaces_, time_invariant=False, **common),
        "time_invariant_world_model": TimeInvariantWorldModel(
            *spaces_,
            time_invariant=True,
            invariant_size=config.invariant_size,
            ordinary_loss_weight=config.ordinary_loss_weight,
            **common,
        ),
    }
    stateless = {
        f"mlp_world_model_seed{seed}": MLPWorldModel.matching(
            models["baseline_world_model"], seed=seed, progress_bar=progress_bar
        )
        for seed in range(config.n_stateless_seeds)
    }
    to_fit: list[str] = []
    fit_kwargs: list[dict[str, Any]] = []
    for name in stateless:
        if folder.model(name).is_file():
            stateless[name] = MLPWorldModel.load(folder.model(name))
            stages[name] = "reused"
        else:
            to_fit.append(name)
            fit_kwargs.append({})
            stages[name] = "fitted"
    for name in WORLD_MODELS:
        if folder.model(name).is_file():
            models[name] = TimeInvariantWorldModel.load(folder.model(name))
            stages[name] = "reused"
            continue
        checkpoint = folder.fit_checkpoint(name)
        resume_from = checkpoint if checkpoint.is_file() else None
        stages[name] = "resumed" if resume_from is not None else "fitted"
        to_fit.append(name)
        fit_kwargs.append(
            {
                "checkpoint_path": checkpoint,
                "checkpoint_every": checkpoint_every,
                "resume_from": resume_from,
            }
        )
    every: dict[str, Any] = {**models, **stateless}
    # the world models first: they take longest, so they start first on the cores
    order = sorted(to_fit, key=lambda name: name not in models)
    fit_concurrently(
        [every[name] for name in order], data, [fit_kwargs[to_fit.index(n)] for n in order]
    )
    for name in order:
        every[name].save(folder.model(name))
        if name in models:
            folder.fit_checkpoint(name).unlink(missing_ok=True)
    return (
        models["baseline_world_model"],
        models["time_invariant_world_model"],
        list(stateless.values()),
    )


def _embedder(
    config: PipelineConfig,
    data: TrajectoryDataset,
    time_invariant: TimeInvariantWorldModel,
    folder: RunFolder,
    stages: dict[str, str],
    progress_bar: bool,
) -> LatentBisimEmbedder:
    """Fit the embedder on the time-invariant world model, or reuse it."""
    path = folder.model("embedder")
    if path.is_file():
        stages["embedder"] = "reused"
        return LatentBisimEmbedder.load(path, time_invariant)
    embedder = LatentBisimEmbedder(
        time_invariant,
        embedding_dim=config.embedding_dim,
        n_memories=config.n_memories,
        n_state_action_pairs=config.n_state_action_pairs,
        n_steps=config.embedding_steps,
        seed=config.seed,
        progress_bar=progress_bar,
    ).fit(data)
    embedder.save(path)
    stages["embedder"] = "fitted"
    return embedder
