"""RunFolder: the one place that knows a run's folder: its files, its models, ``config.json``,
and the checkpoints of a run that is not finished yet."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.models.embedding import LatentBisimEmbedder
from sb3_hiddenparam.models.features import FeatureModels
from sb3_hiddenparam.models.recurrent import RecurrentWorldModel
from sb3_hiddenparam.models.stateless import MLPWorldModel
from sb3_hiddenparam.pipeline.config import PipelineConfig
from sb3_hiddenparam.type_aliases import PathLike

#: The folder of the fitted models, inside the report folder.
MODELS_DIR = "models"
#: The folder, inside the report folder, that holds what an unfinished run has done so far.
CHECKPOINT_DIR = "checkpoints"
#: The world models the pipeline fits, by archive name (``models/<name>.safetensors``).
WORLD_MODELS = ("baseline_world_model", "time_invariant_world_model")
#: The archive name, in ``checkpoints/``, of the time-invariant model's refit without the
#: ordinary loss (:attr:`~sb3_hiddenparam.pipeline.PipelineConfig.time_invariance_limit`).
TIME_INVARIANT_REFIT = "time_invariant_world_model_refit"
#: The embedder's archive name.
EMBEDDER = "embedder"
#: The archive name of the stateless model of seed ``s``.
STATELESS = "mlp_world_model_seed{seed}"
#: File name of the stateless model of seed ``s`` in a run's ``models/`` folder.
STATELESS_MODEL = STATELESS + ".safetensors"
#: The archive name of the stateless model told the hidden parameters (the oracle); with
#: several, ``told_world_model_<name>`` is told parameter ``name`` alone.
TOLD = "told_world_model"


def told_sets(parameters: Sequence[str]) -> dict[str, list[str]]:
    """The told models of a run with these hidden parameters: ``"all"`` (every one), and
    with several each parameter alone; key -> the parameters it is told."""
    sets = {"all": list(parameters)} if parameters else {}
    if len(parameters) > 1:
        sets.update({name: [name] for name in parameters})
    return sets


def told_name(key: str) -> str:
    """The archive name of the told model of :func:`told_sets` key ``key``."""
    return TOLD if key == "all" else f"{TOLD}_{key}"


#: The files the estimation stage writes (``probe_comparison.csv`` with several parameters;
#: the figure is ``accuracy.png``, ``error.png`` or ``estimation.png``).
ESTIMATION_FILES = ("results.csv", "results_per_seed.csv", "probe_comparison.csv")
#: The files the structure stage (count and disentanglement) writes into the report folder.
STRUCTURE_FILES = ("count.csv", "disentanglement.csv")
#: The files the understanding stage writes into the report folder.
EXPLAIN_FILES = (
    "parameter_value.csv",
    "parameter_gains.csv",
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
#: The files ``hp-analyze explain --null`` and ``--seeds`` write.
STATE_EFFECT_CHECK_FILES = (
    "state_effect_null.csv",
    "state_effect_null_compare.csv",
    "state_effect_seeds.csv",
    "state_effect_seeds_per_seed.csv",
)
#: The run's own files besides the stages': settings and metadata, history, the report.
RUN_FILES = ("config.json", "training_history.csv", "timings.csv", "report.md", "report.html")


class RunFolder:
    """
    The folder ``hp-analyze run`` writes, and the files in it: the report files of every
    stage, ``config.json`` (the settings and what the run measured), the fitted models in
    ``models/``, and, while the run is not finished, ``checkpoints/``: its settings (written
    first), the training data, world-model fit checkpoints (while a fit runs) and the fitted
    models (as each stage finishes). ``hp-analyze run --resume`` reuses them; a finished run
    removes them (and the folder, unless it holds files of someone else's, which are never
    touched). ``run``, ``explain``, ``--resume`` and the experiments all read a run through
    this class.

    :param out_dir: the report folder
    """

    def __init__(self, out_dir: PathLike) -> None:
        self.out = Path(out_dir)
        self.models = self.out / MODELS_DIR
        self.checkpoints = self.out / CHECKPOINT_DIR
        #: the unfinished run's settings (the first file it writes)
        self.pending_config = self.checkpoints / "config.json"
        #: the unfinished run's training data
        self.pending_data = self.checkpoints / "train_data.safetensors"

    # ------------------------------------------------------------------ report files
    def file(self, name: str) -> Path:
        """
        A report file's path.

        :param name: its name, e.g. ``"results.csv"``
        :return: ``<report folder>/<name>``
        """
        return self.out / name

    def write_text(self, name: str, text: str) -> Path:
        """Write a report file, atomically."""
        return atomic_write_text(self.file(name), text)

    def write_csv(self, name: str, table: pd.DataFrame, *, index: bool = False) -> Path:
        """Write a table as a report file, atomically."""
        return self.write_text(name, table.to_csv(index=index))

    def read_csv(self, name: str) -> pd.DataFrame:
        """Read a table the run wrote."""
        return pd.read_csv(self.file(name))

    def write_meta(self, meta: Mapping[str, Any]) -> Path:
        """Write ``config.json``: the settings and what the run measured."""
        return self.write_text("config.json", json.dumps(meta, indent=2))

    def read(self) -> tuple[dict[str, Any], PipelineConfig]:
        """
        A finished run's ``config.json`` and settings.

        :return: ``(meta, config)``
        :raises ValueError: if the folder holds no finished run
        """
        path = self.file("config.json")
        models = [self.model_file(name) for name in (*WORLD_MODELS, EMBEDDER)]
        missing = [str(p) for p in [path, *models] if not p.is_file()]
        if missing:
            raise ValueError(
                f"{self.out} does not hold a finished run of hp-analyze run: missing "
                f"{', '.join(missing)}"
            )
        meta = json.loads(path.read_text())
        if not isinstance(meta, dict) or "config" not in meta:
            raise ValueError(f"{path} is not the config.json of a finished run (no 'config')")
        return meta, PipelineConfig.from_saved(meta["config"])

    # ------------------------------------------------------------------ models
    def model_file(self, name: str) -> Path:
        """
        A fitted model's archive in ``models/``.

        :param name: ``"baseline_world_model"``, ``"time_invariant_world_model"``,
            ``"embedder"``, ``"mlp_world_model_seed<s>"`` or ``"told_world_model[_<name>]"``
        :return: its path
        """
        return self.models / f"{name}.safetensors"

    def stateless_file(self, seed: int) -> Path:
        """The archive of the stateless model of ``seed`` in ``models/``."""
        return self.model_file(STATELESS.format(seed=seed))

    def save_models(
        self,
        models: FeatureModels,
        stateless: Sequence[MLPWorldModel] = (),
        told: Mapping[str, MLPWorldModel] | None = None,
    ) -> None:
        """Save the fitted models into ``models/`` (safetensors archives): the three, the
        stateless ones and those told the hidden parameters (:func:`told_sets` key ->
        model)."""
        models.baseline.save(self.model_file(WORLD_MODELS[0]))
        models.time_invariant.save(self.model_file(WORLD_MODELS[1]))
        models.embedder.save(self.model_file(EMBEDDER))
        for model in stateless:
            model.save(self.stateless_file(model.seed))
        for key, model in (told or {}).items():
            model.save(self.model_file(told_name(key)))

    def load_told(self, parameters: Sequence[str]) -> dict[str, MLPWorldModel]:
        """The saved stateless models told the hidden parameters, by :func:`told_sets` key
        (empty where the run has none: one made before there were, or on unlabelled data)."""
        paths = {key: self.model_file(told_name(key)) for key in told_sets(parameters)}
        return {key: MLPWorldModel.load(path) for key, path in paths.items() if path.is_file()}

    def load_models(self, device: Any = "auto") -> FeatureModels:
        """
        A finished run's three fitted models, from ``models/`` (safetensors and JSON only).

        :param device: where to put them
        :return: the bundle
        """
        baseline = RecurrentWorldModel.load(self.model_file(WORLD_MODELS[0]), device=device)
        time_invariant = RecurrentWorldModel.load(self.model_file(WORLD_MODELS[1]), device=device)
        embedder = LatentBisimEmbedder.load(self.model_file(EMBEDDER), time_invariant)
        return FeatureModels(baseline, time_invariant, embedder)

    def load_stateless(self, seeds: Sequence[int]) -> dict[int, MLPWorldModel]:
        """The saved stateless models among ``seeds``, by seed."""
        return {
            seed: MLPWorldModel.load(self.stateless_file(seed))
            for seed in seeds
            if self.stateless_file(seed).is_file()
        }

    # ------------------------------------------------------------------ unfinished run
    def pending_model(self, name: str) -> Path:
        """
        Where a fitted model is kept until the run finishes.

        :param name: a world model, ``"embedder"`` or a stateless model's archive name
        :return: its path in ``checkpoints/``
        """
        return self.checkpoints / f"{name}.safetensors"

    def fit_checkpoint(self, name: str) -> Path:
        """
        Where the fit of a world model saves its checkpoints.

        :param name: one of :data:`WORLD_MODELS`
        :return: its path
        """
        return self.checkpoints / f"{name}.checkpoint.safetensors"

    def prepare(self, config: PipelineConfig, resume: bool) -> bool:
        """
        Without ``resume``, remove what an earlier unfinished run left. With it, check that
        the unfinished run had the same settings.

        :param config: this run's settings
        :param resume: reuse what an unfinished run with the same settings did
        :return: whether there is an unfinished run to resume
        :raises ValueError: if the unfinished run had other settings (the message names them)
        """
        if not resume or not self.pending_config.is_file():
            self.remove()
            return False
        try:
            saved = PipelineConfig.from_saved(json.loads(self.pending_config.read_text()))
        except (ValueError, TypeError) as error:
            raise ValueError(
                f"cannot resume: {self.pending_config} is unreadable ({error}); run without "
                "--resume to start over"
            ) from error
        differ = saved.differences(config)
        if differ:
            raise ValueError(
                f"cannot resume the run in {self.out}: it has other settings "
                f"({'; '.join(differ)}); resume with the same settings, or run without "
                "--resume to start over"
            )
        return True

    def start(self, config: PipelineConfig) -> None:
        """
        Begin a new unfinished run: write its settings (the first file in ``checkpoints/``).

        :param config: the run's settings
        """
        atomic_write_text(self.pending_config, json.dumps(config.to_dict(), indent=2))

    def pending_files(self) -> list[Path]:
        """Every file a run may keep in ``checkpoints/`` (the settings last: they mark an
        unfinished run)."""
        stateless = sorted(self.checkpoints.glob("mlp_world_model_seed*.safetensors"))
        stateless += sorted(self.checkpoints.glob(f"{TOLD}*.safetensors"))
        return [
            *stateless,
            self.pending_data,
            *(self.fit_checkpoint(name) for name in (*WORLD_MODELS, TIME_INVARIANT_REFIT)),
            *(self.pending_model(name) for name in (*WORLD_MODELS, TIME_INVARIANT_REFIT, EMBEDDER)),
            self.pending_config,
        ]

    def remove(self) -> None:
        """
        Remove the unfinished run's files, and ``checkpoints/`` if nothing else is in it:
        files of anyone else's there are left alone.
        """
        if not self.checkpoints.is_dir():
            return
        for path in self.pending_files():
            for leftover in self.checkpoints.glob(f".{path.name}.*.tmp"):  # a killed write
                leftover.unlink(missing_ok=True)
            path.unlink(missing_ok=True)
        with contextlib.suppress(OSError):  # not empty: not only ours
            self.checkpoints.rmdir()

    def finish(self) -> None:
        """The run is complete and its report written: remove its checkpoints
        (:meth:`remove`)."""
        self.remove()


def load_run(run_dir: PathLike) -> tuple[dict[str, Any], PipelineConfig]:
    """
    A finished run's ``config.json`` and settings (:meth:`RunFolder.read`).

    :param run_dir: the report folder of ``hp-analyze run``
    :return: ``(meta, config)``
    """
    return RunFolder(run_dir).read()


def load_run_models(run_dir: PathLike) -> FeatureModels:
    """
    A finished run's three fitted models (:meth:`RunFolder.load_models`); unpacks as
    ``baseline, time_invariant, embedder = load_run_models(run_dir)``.

    :param run_dir: the report folder of ``hp-analyze run``
    :return: the bundle
    """
    return RunFolder(run_dir).load_models()
