"""The paper's experiment as one function: collect, fit both world models and the embedder,
evaluate, and write a report folder."""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import torch as th

from sb3_hiddenparam.analysis.probe import (
    evaluate_hidden_param_estimation,
    parameter_task,
    summarize_estimation,
)
from sb3_hiddenparam.collect import collect_trajectories
from sb3_hiddenparam.data import TrajectoryDataset
from sb3_hiddenparam.embedding import LatentBisimEmbedder
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.report import package_versions, plot_estimation, write_report
from sb3_hiddenparam.type_aliases import PathLike
from sb3_hiddenparam.world_model import TimeInvariantWorldModel


@dataclass
class PipelineConfig:
    """
    Settings of one pipeline run (the paper's scale by default).

    :param env_id: Gymnasium env id
    :param env_kwargs: env keyword arguments
    :param n_train: training trajectories (the paper: 5000)
    :param horizon: transitions per trajectory
    :param policy: data-collection policy (``"random"`` or ``"sticky"``)
    :param hold_probability: for ``"sticky"``: chance of repeating the previous action
    :param hidden_size: GRU memory size
    :param invariant_size: split memory for the time-invariant model: only this many units are
        time-invariant, the rest a regular memory (the paper's alternative; default: all units)
    :param ordinary_loss_weight: for the time-invariant model, the weight of the loss with the
        true memory beside the permuted-memory loss (the paper: 1; 0: permuted memories only)
    :param decoder_sizes: hidden layers of the world models' decoder MLP
    :param n_epochs: world-model training epochs
    :param batch_size: trajectories per world-model step
    :param learning_rate: world-model Adam learning rate
    :param embedding_dim: embedding size
    :param n_memories: memories sampled to fit the embedding
    :param n_pairs: state-action pairs in the latent bisimulation distance
    :param embedding_steps: embedding training steps
    :param n_eval_seeds: evaluation seeds (the paper's protocol, each with fresh data)
    :param n_labelled: labelled trajectories per evaluation seed (the paper: 30)
    :param n_test: test trajectories per evaluation seed (the paper: 100)
    :param n_neighbors: k of the kNN probe
    :param seed: seed of everything
    """

    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    n_train: int = 5000
    horizon: int = 50
    policy: str = "sticky"
    hold_probability: float = 0.8
    hidden_size: int = 32
    invariant_size: int | None = None
    ordinary_loss_weight: float = 1.0
    decoder_sizes: tuple[int, ...] = (64, 64)
    n_epochs: int = 120
    batch_size: int = 256
    learning_rate: float = 3e-3
    embedding_dim: int = 16
    n_memories: int = 2000
    n_pairs: int = 256
    embedding_steps: int = 3000
    n_eval_seeds: int = 5
    n_labelled: int = 30
    n_test: int = 100
    n_neighbors: int = 5
    seed: int = 0

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON-serialisable data."""
        data = dataclasses.asdict(self)
        data["decoder_sizes"] = [int(size) for size in self.decoder_sizes]
        return data

    def evaluation_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``evaluate_hidden_param_estimation`` for these settings."""
        return {
            "horizon": self.horizon,
            "n_seeds": self.n_eval_seeds,
            "n_labelled": self.n_labelled,
            "n_test": self.n_test,
            "n_neighbors": self.n_neighbors,
            "seed": self.seed,
            "env_kwargs": self.env_kwargs,
            "policy": self.policy,
            "hold_probability": self.hold_probability,
        }


#: Per-env settings that differ from the defaults.
ENV_PRESETS: dict[str, dict[str, Any]] = {
    "HP-MountainCar-v0": {"horizon": 50, "hidden_size": 32, "n_epochs": 120},
    "HP-Pusher-v0": {"horizon": 30, "hidden_size": 64, "n_epochs": 120},
    "HP-UAV-v0": {
        "horizon": 50,
        "hidden_size": 64,
        "n_epochs": 80,
        "decoder_sizes": (256, 256),
        "ordinary_loss_weight": 0.0,
    },
}

#: A tiny budget for smoke tests (``--quick``).
QUICK_OVERRIDES: dict[str, Any] = {
    "n_train": 128,
    "horizon": 20,
    "hidden_size": 8,
    "n_epochs": 2,
    "batch_size": 64,
    "n_memories": 64,
    "n_pairs": 16,
    "embedding_steps": 20,
    "n_eval_seeds": 2,
    "n_labelled": 10,
    "n_test": 20,
}


def default_config(
    env_id: str, *, quick: bool = False, seed: int = 0, env_kwargs: dict[str, Any] | None = None
) -> PipelineConfig:
    """
    The settings for ``env_id``: the paper's scale with the env's preset, or a tiny budget.

    :param env_id: Gymnasium env id
    :param quick: use :data:`QUICK_OVERRIDES`
    :param seed: seed of everything
    :param env_kwargs: env keyword arguments
    :return: the config
    """
    settings: dict[str, Any] = dict(ENV_PRESETS.get(env_id.split(":")[-1], {}))
    if quick:
        settings.update(QUICK_OVERRIDES)
    return PipelineConfig(env_id=env_id, env_kwargs=dict(env_kwargs or {}), seed=seed, **settings)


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
    models: Sequence[TimeInvariantWorldModel], data: TrajectoryDataset
) -> list[TimeInvariantWorldModel]:
    """
    Fit several world models at once, one Python thread and one torch thread each.

    The networks are small, so torch gains little from splitting one operation over cores,
    while independent models keep every core busy (torch releases the GIL inside its
    operations): on 2 cores this is about twice as fast as fitting them one after the other.
    Each model has its own seeded generators, so results do not depend on the scheduling.

    :param models: unfitted models
    :param data: training trajectories
    :return: the fitted models
    """
    for position, model in enumerate(models):
        model._progress_position = position
    with torch_threads(1), ThreadPoolExecutor(max_workers=len(models)) as pool:
        return list(pool.map(lambda model: model.fit(data), models))


