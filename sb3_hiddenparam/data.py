"""TrajectoryDataset: fixed-horizon trajectories with per-trajectory hidden parameters."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any, cast

import numpy as np
import pandas as pd
from gymnasium import spaces

from sb3_hiddenparam.common import (
    check_finite,
    check_float,
    check_int,
    check_spaces,
    space_from_dict,
    space_to_dict,
)
from sb3_hiddenparam.io import arrays_digest, load_archive, save_archive
from sb3_hiddenparam.type_aliases import PathLike

_ARCHIVE_KIND = "TrajectoryDataset"


class TrajectoryDataset:
    """
    A set of ``N`` trajectories padded to a common horizon ``T``.

    Trajectory ``i`` holds ``lengths[i]`` valid transitions: observations ``[i, :lengths[i] + 1]``
    and actions ``[i, :lengths[i]]``. Entries past the length are padding (the last observation
    repeated, actions zero, or ``start`` for a ``Discrete`` space) and are ignored by the models.

    :param observations: array (N, T+1, obs_dim)
    :param actions: array (N, T) of integers for a ``Discrete`` action space, or (N, T, act_dim)
    :param hidden_params: one row per trajectory, one column per hidden parameter (a DataFrame
        or a mapping name -> sequence of N values); may have no columns for unlabelled data
    :param lengths: valid transitions per trajectory, each in [1, T] (default: all T)
    :param observation_space: the observation space (default: an unbounded Box)
    :param action_space: the action space (default: ``Discrete(max + 1)`` for integer actions,
        an unbounded Box otherwise)
    :param metadata: JSON-serialisable facts about the data (env id, prior, seed, policy, ...)
    """

    def __init__(
        self,
        observations: np.ndarray,
        actions: np.ndarray,
        hidden_params: pd.DataFrame | Mapping[str, Any] | None = None,
        lengths: np.ndarray | None = None,
        *,
        observation_space: spaces.Box | None = None,
        action_space: spaces.Space | None = None,
        metadata: dict[str, Any] | None = None,
    ) -> None:
        observations = np.asarray(observations)
        if observations.dtype.kind not in "fiu":
            raise TypeError(f"observations must be numeric, got dtype {observations.dtype}")
        if observations.ndim != 3:
            raise ValueError(
                f"observations must have shape (N, T+1, obs_dim), got shape {observations.shape}"
            )
        n, t_plus_1, obs_dim = observations.shape
        if n == 0:
            raise ValueError("the dataset is empty: observations has 0 trajectories (N == 0)")
        if t_plus_1 < 2:
            raise ValueError(
                f"observations must hold at least one transition (T+1 >= 2), got shape "
                f"{observations.shape}"
            )
        horizon = t_plus_1 - 1
        observations = observations.astype(np.float32, copy=False)
        check_finite(observations, "observations")

        actions = np.asarray(actions)
        if actions.dtype.kind not in "fiub":
            raise TypeError(f"actions must be numeric, got dtype {actions.dtype}")
        if actions.ndim not in (2, 3) or actions.shape[:2] != (n, horizon):
            raise ValueError(
                f"actions must have shape ({n}, {horizon}) or ({n}, {horizon}, act_dim) to match "
                f"observations {observations.shape}, got shape {actions.shape}"
            )
        if action_space is None:
            if actions.ndim == 2 and actions.dtype.kind in "iub":
                action_space = spaces.Discrete(int(actions.max()) + 1)
            else:
                act_dim = actions.shape[2] if actions.ndim == 3 else 1
                action_space = spaces.Box(-np.inf, np.inf, (act_dim,), np.float32)
        if observation_space is None:
            observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        check_spaces(observation_space, action_space)
        if observation_space.shape != (obs_dim,):
            raise ValueError(
                f"observation_space has shape {observation_space.shape} but observations have "
                f"obs_dim {obs_dim}"
            )
        if isinstance(action_space, spaces.Discrete):
            if actions.ndim == 3:
                if actions.shape[2] != 1:
                    raise ValueError(
                        f"actions for a Discrete space must have shape ({n}, {horizon}), got "
                        f"{actions.shape}"
                    )
                actions = actions[..., 0]
            if actions.dtype.kind == "f" and not np.all(actions == np.round(actions)):
                raise ValueError("actions for a Discrete space must be whole numbers")
            actions = actions.astype(np.int64)
            low, high = int(action_space.start), int(action_space.start + action_space.n)
            if actions.min() < low or actions.max() >= high:
                raise ValueError(
                    f"actions must lie in [{low}, {high}) for {action_space}, got values in "
                    f"[{actions.min()}, {actions.max()}]"
                )
        else:
            act_dim = cast(spaces.Box, action_space).shape[0]
            if actions.ndim == 2 and act_dim == 1:
                actions = actions[..., None]
            if actions.ndim != 3 or actions.shape[2] != act_dim:
                raise ValueError(
                    f"actions must have shape ({n}, {horizon}, {act_dim}) for {action_space}, "
                    f"got shape {actions.shape}"
                )
            actions = actions.astype(np.float32)
            check_finite(actions, "actions")

        if lengths is None:
            lengths = np.full(n, horizon, dtype=np.int64)
        lengths = np.asarray(lengths)
        if lengths.shape != (n,) or lengths.dtype.kind not in "iu":
            raise ValueError(
                f"lengths must be an integer array of shape ({n},), got {lengths.dtype} array of "
                f"shape {lengths.shape}"
            )
        if lengths.min() < 1 or lengths.max() > horizon:
            raise ValueError(
                f"lengths must lie in [1, {horizon}] (T = {horizon}), got values in "
                f"[{lengths.min()}, {lengths.max()}]"
            )

        if hidden_params is None:
            hidden_params = pd.DataFrame(index=pd.RangeIndex(n))
        hidden_frame: pd.DataFrame = pd.DataFrame(hidden_params).reset_index(drop=True)
        if len(hidden_frame) != n:
            raise ValueError(
                f"hidden_params must have one row per trajectory ({n}), got {len(hidden_frame)}"
            )
        for column in hidden_frame.columns:
            values = pd.to_numeric(hidden_frame[column], errors="coerce").to_numpy(np.float64)
            if not np.all(np.isfinite(values)):
                raise ValueError(f"hidden_params[{column!r}] must be finite numbers")
            hidden_frame[column] = values

        self.observations: np.ndarray = observations
        self.actions: np.ndarray = actions
        self.lengths: np.ndarray = lengths.astype(np.int64)
        self.hidden_params: pd.DataFrame = hidden_frame
        self.observation_space: spaces.Box = observation_space
        self.action_space: spaces.Space = action_space
        if metadata is not None and not isinstance(metadata, Mapping):
            raise TypeError(
                f"metadata must be a dict of JSON-serialisable facts, got {type(metadata).__name__}"
            )
        metadata = dict(metadata or {})
        try:
            json.dumps(metadata, allow_nan=False)
        except (TypeError, ValueError) as error:
            raise type(error)(
                f"metadata must be JSON-serialisable with finite numbers (it is saved as JSON): "
                f"{error}"
            ) from error
        self.metadata: dict[str, Any] = metadata

    # ------------------------------------------------------------------ basic facts
    def __len__(self) -> int:
        return self.observations.shape[0]

    @property
    def n_trajectories(self) -> int:
        """Number of trajectories N."""
        return len(self)

    @property
    def horizon(self) -> int:
        """Padded number of transitions T."""
        return self.actions.shape[1]

    @property
    def obs_dim(self) -> int:
        """Size of one observation."""
        return self.observations.shape[2]

    @property
    def transition_mask(self) -> np.ndarray:
        """Boolean array (N, T): True where transition t of a trajectory is valid."""
        return np.arange(self.horizon)[None, :] < self.lengths[:, None]

    def digest(self) -> str:
        """
        SHA-256 of the trajectories (observations, actions, lengths; not the labels or the
        metadata): identifies the data a model was fitted on, e.g. in training checkpoints.

        :return: the hex digest
        """
        arrays = {"observations": self.observations, "actions": self.actions}
        return arrays_digest({**arrays, "lengths": self.lengths}, "TrajectoryDataset|")

    def __repr__(self) -> str:
        params = ", ".join(self.hidden_params.columns) or "none"
        return (
            f"TrajectoryDataset(n_trajectories={len(self)}, horizon={self.horizon}, "
            f"obs_dim={self.obs_dim}, action_space={self.action_space}, hidden_params=[{params}])"
        )

    def __getitem__(self, index: Any) -> TrajectoryDataset:
        """A subset of trajectories (slice, integer array or boolean mask)."""
        if isinstance(index, (int, np.integer)):
            index = [int(index)]
        rows = np.arange(len(self))[index]
        return TrajectoryDataset(
            self.observations[rows],
            self.actions[rows],
            self.hidden_params.iloc[rows],
            self.lengths[rows],
            observation_space=self.observation_space,
            action_space=self.action_space,
            metadata=self.metadata,
        )

    def split(self, fraction: float, seed: int = 0) -> tuple[TrajectoryDataset, TrajectoryDataset]:
        """
        Split the trajectories at random into two datasets.

        :param fraction: share of trajectories in the second part, in (0, 1)
        :param seed: seed of the shuffle
        :return: ``(first, second)``
        """
        fraction = check_float(
            fraction, "fraction", low=0.0, high=1.0, low_open=True, high_open=True
        )
        seed = check_int(seed, "seed", low=0)
        order = np.random.default_rng(seed).permutation(len(self))
        n_second = max(1, round(fraction * len(self)))
        if n_second >= len(self):
            raise ValueError(f"cannot split {len(self)} trajectories with fraction {fraction}")
        return self[np.sort(order[n_second:])], self[np.sort(order[:n_second])]

    # ------------------------------------------------------------------ files
    def save(self, path: PathLike) -> None:
        """
        Save to one safetensors file (arrays) with JSON metadata; atomic, no pickle.

        :param path: destination file, e.g. ``"data.safetensors"``
        """
        arrays = {
            "observations": self.observations,
            "actions": self.actions,
            "lengths": self.lengths,
        }
        columns = [str(c) for c in self.hidden_params.columns]
        for i, column in enumerate(self.hidden_params.columns):
            arrays[f"hidden_params/{i}"] = self.hidden_params[column].to_numpy(np.float64)
        meta = {
            "hidden_param_columns": columns,
            "observation_space": space_to_dict(self.observation_space),
            "action_space": space_to_dict(self.action_space),
            "metadata": self.metadata,
        }
        save_archive(path, _ARCHIVE_KIND, arrays, meta)

    @classmethod
    def load(cls, path: PathLike) -> TrajectoryDataset:
        """
        Load a dataset written by :meth:`save` (validated like a new one).

        :param path: the file
        :return: the dataset
        """
        arrays, meta = load_archive(path, _ARCHIVE_KIND)
        try:
            columns = meta["hidden_param_columns"]
            hidden = {name: arrays[f"hidden_params/{i}"] for i, name in enumerate(columns)}
            return cls(
                arrays["observations"],
                arrays["actions"],
                pd.DataFrame(hidden, index=pd.RangeIndex(arrays["observations"].shape[0])),
                arrays["lengths"],
                observation_space=cast(spaces.Box, space_from_dict(meta["observation_space"])),
                action_space=space_from_dict(meta["action_space"]),
                metadata=meta.get("metadata", {}),
            )
        except KeyError as error:
            raise ValueError(
                f"{path} is missing the field {error} of a TrajectoryDataset"
            ) from error
        except TypeError as error:
            raise ValueError(f"{path} does not hold a valid TrajectoryDataset: {error}") from error

    # ------------------------------------------------------------------ SB3
    @classmethod
    def from_replay_buffer(
        cls,
        buffer: Any,
        *,
        horizon: int | None = None,
        min_length: int = 1,
        metadata: dict[str, Any] | None = None,
    ) -> TrajectoryDataset:
        """
        Turn an SB3 ``ReplayBuffer`` into trajectories, split at episode ends (``dones``, which
        include time-outs) for each of its parallel envs, in the order they were added.

        :param buffer: a ``stable_baselines3.common.buffers.ReplayBuffer``
        :param horizon: cut longer episodes into consecutive pieces of this many transitions
            (default: the longest episode)
        :param min_length: drop pieces with fewer transitions
        :param metadata: extra metadata
        :return: the dataset (no hidden-parameter labels: the buffer has none)
        """
        if horizon is not None:
            horizon = check_int(horizon, "horizon", low=1)
        min_length = check_int(min_length, "min_length", low=1)
        for field in ("observations", "actions", "dones", "pos", "full", "buffer_size"):
            if not hasattr(buffer, field):
                raise TypeError(
                    f"buffer must be an SB3 ReplayBuffer (missing {field!r}), got "
                    f"{type(buffer).__name__}"
                )
        if isinstance(buffer.observations, dict):
            raise TypeError("DictReplayBuffer is not supported: flatten the observations first")
        size = buffer.buffer_size if buffer.full else buffer.pos
        order = (
            (np.arange(size) + buffer.pos) % buffer.buffer_size if buffer.full else np.arange(size)
        )
        optimized = bool(getattr(buffer, "optimize_memory_usage", False))
        if optimized and buffer.full:
            # slot ``pos`` holds the newest next observation, not its own (SB3 never samples it)
            order, size = order[1:], size - 1
        if size <= 0:
            raise ValueError("the replay buffer is empty: it holds 0 transitions")
        pieces_obs: list[np.ndarray] = []
        pieces_act: list[np.ndarray] = []
        for env_index in range(buffer.n_envs):
            obs = buffer.observations[order, env_index].reshape(size, -1)
            act = buffer.actions[order, env_index].reshape(size, -1)
            if optimized:
                nxt = buffer.observations[(order + 1) % buffer.buffer_size, env_index]
                nxt = nxt.reshape(size, -1)
            else:
                nxt = buffer.next_observations[order, env_index].reshape(size, -1)
            dones = buffer.dones[order, env_index].astype(bool)
            ends = np.flatnonzero(dones)
            starts = np.concatenate([[0], ends + 1])
            stops = np.concatenate([ends + 1, [size]])
            for start, stop in zip(starts, stops, strict=True):
                if optimized and stop - 1 in ends:
                    # the final observation of an episode is overwritten by the next reset
                    stop -= 1
                step = horizon or (stop - start)
                for piece in range(start, stop, max(step, 1)):
                    end = min(piece + step, stop)
                    if end - piece < min_length:
                        continue
                    pieces_obs.append(np.concatenate([obs[piece:end], nxt[end - 1 : end]]))
                    pieces_act.append(act[piece:end])
        if not pieces_obs:
            raise ValueError(
                f"the replay buffer holds no episode piece with at least {min_length} transitions"
            )
        lengths = np.array([len(a) for a in pieces_act], dtype=np.int64)
        t = int(horizon or lengths.max())
        n, obs_dim, act_dim = len(pieces_obs), pieces_obs[0].shape[1], pieces_act[0].shape[1]
        observations = np.empty((n, t + 1, obs_dim), dtype=np.float32)
        action_space = buffer.action_space
        pad = action_space.start if isinstance(action_space, spaces.Discrete) else 0
        actions = np.full((n, t, act_dim), pad, dtype=buffer.actions.dtype)
        for i, (o, a) in enumerate(zip(pieces_obs, pieces_act, strict=True)):
            observations[i, : len(o)] = o
            observations[i, len(o) :] = o[-1]
            actions[i, : len(a)] = a
        if isinstance(action_space, spaces.Discrete):
            actions = actions[..., 0]
        return cls(
            observations,
            actions,
            None,
            lengths,
            observation_space=buffer.observation_space,
            action_space=action_space,
            metadata={"source": "replay_buffer", **(metadata or {})},
        )
