"""TrajectoryDataset: fixed-horizon trajectories with per-trajectory hidden parameters."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, cast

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
from sb3_hiddenparam.data.periodic import check_periods
from sb3_hiddenparam.io import arrays_digest, load_archive, save_archive
from sb3_hiddenparam.type_aliases import PathLike

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.buffers import ReplayBuffer, RolloutBuffer
    from stable_baselines3.common.vec_env import VecNormalize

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
    :param observation_names: one short name per observation entry, all different (e.g.
        ``("position", "velocity")``; ``collect_trajectories`` takes those the env declares
        in ``metadata["observation_names"]``, see ``gym_hp_envs.observation_names``); default
        ``("x0", ..., f"x{obs_dim - 1}")``. Saved and loaded with the dataset, kept by indexing
        and :meth:`split`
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
        observation_names: Sequence[str] | None = None,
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
        #: One name per observation entry (``x0``, ``x1``, ... unless given).
        self.observation_names: tuple[str, ...] = check_observation_names(
            observation_names, obs_dim
        )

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
    def observation_periods(self) -> np.ndarray:
        """
        The period of each observation entry, float64 ``(obs_dim,)``, ``0`` where it does not
        wrap around: ``metadata["observation_periods"]`` (what the env declares, recorded by
        :func:`~sb3_hiddenparam.data.collect_trajectories`; see
        ``gym_hp_envs.observation_periods``), all ``0`` if the metadata has none.

        :raises ValueError: if the metadata's periods are not ``obs_dim`` numbers ``>= 0``
        """
        value = self.metadata.get("observation_periods")
        if value is None:
            return np.zeros(self.obs_dim)
        return check_periods(value, self.obs_dim, 'metadata["observation_periods"]')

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
            observation_names=self.observation_names,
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

    @classmethod
    def concatenate(
        cls, parts: Sequence[TrajectoryDataset], *, metadata: dict[str, Any] | None = None
    ) -> TrajectoryDataset:
        """
        One dataset of the trajectories of ``parts``, in order (the first part's first).

        :param parts: datasets with the same horizon, spaces, observation names and hidden
            parameters
        :param metadata: the result's metadata (default: the first part's)
        :return: the dataset
        :raises ValueError: naming the first field in which a part differs from the first
        """
        if not parts:
            raise ValueError("parts must hold at least one TrajectoryDataset, got none")
        first = parts[0]
        for i, part in enumerate(parts[1:], start=1):
            for name, mine, theirs in (
                ("horizon", part.horizon, first.horizon),
                ("observation_space", part.observation_space, first.observation_space),
                ("action_space", part.action_space, first.action_space),
                ("observation_names", part.observation_names, first.observation_names),
                ("hidden_params columns", list(part.hidden_params), list(first.hidden_params)),
            ):
                if mine != theirs:
                    raise ValueError(f"parts[{i}] has {name} {mine}, parts[0] {theirs}")
        return cls(
            np.concatenate([part.observations for part in parts]),
            np.concatenate([part.actions for part in parts]),
            pd.concat([part.hidden_params for part in parts], ignore_index=True),
            np.concatenate([part.lengths for part in parts]),
            observation_space=first.observation_space,
            action_space=first.action_space,
            metadata=first.metadata if metadata is None else metadata,
            observation_names=first.observation_names,
        )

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
            "observation_names": list(self.observation_names),
        }
        save_archive(path, _ARCHIVE_KIND, arrays, meta)

    @classmethod
    def load(cls, path: PathLike) -> TrajectoryDataset:
        """
        Load a dataset written by :meth:`save` (validated like a new one). A file saved before
        datasets had ``observation_names`` gets the default names.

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
                observation_names=meta.get("observation_names"),
            )
        except KeyError as error:
            raise ValueError(
                f"{path} is missing the field {error} of a TrajectoryDataset"
            ) from error
        except TypeError as error:
            raise ValueError(f"{path} does not hold a valid TrajectoryDataset: {error}") from error

    # ------------------------------------------------------------------ SB3
    @classmethod
    def from_buffer(
        cls,
        buffer: ReplayBuffer | RolloutBuffer | BaseAlgorithm,
        *,
        vec_normalize: VecNormalize | None = None,
        normalized: bool | None = None,
        observation_key: str | None = None,
        observation_space: spaces.Box | None = None,
        strip_features: bool = False,
        scaled_actions: bool | None = None,
        horizon: int | None = None,
        min_length: int = 1,
        complete_episodes: bool = False,
        metadata: dict[str, Any] | None = None,
        observation_names: Sequence[str] | None = None,
    ) -> TrajectoryDataset:
        """
        Turn an SB3 buffer, or the buffer of an SB3 algorithm, into trajectories of raw
        observations and the actions the env received (``fit`` calls this for a buffer).

        Each env column of the buffer is split at episode ends (terminations and time-outs), in
        the order the transitions were added. A ``RolloutBuffer`` keeps no next observation:
        a transition's is the next row of its column within the episode (``episode_starts``),
        so the last row of each column, and the last transition of an episode that ended (the
        buffer has no terminal observation), are dropped. A replay buffer with
        ``optimize_memory_usage`` loses the last observation of each episode too.

        What the buffer holds, for an algorithm, is known: an off-policy algorithm (SAC, TD3,
        DQN) stores raw observations even under a ``VecNormalize`` (``get_original_obs``) and
        Box actions scaled to [-1, 1]; an on-policy one (PPO, A2C) stores the observations the
        policy saw (normalised under a ``VecNormalize`` with ``norm_obs``: they are
        un-normalised with ``model.get_vec_normalize_env()``) and Box actions before clipping
        (they are clipped, as the env got them). For a bare buffer, say what it holds where it
        is ambiguous: a ``RolloutBuffer`` needs ``vec_normalize`` or ``normalized=False``; a
        replay buffer with bounded Box actions other than [-1, 1] needs ``scaled_actions``.

        Buffers filled through ``HiddenParamVecEnv`` carry the features: with Dict observations
        the ``"observation"`` key is used (or ``observation_key``); with flat ones, pass
        ``strip_features=True`` and the env's ``observation_space`` to keep the first entries.

        Example::

            data = TrajectoryDataset.from_buffer(sac)  # the algorithm: its replay buffer
            data = TrajectoryDataset.from_buffer(
                ppo.rollout_buffer, vec_normalize=ppo.get_vec_normalize_env()
            )
            data = TrajectoryDataset.from_buffer(
                sac.replay_buffer, scaled_actions=True, horizon=50,
                observation_space=env.observation_space, strip_features=True,
            )

        :param buffer: an SB3 ``ReplayBuffer``, ``DictReplayBuffer``, ``RolloutBuffer`` or
            ``DictRolloutBuffer``, or an SB3 algorithm (its ``replay_buffer`` or
            ``rollout_buffer``)
        :param vec_normalize: the ``VecNormalize`` that normalised the buffer's observations;
            they are un-normalised with it (``unnormalize_obs``). Not with an algorithm. A
            warning says when its statistics were updating (``training=True``: the result is
            approximate) or it clipped observations (``clip_obs``: their values are lost)
        :param normalized: whether the buffer holds normalised observations (default: known for
            an algorithm and a replay buffer, which hold raw ones unless ``vec_normalize`` is
            given; a ``RolloutBuffer`` needs it or ``vec_normalize``)
        :param observation_key: the key of the env's observations in Dict observations
            (default ``"observation"``, as ``HiddenParamVecEnv`` names it)
        :param observation_space: the env's observation space: the observations must have its
            size (default: the buffer's, or its ``observation_key`` entry)
        :param strip_features: keep the first ``observation_space.shape[0]`` entries of longer
            flat observations (the features that ``HiddenParamVecEnv`` appends after them)
        :param scaled_actions: whether Box actions are stored scaled to [-1, 1] (as SB3's
            off-policy algorithms do, and on-policy ones with ``squash_output``); they are
            mapped back to the action space (default: known for an algorithm; ``False`` for a
            ``RolloutBuffer``; a replay buffer with bounded actions other than [-1, 1] needs it)
        :param horizon: cut longer episodes into consecutive pieces of this many transitions
            (default: the longest episode)
        :param min_length: drop pieces with fewer transitions
        :param complete_episodes: keep only episodes seen from their reset to their end (a
            buffer that has not wrapped starts after a reset; a rollout buffer says so in
            ``episode_starts``); it is an error if there is none
        :param metadata: extra metadata (the dataset's also says ``source`` and, for an
            algorithm, ``algorithm``)
        :param observation_names: one name per entry of the dataset's observations (default:
            for an algorithm, the names that its env's first sub-env declares, when they have
            the dataset's size, as ``gym_hp_envs.observation_names`` reads them; else ``x0``,
            ``x1``, ...)
        :return: the dataset (no hidden-parameter labels: the buffer has none)
        """
        from sb3_hiddenparam.data.buffers import dataset_from_buffer

        return dataset_from_buffer(
            cls,
            buffer,
            vec_normalize=vec_normalize,
            normalized=normalized,
            observation_key=observation_key,
            observation_space=observation_space,
            strip_features=strip_features,
            scaled_actions=scaled_actions,
            horizon=horizon,
            min_length=min_length,
            complete_episodes=complete_episodes,
            metadata=metadata,
            observation_names=observation_names,
        )

    @classmethod
    def from_replay_buffer(cls, buffer: Any, **options: Any) -> TrajectoryDataset:
        """
        :meth:`from_buffer` for a replay buffer (the name of 0.1, kept as an alias).

        :param buffer: an SB3 ``ReplayBuffer`` or ``DictReplayBuffer``
        :param options: the options of :meth:`from_buffer`
        :return: the dataset
        """
        for field in ("observations", "actions", "dones"):
            if not hasattr(buffer, field):
                raise TypeError(
                    f"buffer must be an SB3 ReplayBuffer (missing {field!r}), got "
                    f"{type(buffer).__name__}"
                )
        return cls.from_buffer(buffer, **options)