@dataclass
class PipelineResult:
    """What :func:`run_pipeline` produced."""

    config: PipelineConfig
    results: pd.DataFrame
    summary: pd.DataFrame
    baseline: TimeInvariantWorldModel
    time_invariant: TimeInvariantWorldModel
    embedder: LatentBisimEmbedder
    timings: dict[str, float]
    out_dir: Path


def run_pipeline(
    config: PipelineConfig, out_dir: PathLike, *, progress_bar: bool = True
) -> PipelineResult:
    """
    Run the paper's experiment and write the report folder.

    ``out_dir`` receives ``results.csv`` (mean and spread per feature set and step),
    ``results_per_seed.csv``, ``accuracy.png`` (or ``error.png`` for continuous parameters),
    ``report.md``, ``config.json``, ``training_history.csv`` and ``models/`` (the fitted
    world models and embedder as safetensors files).

    :param config: the settings
    :param out_dir: the report folder (created)
    :param progress_bar: show progress bars
    :return: results, models and timings
    """
    out = Path(out_dir)
    (out / "models").mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    start_all = time.perf_counter()

    def timed(name: str, fn: Any) -> Any:
        start = time.perf_counter()
        value = fn()
        timings[name] = time.perf_counter() - start
        return value

    data = timed(
        "collect",
        lambda: collect_trajectories(
            config.env_id,
            config.n_train,
            config.horizon,
            policy=config.policy,
            seed=config.seed,
            env_kwargs=config.env_kwargs,
            hold_probability=config.hold_probability,
            progress_bar=progress_bar,
        ),
    )
    # fail before training if the env has no single hidden parameter with a prior
    if len(data.hidden_params.columns) != 1:
        raise ValueError(
            f"{config.env_id} reports hidden parameters {list(data.hidden_params.columns)} in "
            "info['hidden_params']; the pipeline needs exactly one"
        )
    parameter = str(data.hidden_params.columns[0])
    task = parameter_task(data.metadata.get("hidden_param_prior"), parameter)
    model_kwargs: dict[str, Any] = {
        "hidden_size": config.hidden_size,
        "decoder_sizes": tuple(config.decoder_sizes),
        "n_epochs": config.n_epochs,
        "batch_size": config.batch_size,
        "learning_rate": config.learning_rate,
        "seed": config.seed,
        "progress_bar": progress_bar,
    }
    baseline = TimeInvariantWorldModel(
        data.observation_space, data.action_space, time_invariant=False, **model_kwargs
    )
    time_invariant = TimeInvariantWorldModel(
        data.observation_space,
        data.action_space,
        time_invariant=True,
        invariant_size=config.invariant_size,
        ordinary_loss_weight=config.ordinary_loss_weight,
        **model_kwargs,
    )
    timed("fit_world_models", lambda: fit_concurrently([baseline, time_invariant], data))
    embedder = timed(
        "fit_embedder",
        lambda: LatentBisimEmbedder(
            time_invariant,
            embedding_dim=config.embedding_dim,
            n_memories=config.n_memories,
            n_pairs=config.n_pairs,
            n_steps=config.embedding_steps,
            seed=config.seed,
            progress_bar=progress_bar,
        ).fit(data),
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
    timings["total"] = time.perf_counter() - start_all

    baseline.save(out / "models" / "baseline_world_model.safetensors")
    time_invariant.save(out / "models" / "time_invariant_world_model.safetensors")
    embedder.save(out / "models" / "embedder.safetensors")
    atomic_write_text(out / "results.csv", summary.to_csv(index=False))
    atomic_write_text(out / "results_per_seed.csv", results.to_csv(index=False))
    history = pd.concat(
        [
            baseline.history_.assign(model="Baseline"),  # type: ignore[union-attr]
            time_invariant.history_.assign(model="Time-Invariant"),  # type: ignore[union-attr]
        ],
        ignore_index=True,
    )
    atomic_write_text(out / "training_history.csv", history.to_csv(index=False))
    figure = plot_estimation(results, task, out, title=f"{config.env_id}: {parameter}")
    meta = {
        "config": config.to_dict(),
        "timings_s": timings,
        "parameter": parameter,
        "task": task,
        "versions": package_versions(),
        "data": {"n_trajectories": len(data), "mean_length": float(data.lengths.mean())},
    }
    atomic_write_text(out / "config.json", json.dumps(meta, indent=2))
    write_report(out / "report.md", summary, meta, history, figure.name)
    return PipelineResult(
        config, results, summary, baseline, time_invariant, embedder, timings, out
    )
