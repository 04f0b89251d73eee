"""TransitionModel: what the world models that predict the state change from ``(s_t, a_t)``
share (spaces, normalisation, training settings, archives)."""

from __future__ import annotations

import contextlib
from collections.abc import Mapping
from typing import Any, cast

import numpy as np
import pandas as pd
import torch as th
from gymnasium import spaces

from sb3_hiddenparam.common import (
    as_float_array,
    change_divisor,
    check_bool,
    check_float,
    check_int,
    check_sizes,
    check_spaces,
    space_from_dict,
    space_to_dict,
)
from sb3_hiddenparam.data.dataset import TrajectoryDataset
from sb3_hiddenparam.data.sources import as_trajectory_dataset
from sb3_hiddenparam.models.base import BaseEstimator, check_device
from sb3_hiddenparam.models.precision import check_precision, training_autocast

#: The world models' normalisation statistics (fitted attributes).
NORMALISATION = ("obs_mean_", "obs_std_", "delta_mean_", "delta_std_")


def check_trajectory_data(
    data: TrajectoryDataset, observation_space: spaces.Box, action_space: spaces.Space
) -> None:
    """
    Check that ``data`` fits a world model built for these spaces.

    :param data: the trajectories
    :param observation_space: the model's observation space
    :param action_space: the model's action space
    :raises TypeError: if ``data`` is not a :class:`TrajectoryDataset`
    :raises ValueError: if its observation size, action space or actions do not fit
    """
    if not isinstance(data, TrajectoryDataset):
        raise TypeError(f"data must be a TrajectoryDataset, got {type(data).__name__}")
    obs_dim = int(observation_space.shape[0])
    if data.obs_dim != obs_dim:
        raise ValueError(
            f"data has obs_dim {data.obs_dim}, but the model was built for "
            f"observation_space {observation_space} (obs_dim {obs_dim})"
        )
    if type(data.action_space) is not type(action_space) or (
        data.action_space.shape != action_space.shape
    ):
        raise ValueError(f"data has action_space {data.action_space}, the model {action_space}")
    if isinstance(action_space, spaces.Discrete):
        low, high = action_space.start, action_space.start + action_space.n
        if data.actions.min() < low or data.actions.max() >= high:
            raise ValueError(
                f"data has actions in [{data.actions.min()}, {data.actions.max()}], outside "
                f"[{low}, {high}) of the model's {action_space}"
            )


def fit_transition_normalisation(data: TrajectoryDataset) -> dict[str, np.ndarray]:
    """
    The normalisation of a world model: mean and standard deviation of the observations and
    of the state changes over the valid transitions. An observation entry that is constant
    gets ``obs_std_`` 1; an entry whose change is the same on every transition (a visible
    parameter, a goal: constant within each trajectory) gets ``delta_std_`` 0, so that the
    model predicts exactly that change for it (``delta_mean_``, 0 for a constant within a
    trajectory) instead of a drift its decoder never learned to avoid; the targets are divided
    by :func:`~sb3_hiddenparam.common.change_divisor` (1 for those entries).

    :param data: the training trajectories
    :return: ``NORMALISATION`` attribute name -> float32 array (obs_dim,)
    """
    mask = data.transition_mask
    obs = data.observations[:, :-1][mask].astype(np.float64)
    delta = (data.observations[:, 1:] - data.observations[:, :-1])[mask].astype(np.float64)

    def std(x: np.ndarray, constant: float) -> np.ndarray:
        s = x.std(axis=0)
        return np.where(s > 1e-8, s, constant)

    return {
        "obs_mean_": obs.mean(axis=0).astype(np.float32),
        "obs_std_": std(obs, 1.0).astype(np.float32),
        "delta_mean_": delta.mean(axis=0).astype(np.float32),
        "delta_std_": std(delta, 0.0).astype(np.float32),
    }


