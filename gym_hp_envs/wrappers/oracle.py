"""The oracle's observation: an env's observation with its true hidden parameters appended."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from gym_hp_envs.core.observation_metadata import appended_metadata

__all__ = ["AppendHiddenParams"]


class AppendHiddenParams(gym.ObservationWrapper):
    """Appends the true values of hidden parameters to every observation (an oracle policy's
    input): ``env.unwrapped.hidden_params[name]`` for each name, which every ``gym_hp_envs``
    env sets at each reset before the first observation, as float32.

    The observation space is the env's ``Box`` with one entry per name appended, bounded by
    ``bounds`` (e.g. ``gym_hp_envs.uav.PHYSICAL_LIMITS``) or unbounded; ``metadata`` names the
    new entries ``"true <name>"`` (read with ``gym_hp_envs.observation_names``).

    :param env: an env with a 1-D ``Box`` observation space and ``unwrapped.hidden_params``.
    :param names: the hidden parameter, or several, in the order they are appended.
    :param bounds: ``(low, high)`` by parameter name, for the appended entries; a name it does
        not hold (or ``None``: every name) is unbounded.
    :raises TypeError: if the observation space is not a 1-D ``Box``.
    :raises ValueError: if ``names`` is empty or not strings.
    """

    def __init__(
        self,
        env: gym.Env,
        names: str | Sequence[str],
        bounds: Mapping[str, tuple[float, float]] | None = None,
    ) -> None:
        super().__init__(env)
        self.names = (names,) if isinstance(names, str) else tuple(names)
        if not self.names or not all(isinstance(name, str) for name in self.names):
            raise ValueError(f"names must be a parameter name or a sequence of them, got {names!r}")
        # raises TypeError for an observation space that is not a 1-D Box
        self.metadata = appended_metadata(env, [f"true {name}" for name in self.names])
        space = env.observation_space
        assert isinstance(space, gym.spaces.Box)
        limits = [(bounds or {}).get(name, (-np.inf, np.inf)) for name in self.names]
        low, high = (np.array(side, dtype=np.float32) for side in zip(*limits, strict=True))
        self.observation_space = gym.spaces.Box(
            np.append(space.low, low), np.append(space.high, high), dtype=np.float32
        )

    def observation(self, observation: np.ndarray) -> np.ndarray:
        # the env's own (our envs) or a wrapper's (HiddenParams on any env)
        params: dict[str, Any] = self.env.get_wrapper_attr("hidden_params")
        values = np.array([params[name] for name in self.names], dtype=np.float32)
        return np.append(observation, values).astype(np.float32)