def check_observation_names(names: Sequence[str] | None, obs_dim: int) -> tuple[str, ...]:
    """
    Check the names of a dataset's observation entries.

    :param names: one name per entry, or ``None`` for the default ``x0``, ``x1``, ...
    :param obs_dim: the number of entries
    :return: the names, as a tuple
    :raises TypeError: if ``names`` is not a sequence (a string is not one)
    :raises ValueError: if there are not ``obs_dim`` of them, or they are not different,
        non-empty strings
    """
    if names is None:
        return tuple(f"x{i}" for i in range(obs_dim))
    if isinstance(names, (str, bytes, Mapping)) or not isinstance(names, (Sequence, np.ndarray)):
        raise TypeError(
            f"observation_names must be a sequence of strings, one per observation entry, got "
            f"{type(names).__name__}"
        )
    names = tuple(names)
    if len(names) != obs_dim:
        raise ValueError(
            f"observation_names must have one name per observation entry: expected {obs_dim} "
            f"(obs_dim), got {len(names)}"
        )
    for i, name in enumerate(names):
        if not isinstance(name, str) or not name.strip():
            raise ValueError(
                f"observation_names must be non-empty strings, got {name!r} at index {i}"
            )
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise ValueError(f"observation_names must be different, got {repeated[0]!r} more than once")
    return tuple(str(name) for name in names)


#: The entries of a dataset's ``metadata`` that a fitted model keeps (``data_metadata_``).
DATA_FACTS = ("env_id", "env_kwargs", "policy", "hold_probability", "seed", "horizon", "source")


def collection_facts(metadata: dict[str, Any]) -> dict[str, Any]:
    """The ``DATA_FACTS`` entries of a dataset's metadata that JSON can hold."""
    facts = {}
    for name in DATA_FACTS:
        if name in metadata:
            try:
                facts[name] = json.loads(json.dumps(metadata[name], allow_nan=False))
            except (TypeError, ValueError):
                continue
    return facts