def transition_tensors(
    data: TrajectoryDataset,
    normalisation: dict[str, np.ndarray],
    action_encoder: th.nn.Module,
    device: th.device,
) -> dict[str, th.Tensor]:
    """
    The normalised sequences a world model trains on and reads.

    :param data: the trajectories
    :param normalisation: :func:`fit_transition_normalisation`'s statistics
    :param action_encoder: the model's action encoding
    :param device: where to put the tensors
    :return: ``obs`` (N, T, obs_dim) (the first T observations), ``act`` (N, T, act_dim),
        ``delta`` (N, T, obs_dim) normalised state changes, ``lengths`` (N,)
    """
    obs = th.as_tensor(data.observations, device=device)
    delta = obs[:, 1:] - obs[:, :-1]

    def stat(name: str) -> th.Tensor:
        return th.as_tensor(normalisation[name], device=device)

    with th.no_grad():
        act = action_encoder(th.as_tensor(data.actions, device=device))
    return {
        "obs": (obs[:, :-1] - stat("obs_mean_")) / stat("obs_std_"),
        "act": act,
        "delta": (delta - stat("delta_mean_"))
        / th.as_tensor(change_divisor(normalisation["delta_std_"]), device=device),
        "lengths": th.as_tensor(data.lengths, device=device),
    }


