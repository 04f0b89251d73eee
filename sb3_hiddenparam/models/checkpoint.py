"""Checkpoints of ``RecurrentWorldModel.fit``: what a fit needs to go on, bit for bit."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch as th

from sb3_hiddenparam.common import check_int, space_to_dict
from sb3_hiddenparam.io import load_archive, save_archive
from sb3_hiddenparam.models.base import archive_errors
from sb3_hiddenparam.models.transition import TransitionModel
from sb3_hiddenparam.type_aliases import PathLike
from sb3_hiddenparam.version import __version__

#: The kind of checkpoint archives of a recurrent world model's fit (its name since 0.1).
CHECKPOINT_KIND = "TimeInvariantWorldModelCheckpoint"
_MISSING = "<missing>"


@dataclass
class FitState:
    """
    What changes during ``RecurrentWorldModel.fit`` besides the weights.

    :param optimizer: the Adam optimizer
    :param scheduler: its learning-rate schedule
    :param rng: the NumPy generator of the batch order
    :param generator: the torch generator of the memory permutations
    :param epoch: finished epochs
    :param history: one record of losses per finished epoch
    :param best_loss: with early stopping, the lowest validation loss so far
    :param best_epoch: the epoch that reached it
    :param best_weights: that epoch's weights (``network.*`` arrays)
    :param stopped: whether early stopping ended the fit
    """

    optimizer: th.optim.Optimizer
    scheduler: th.optim.lr_scheduler.LRScheduler
    rng: np.random.Generator
    generator: th.Generator
    epoch: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)
    best_loss: float = float("inf")
    best_epoch: int = 0
    best_weights: dict[str, np.ndarray] | None = None
    stopped: bool = False


def save_checkpoint(
    path: PathLike, model: TransitionModel, state: FitState, data_digest: str
) -> None:
    """
    Save a fit between epochs, atomically, as a safetensors archive: the weights, the
    normalisation, the optimizer and learning-rate-schedule state, both generators' states
    (NumPy's ``bit_generator.state`` as JSON, torch's as a uint8 array), the history, the
    number of finished epochs, the model's settings and spaces, and the data's SHA-256.

    :param path: destination file
    :param model: the model being fitted
    :param state: the fit's state after ``state.epoch`` epochs
    :param data_digest: ``TrajectoryDataset.digest()`` of the data being fitted
    """
    arrays = {**model._network_arrays(), **model._normalisation_arrays()}
    optimizer = state.optimizer.state_dict()
    shapes = {}  # 0-d tensors (Adam's step) are saved with shape (1,): keep the true shapes
    for index, slots in optimizer["state"].items():
        for key, value in slots.items():
            name = f"optimizer.state.{index}.{key}"
            tensor = th.as_tensor(value)
            arrays[name] = tensor.detach().cpu().numpy()
            shapes[name] = list(tensor.shape)
    arrays["torch_rng"] = state.generator.get_state().numpy()
    for name, value in (state.best_weights or {}).items():
        arrays[f"best.{name}"] = value
    groups = [
        {k: list(v) if isinstance(v, tuple) else v for k, v in group.items()}
        for group in optimizer["param_groups"]
    ]
    metadata = {
        "epoch": state.epoch,
        "params": model._saved_params(),
        "observation_space": space_to_dict(model.observation_space),
        "action_space": space_to_dict(model.action_space),
        "data_digest": data_digest,
        "optimizer_param_groups": groups,
        "optimizer_state_shapes": shapes,
        "scheduler": state.scheduler.state_dict(),
        "numpy_rng": state.rng.bit_generator.state,
        "history": state.history,
        "early_stopping": {
            "best_loss": None if state.best_weights is None else state.best_loss,
            "best_epoch": state.best_epoch,
            "stopped": state.stopped,
        },
        "sb3_hiddenparam_version": __version__,
    }
    save_archive(path, CHECKPOINT_KIND, arrays, metadata)


def load_checkpoint(
    path: PathLike, model: TransitionModel, state: FitState, data_digest: str
) -> None:
    """
    Restore a fit saved by :func:`save_checkpoint` into ``model`` and ``state``, after checking
    that it was written by a model with the same settings and spaces, fitting the same data.

    :param path: the checkpoint
    :param model: the model to resume (its network and normalisation are overwritten)
    :param state: a fresh fit state, restored in place
    :param data_digest: ``TrajectoryDataset.digest()`` of the data being fitted
    :raises FileNotFoundError: if ``path`` does not exist
    :raises ValueError: if the checkpoint is corrupted, of another kind, or from another model
        configuration or data (the message names what differs)
    """
    arrays, metadata = load_archive(path, CHECKPOINT_KIND)
    _check_compatible(path, model, metadata, data_digest)
    with archive_errors(path, CHECKPOINT_KIND):
        model._load_network_arrays(arrays)
        model._load_normalisation(arrays)
        slots: dict[int, dict[str, th.Tensor]] = {}
        for name, shape in metadata["optimizer_state_shapes"].items():
            _, _, index, key = name.split(".", 3)
            slots.setdefault(int(index), {})[key] = th.as_tensor(arrays[name]).reshape(shape)
        state.optimizer.load_state_dict(
            {"state": slots, "param_groups": metadata["optimizer_param_groups"]}
        )
        state.scheduler.load_state_dict(metadata["scheduler"])
        state.rng.bit_generator.state = metadata["numpy_rng"]
        state.generator.set_state(th.as_tensor(arrays["torch_rng"]))
        state.epoch = check_int(metadata["epoch"], "epoch", low=0, high=model.n_epochs)
        state.history = [dict(record) for record in metadata["history"]]
        stopping = metadata.get("early_stopping") or {}
        if stopping.get("best_loss") is not None:
            state.best_loss = float(stopping["best_loss"])
            state.best_epoch = int(stopping["best_epoch"])
            state.best_weights = {
                k.removeprefix("best."): v for k, v in arrays.items() if k.startswith("best.")
            }
        state.stopped = bool(stopping.get("stopped", False))
        if len(state.history) != state.epoch:
            raise ValueError(f"{len(state.history)} history records for {state.epoch} epochs")


def _check_compatible(
    path: PathLike, model: TransitionModel, metadata: dict[str, Any], data_digest: str
) -> None:
    """Raise a ``ValueError`` naming every setting (or the data) that differs."""
    saved = metadata.get("params")
    if not isinstance(saved, dict):
        raise ValueError(f"{path} does not hold a valid {CHECKPOINT_KIND}: no params")
    saved = {
        **saved,
        "observation_space": metadata.get("observation_space"),
        "action_space": metadata.get("action_space"),
    }
    current = {
        **model._saved_params(),
        "observation_space": space_to_dict(model.observation_space),
        "action_space": space_to_dict(model.action_space),
    }
    differ = [
        f"{name}={saved.get(name, _MISSING)!r} there, {current.get(name, _MISSING)!r} here"
        for name in sorted(set(saved) | set(current))
        if saved.get(name, _MISSING) != current.get(name, _MISSING)
    ]
    if differ:
        raise ValueError(
            f"{path} was written by a fit with other settings ({'; '.join(differ)}): resume "
            "with the model settings it was written with, or fit without resume_from"
        )
    if metadata.get("data_digest") != data_digest:
        raise ValueError(
            f"{path} was written by a fit on other data (the trajectories' SHA-256 differs): "
            "resume with the data it was written with, or fit without resume_from"
        )
