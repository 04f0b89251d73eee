"""Where :class:`~sb3_hiddenparam.sb3.HiddenParamVecEnv` puts the features in the observations."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_hiddenparam.common import check_choice, check_int

#: Key of the env's own observation in the Dict layout.
OBSERVATION_KEY = "observation"
#: Key of the hidden-parameter features in the Dict layout.
FEATURES_KEY = "hidden_params"
#: The observation layouts: a Dict of the two, or one flat Box (env observation first).
LAYOUTS = ("dict", "flat")


@dataclass(frozen=True)
class FeaturesLayout:
    """
    How the features are added to the env's observations, and how to take them off again (what
    ``fit`` on a buffer filled through the wrapper does).

    - ``kind="dict"``: ``{observation_key: <the env's observation>, features_key: <features>}``
      (for ``MultiInputPolicy`` and :class:`~sb3_hiddenparam.sb3.HiddenParamFeaturesExtractor`);
    - ``kind="flat"``: ``concatenate([env_obs, features], axis=-1)``, float32, the env's
      observation first: ``obs[..., :observation_dim]`` is the env's observation,
      ``obs[..., observation_dim:]`` the features (for an unchanged ``MlpPolicy``).

    :param kind: ``"dict"`` or ``"flat"``
    :param observation_dim: size of the env's observation
    :param features_dim: size of the features
    :param observation_key: Dict key of the env's observation
    :param features_key: Dict key of the features
    """

    kind: str
    observation_dim: int
    features_dim: int
    observation_key: str = OBSERVATION_KEY
    features_key: str = FEATURES_KEY

    def __post_init__(self) -> None:
        check_choice(self.kind, "observation_layout", LAYOUTS)
        check_int(self.observation_dim, "observation_dim", low=1)
        check_int(self.features_dim, "features_dim", low=1)
        for name in ("observation_key", "features_key"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise TypeError(f"{name} must be a non-empty str, got {getattr(self, name)!r}")
        if self.observation_key == self.features_key:
            raise ValueError(
                f"observation_key and features_key must differ, both are {self.features_key!r}"
            )

    def observation_space(self, env_space: spaces.Box) -> spaces.Dict | spaces.Box:
        """
        The wrapper's observation space for the env's ``env_space``.

        :param env_space: the env's observation space (a 1-D Box)
        :return: a Dict (features: an unbounded float32 Box) or a flat float32 Box
        """
        unbounded = np.full(self.features_dim, np.inf, dtype=np.float32)
        if self.kind == "dict":
            return spaces.Dict(
                {
                    self.observation_key: env_space,
                    self.features_key: spaces.Box(-unbounded, unbounded, dtype=np.float32),
                }
            )
        low = np.concatenate([env_space.low.astype(np.float32), -unbounded])
        high = np.concatenate([env_space.high.astype(np.float32), unbounded])
        return spaces.Box(low, high, dtype=np.float32)

    def join(self, observations: np.ndarray, features: np.ndarray) -> Any:
        """
        The observations with their features, in this layout.

        :param observations: the env's observations (..., observation_dim)
        :param features: the features (..., features_dim)
        :return: a dict of the two, or one float32 array (..., observation_dim + features_dim)
        """
        if self.kind == "dict":
            return {self.observation_key: observations, self.features_key: features}
        return np.concatenate(
            [np.asarray(observations, dtype=np.float32), np.asarray(features, dtype=np.float32)],
            axis=-1,
        )

    def split(self, observations: Any) -> tuple[np.ndarray, np.ndarray]:
        """
        Undo :meth:`join`: the env's observations and the features (any leading dimensions, e.g.
        a replay buffer's ``(buffer_size, n_envs, ...)``).

        :param observations: observations in this layout
        :return: ``(env_observations, features)``
        """
        if self.kind == "dict":
            if not isinstance(observations, dict):
                raise TypeError(
                    f"observations in the 'dict' layout must be a dict with the keys "
                    f"{self.observation_key!r} and {self.features_key!r}, got "
                    f"{type(observations).__name__}"
                )
            return np.asarray(observations[self.observation_key]), np.asarray(
                observations[self.features_key]
            )
        array = np.asarray(observations)
        width = self.observation_dim + self.features_dim
        if array.ndim == 0 or array.shape[-1] != width:
            raise ValueError(
                f"observations in the 'flat' layout must have shape (..., {width}) "
                f"({self.observation_dim} observation + {self.features_dim} features), got "
                f"{array.shape}"
            )
        return array[..., : self.observation_dim], array[..., self.observation_dim :]

    def to_dict(self) -> dict[str, Any]:
        """The layout as JSON values (``FeaturesLayout(**layout.to_dict())`` rebuilds it)."""
        return asdict(self)