class TransitionModel(BaseEstimator):
    """
    The base of the world models that predict the normalised state change from ``(s_t, a_t)``
    (:class:`~sb3_hiddenparam.models.RecurrentWorldModel` and the stateless
    :class:`~sb3_hiddenparam.models.MLPWorldModel`): the spaces (given, or taken from the
    data at ``fit``, as scikit-learn infers ``n_features_in_``), the training settings both
    share, the fitted normalisation (``NORMALISATION`` attributes) and its archive entries,
    and the checks and encoding of a batch of observations and actions. A subclass sets a
    ``network`` with an ``action_encoder``.
    """

    _fitted_attribute = "obs_mean_"
    _unsaved_params = ("observation_space", "action_space", "device", "progress_bar")
    observation_space: spaces.Box
    action_space: spaces.Space
    obs_dim: int
    obs_mean_: np.ndarray | None
    obs_std_: np.ndarray | None
    delta_mean_: np.ndarray | None
    delta_std_: np.ndarray | None
    data_metadata_: dict[str, Any] | None

    def _init_transition(self, arguments: Mapping[str, Any]) -> None:
        """
        Check and keep the constructor arguments every transition model takes (the spaces and
        the training settings), from the subclass constructor's ``arguments`` (its
        ``locals()``); clear the fitted state.
        """
        observation_space, action_space = arguments["observation_space"], arguments["action_space"]
        check_spaces(observation_space, action_space)
        self._arguments: dict[str, Any] = {
            "observation_space": observation_space,
            "action_space": action_space,
        }
        self.observation_space = cast(spaces.Box, observation_space)
        self.action_space = cast(spaces.Space, action_space)
        self.decoder_sizes = check_sizes(
            arguments["decoder_sizes"], "decoder_sizes", allow_empty=False
        )
        self.learning_rate = check_float(
            arguments["learning_rate"], "learning_rate", low=0.0, low_open=True
        )
        self.batch_size = check_int(arguments["batch_size"], "batch_size", low=1)
        self.n_epochs = check_int(arguments["n_epochs"], "n_epochs", low=0)
        self.validation_fraction = check_float(
            arguments["validation_fraction"],
            "validation_fraction",
            low=0.0,
            high=1.0,
            high_open=True,
        )
        self.max_grad_norm = check_float(
            arguments["max_grad_norm"], "max_grad_norm", low=0.0, low_open=True
        )
        self.device = check_device(arguments["device"])
        self.precision = check_precision(arguments["precision"])
        self.seed = check_int(arguments["seed"], "seed", low=0)
        self.progress_bar = check_bool(arguments["progress_bar"], "progress_bar")
        self.obs_mean_ = None
        self.obs_std_ = None
        self.delta_mean_ = None
        self.delta_std_ = None
        self.history_: pd.DataFrame | None = None
        #: what the training data's metadata said about its collection (``data.DATA_FACTS``),
        #: and its ``digest`` (:meth:`TrajectoryDataset.digest`)
        self.data_metadata_ = None
        self._progress_position: int | None = None  # tqdm row when fitted beside other models

    def _training_precision(self) -> contextlib.AbstractContextManager:
        """The context of a training forward pass (bfloat16 autocast, or nothing)."""
        return training_autocast(self.precision, self.device)

    def _build_when_ready(self) -> None:
        """Build the network now if both spaces are known (else ``fit`` builds it)."""
        if self.observation_space is not None and self.action_space is not None:
            self.obs_dim = int(self.observation_space.shape[0])
            self._init_network()

    def _training_data(
        self, data: Any, caller: str, buffer_options: Mapping[str, Any]
    ) -> TrajectoryDataset:
        """
        What ``fit`` trains on (a dataset, or an SB3 buffer or algorithm read as a dataset),
        checked against the spaces; a space the constructor was not given is the data's, and
        the network is built for it (from the seeded initial weights).
        """
        given_obs = self._arguments["observation_space"]
        data = as_trajectory_dataset(data, given_obs, caller, **buffer_options)
        if given_obs is None or self._arguments["action_space"] is None:
            given_act = self._arguments["action_space"]
            self.observation_space = data.observation_space if given_obs is None else given_obs
            self.action_space = data.action_space if given_act is None else given_act
            self._build_when_ready()
        self._check_data(data)
        return data

    def _check_data(self, data: TrajectoryDataset) -> None:
        check_trajectory_data(data, self.observation_space, self.action_space)

    def _validation_split(
        self, data: TrajectoryDataset, seed: int
    ) -> tuple[TrajectoryDataset, TrajectoryDataset | None]:
        """The training trajectories and the held-out share (``None`` without one)."""
        if self.validation_fraction > 0 and len(data) >= 10:
            return data.split(self.validation_fraction, seed=seed)
        return data, None

    def _normalisation(self) -> dict[str, np.ndarray]:
        """The fitted normalisation statistics by attribute name (``NORMALISATION``)."""
        stats = {name: getattr(self, name) for name in NORMALISATION}
        assert all(value is not None for value in stats.values())
        return stats

    def _fit_normalisation(self, data: TrajectoryDataset) -> None:
        for name, value in fit_transition_normalisation(data).items():
            setattr(self, name, value)

    def _tensors(self, data: TrajectoryDataset) -> dict[str, th.Tensor]:
        """Normalised sequences of ``data`` on the model's device."""
        return transition_tensors(
            data, self._normalisation(), cast(Any, self.network).action_encoder, self.device
        )

    def _normalisation_arrays(self) -> dict[str, np.ndarray]:
        """The fitted normalisation, named ``normalisation.<attribute>`` (archives, checkpoints)."""
        return {f"normalisation.{name}": getattr(self, name) for name in NORMALISATION}

    def _load_normalisation(self, arrays: Mapping[str, np.ndarray]) -> None:
        """Set the normalisation from :meth:`_normalisation_arrays`' entries, checking shapes."""
        for name in NORMALISATION:
            value = arrays[f"normalisation.{name}"]
            if value.shape != (self.obs_dim,):
                raise ValueError(f"normalisation {name} has shape {value.shape}")
            setattr(self, name, value)

    # ------------------------------------------------------------------ archives
    def _archive_arrays(self) -> dict[str, np.ndarray]:
        return self._normalisation_arrays()

    def _archive_metadata(self) -> dict[str, Any]:
        return {
            "observation_space": space_to_dict(self.observation_space),
            "action_space": space_to_dict(self.action_space),
            "data_metadata": self.data_metadata_,
        }

    @classmethod
    def _archive_inputs(
        cls, metadata: Mapping[str, Any], inputs: Mapping[str, Any]
    ) -> dict[str, Any]:
        return {
            "observation_space": space_from_dict(metadata["observation_space"]),
            "action_space": space_from_dict(metadata["action_space"]),
            **inputs,
        }

    def _restore(self, arrays: Mapping[str, np.ndarray], metadata: Mapping[str, Any]) -> None:
        super()._restore(arrays, metadata)
        self._load_normalisation(arrays)
        self.data_metadata_ = metadata.get("data_metadata")

    # ------------------------------------------------------------------ inputs
    def _check_actions(self, actions: Any, lead: tuple[int, ...]) -> np.ndarray:
        """
        Validate the actions of a batch whose observations have leading shape ``lead``:
        whole numbers in range for a Discrete space, ``(*lead, act_dim)`` floats for a Box.

        :return: the actions
        """
        if isinstance(self.action_space, spaces.Discrete):
            act = np.asarray(actions)
            whole = act.dtype.kind in "iub" or (
                act.dtype.kind == "f" and bool(np.all(act == np.round(act)))
            )
            if not whole:
                raise ValueError(f"actions must be whole numbers for {self.action_space}")
            if act.shape != lead:
                raise ValueError(f"actions must have shape {lead} (Discrete), got {act.shape}")
            low, high = self.action_space.start, self.action_space.start + self.action_space.n
            if act.size and (act.min() < low or act.max() >= high):
                raise ValueError(f"actions must lie in [{low}, {high}) for {self.action_space}")
        else:
            act = as_float_array(
                actions, "actions", last_dim=cast(spaces.Box, self.action_space).shape[0]
            )
            if act.shape[:-1] != lead:
                raise ValueError(
                    f"actions must have shape {(*lead, act.shape[-1])}, got {act.shape}"
                )
        return act

    def _encode_transition_inputs(
        self, obs: np.ndarray, act: np.ndarray
    ) -> tuple[th.Tensor, th.Tensor]:
        """Normalised observations and encoded actions (checked inputs) on the device."""
        stats = self._normalisation()
        dev = self.device
        obs_t = (th.as_tensor(obs, device=dev) - th.as_tensor(stats["obs_mean_"], device=dev)) / (
            th.as_tensor(stats["obs_std_"], device=dev)
        )
        act_t = cast(Any, self.network).action_encoder(th.as_tensor(act, device=dev))
        return obs_t, act_t

    def _check_action_sequence(self, actions: Any, lead: tuple[int, ...]) -> np.ndarray:
        """
        Validate the action sequences of :meth:`imagine`: shape ``(*lead, T)`` (Discrete) or
        ``(*lead, T, act_dim)`` (Box), every action in the action space.

        :return: int64 (Discrete) or float32 (Box) actions
        """
        space = self.action_space
        if isinstance(space, spaces.Discrete):
            act = np.asarray(actions)
            if act.ndim != len(lead) + 1 or act.shape[:-1] != lead:
                raise ValueError(
                    f"actions must have shape {(*lead, 'T')} (one Discrete action per step, "
                    f"leading shape as initial_observations), got shape {act.shape}"
                )
            whole = act.dtype.kind in "iub" or (
                act.dtype.kind == "f" and bool(np.all(act == np.round(act)))
            )
            if not whole:
                raise ValueError(f"actions must be whole numbers for {space}")
            low, high = int(space.start), int(space.start + space.n)
            if act.size and (act.min() < low or act.max() >= high):
                raise ValueError(
                    f"actions must lie in [{low}, {high}) for {space}, got values in "
                    f"[{act.min()}, {act.max()}]"
                )
            return act.astype(np.int64)
        box = cast(spaces.Box, space)
        act_dim = box.shape[0]
        act = as_float_array(actions, "actions")
        if act.ndim != len(lead) + 2 or act.shape[: len(lead)] != lead or act.shape[-1] != act_dim:
            raise ValueError(
                f"actions must have shape {(*lead, 'T', act_dim)} (one action of {box} per "
                f"step, leading shape as initial_observations), got shape {act.shape}"
            )
        outside = (act < box.low) | (act > box.high)
        if outside.any():
            index = tuple(int(i) for i in np.argwhere(outside)[0])
            raise ValueError(
                f"actions must lie in the action space {box}; actions{list(index)} = "
                f"{float(act[index])!r}"
            )
        return act
