"""Mountain car with a hidden gravity scale, as a single and a native vector environment."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.envs.classic_control import utils
from gymnasium.envs.classic_control.mountain_car import MountainCarEnv
from gymnasium.vector import VectorEnv

from gym_hp_envs.core.autoreset import NextStepAutoreset, vector_metadata
from gym_hp_envs.core.checks import (
    check_can_render,
    check_render_mode,
    check_reset,
    configure_kwargs,
)
from gym_hp_envs.core.initial_state import initial_state_option
from gym_hp_envs.core.observation_metadata import OBSERVATION_NAMES_KEY, OBSERVATION_UNITS_KEY
from gym_hp_envs.core.prior import HiddenParamPrior

#: The default prior: the gravity scale is drawn uniformly from this set at every reset.
DEFAULT_HIDDEN_PARAM_VALUES: dict[str, tuple[float, ...]] = {"gravity_scale": (0.75, 1.0, 1.25)}

#: The names and units of the observation entries (``metadata["observation_names"]`` and
#: ``metadata["observation_units"]``, as the docstring's Observation Space table).
OBSERVATION_NAMES: tuple[str, ...] = ("position", "velocity")
OBSERVATION_UNITS: tuple[str, ...] = ("m", "m/step")
_OBSERVATION_METADATA = {
    OBSERVATION_NAMES_KEY: OBSERVATION_NAMES,
    OBSERVATION_UNITS_KEY: OBSERVATION_UNITS,
}

#: Starting-position bounds ``[low, high)`` of each ``start_distribution`` (velocity is 0).
START_DISTRIBUTIONS: dict[str, tuple[float, float]] = {
    "track": (-1.2, 0.5),
    "classic": (-0.6, -0.4),
}


def _check_start_distribution(start_distribution: Any) -> tuple[float, float]:
    """Return the starting-position bounds of ``start_distribution`` or raise a ``ValueError``."""
    if not isinstance(start_distribution, str) or start_distribution not in START_DISTRIBUTIONS:
        raise ValueError(
            f"start_distribution must be one of {list(START_DISTRIBUTIONS)}, "
            f"got {start_distribution!r}"
        )
    return START_DISTRIBUTIONS[start_distribution]


def _start_bounds(
    options: Mapping[str, Any] | None, default_low: float, default_high: float
) -> tuple[float, float]:
    """The starting-position bounds of a reset: ``options["low"]``/``["high"]`` or the defaults.

    :param options: the ``options`` passed to ``reset`` (a non-dict is left to
        :meth:`HiddenParamPrior.draw`, which rejects it).
    :param default_low: the lower bound when ``options`` has no ``"low"``.
    :param default_high: the upper bound when ``options`` has no ``"high"``.
    :return: ``(low, high)``.
    """
    if not isinstance(options, Mapping):
        return default_low, default_high
    low, high = utils.maybe_parse_reset_bounds(dict(options), default_low, default_high)
    return low, high


class _MountainCarSetup:
    """The set-up that both mountain-car envs share: the keyword arguments (listed here once;
    the envs pass theirs on), the start and the prior."""

    metadata: dict[str, Any]
    start_distribution: str
    hidden_param_prior: HiddenParamPrior
    #: The prior that ``reset()`` draws from: here the hidden parameter's own.
    param_prior: HiddenParamPrior
    _start_low: float
    _start_high: float

    def _configure(
        self,
        render_mode: Any,
        *,
        hidden_param_values: Mapping[str, Sequence[float]] | None = None,
        hidden_param_range: Mapping[str, tuple[float, float]] | None = None,
        start_distribution: str = "track",
    ) -> None:
        """Validate the shared kwargs (see ``HPMountainCarEnv``'s Arguments) and set the
        attributes above.

        :raises ValueError: on a bad render mode, start distribution or prior.
        """
        check_render_mode(render_mode, self.metadata["render_modes"])
        self._start_low, self._start_high = _check_start_distribution(start_distribution)
        self.start_distribution = start_distribution
        self.hidden_param_prior = HiddenParamPrior.from_kwargs(
            DEFAULT_HIDDEN_PARAM_VALUES,
            hidden_param_values,
            hidden_param_range,
            positive=("gravity_scale",),
        )
        self.param_prior = self.hidden_param_prior


@configure_kwargs
class HPMountainCarEnv(_MountainCarSetup, MountainCarEnv):
    """
    ## Description

    Gymnasium's [mountain car](https://gymnasium.farama.org/environments/classic_control/mountain_car/)
    (a car in a sinusoidal valley that must build momentum to reach the flag on the right hill)
    with a *hidden parameter*: the strength of gravity. The dynamics are exactly Gymnasium's
    `MountainCar-v0`, except that the gravity term is multiplied by `gravity_scale`:

    *velocity<sub>t+1</sub> = velocity<sub>t</sub> + (action - 1) * force -
    cos(3 * position<sub>t</sub>) * gravity * gravity_scale*

    *position<sub>t+1</sub> = position<sub>t</sub> + velocity<sub>t+1</sub>*

    with force = 0.001 and gravity = 0.0025. Velocity is clipped to `[-0.07, 0.07]`, position to
    `[-1.2, 0.6]`, and the velocity is set to 0 when the car hits the left wall. The gravity scale
    is fixed during an episode and drawn anew at every reset; it is not part of the observation.

    A native vector version, `HPMountainCarVectorEnv`, is used by `gymnasium.make_vec`.

    ## Action Space

    The action is a `Discrete(3)`:

    | Num | Action                  |
    |-----|-------------------------|
    | 0   | Accelerate to the left  |
    | 1   | Don't accelerate        |
    | 2   | Accelerate to the right |

    ## Observation Space

    The observation is a `float32` `ndarray` with shape `(2,)`:

    | Num | Observation                             | Min   | Max  | Unit   |
    |-----|-----------------------------------------|-------|------|--------|
    | 0   | position (of the car along the x-axis)  | -1.2  | 0.6  | m      |
    | 1   | velocity (of the car)                   | -0.07 | 0.07 | m/step |

    The units are Gymnasium's nominal ones: the velocity is the change of position per step.
    The names (without the remarks in brackets) and the units are the env's
    `metadata["observation_names"]` and `metadata["observation_units"]` (read them with
    `gym_hp_envs.observation_names(env)` and `observation_units(env)`).

    ## Rewards

    A reward of -1 at every step, as in `MountainCar-v0`.

    ## Starting State

    The velocity is 0. The position depends on `start_distribution`:

    - `"track"` (default): uniform over the whole track left of the goal, `[-1.2, 0.5)`.
    - `"classic"`: Gymnasium's start, uniform over `[-0.6, -0.4]`.

    `"track"` is the default because it makes data collection show the hidden parameter. From
    the classic start a random policy keeps the car near the valley floor, where
    `cos(3 * position)` is close to 0 and gravity, hence its scale, has almost no effect on the
    motion. As in Gymnasium, `reset(options={"low": ..., "high": ...})` overrides the bounds.

    `reset(options={"initial_state": obs})` starts from a given state instead: `obs` is an
    observation of this env (shape `(2,)`, within the observation space), and the state is set
    to it exactly (the returned observation equals `obs`), velocity included. The
    observation is the whole state, so nothing else is taken. It combines with
    `"hidden_params"`; the gravity scale and the start are still drawn from `np_random` (then
    replaced), so the random stream does not depend on the option. A vector env takes an
    array of shape `(num_envs, 2)` (or `(2,)` for every sub-env) for the episodes this reset
    starts; its autoresets draw starts as usual.

    ## Episode End

    1. Termination: the position is at least 0.5 (the goal) and the velocity at least
       `goal_velocity`.
    2. Truncation: the episode reaches 200 steps (the `TimeLimit` added by `gymnasium.make`).

    ## Hidden Parameters

    | Name            | Default prior                           | Effect                      |
    |-----------------|-----------------------------------------|-----------------------------|
    | `gravity_scale` | uniform over the set {0.75, 1.0, 1.25}  | multiplies the gravity term |

    - The value is drawn at every `reset()` from `self.np_random`, before the starting state.
    - `hidden_param_values={"gravity_scale": [...]}` sets another discrete set, and
      `hidden_param_range={"gravity_scale": (low, high)}` a continuous uniform range (e.g. for
      out-of-range test splits).
    - `reset(options={"hidden_params": {"gravity_scale": 0.9}})` fixes the value for one episode
      (any positive value, inside the prior or not; the prior too must be positive).
    - The true value is in `info["hidden_params"]` (`{"gravity_scale": float}`) on reset and at
      every step, and in the attribute `hidden_params`; the prior is in `hidden_param_prior`
      (and in `param_prior`, the prior that `reset()` draws from: the same one here).

    ## Rendering

    Gymnasium's mountain-car drawing (pygame): `render_mode="rgb_array"` returns a 400 x 600
    RGB frame (an offscreen surface), `render_mode="human"` shows it in a window.

    ## Arguments

    | Argument              | Default   | Description                                          |
    |-----------------------|-----------|------------------------------------------------------|
    | `render_mode`         | `None`    | `None`, `"human"` or `"rgb_array"`                   |
    | `goal_velocity`       | `0`       | the velocity needed at the goal to terminate         |
    | `hidden_param_values` | `None`    | discrete value sets that replace the default prior,  |
    |                       |           | by name                                              |
    | `hidden_param_range`  | `None`    | continuous `(low, high)` ranges that replace the     |
    |                       |           | default prior, by name                               |
    | `start_distribution`  | `"track"` | `"track"` or `"classic"`, see Starting State         |

    ```python
    >>> import gymnasium as gym
    >>> import gym_hp_envs
    >>> env = gym.make("HP-MountainCar-v0", hidden_param_range={"gravity_scale": (0.5, 1.5)})
    >>> obs, info = env.reset(seed=0)
    >>> sorted(info["hidden_params"])
    ['gravity_scale']
    >>> obs, info = env.reset(options={"hidden_params": {"gravity_scale": 2.0}})
    >>> info["hidden_params"]
    {'gravity_scale': 2.0}

    ```

    ## Version History

    * v0: Initial version.
    """

    #: Gymnasium's, with the names and units of the observation entries.
    metadata = {**MountainCarEnv.metadata, **_OBSERVATION_METADATA}  # noqa: RUF012

    def __init__(
        self, render_mode: str | None = None, goal_velocity: float = 0, **kwargs: Any
    ) -> None:
        self._configure(render_mode, **kwargs)
        super().__init__(render_mode=render_mode, goal_velocity=goal_velocity)
        self.hidden_params: dict[str, float] = {}
        # float64 array (position, velocity); Gymnasium annotates a tuple
        self.state: np.ndarray | None = None  # type: ignore[assignment]
        self._neg_gravity = -self.gravity

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(
                f"action must be 0, 1 or 2 (Discrete(3)), got {action!r} ({type(action).__name__})"
            )
        check_reset(self.state is not None)
        assert self.state is not None

        # Gymnasium's MountainCarEnv.step in python floats (bit-identical), gravity scaled.
        position = float(self.state[0])
        velocity = float(self.state[1])
        velocity += (int(action) - 1) * self.force + math.cos(3 * position) * self._neg_gravity
        velocity = min(max(velocity, -self.max_speed), self.max_speed)
        position += velocity
        position = min(max(position, self.min_position), self.max_position)
        if position == self.min_position and velocity < 0:
            velocity = 0.0

        terminated = bool(position >= self.goal_position and velocity >= self.goal_velocity)
        self.state = np.array([position, velocity], dtype=np.float64)
        if self.render_mode == "human":
            self.render()
        # truncated=False: the time limit is the TimeLimit wrapper added by gymnasium.make
        return (
            np.array(self.state, dtype=np.float32),
            -1.0,
            terminated,
            False,
            {"hidden_params": dict(self.hidden_params)},
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the car, drawing a new gravity scale and starting state from ``np_random``.

        :param seed: the seed of ``np_random``, as in ``gymnasium.Env.reset``.
        :param options: ``{"hidden_params": {"gravity_scale": g}}`` fixes the gravity scale for
            this episode; ``"low"``/``"high"`` override the starting-position bounds;
            ``{"initial_state": obs}`` starts from the observation ``obs`` (shape ``(2,)``).
        :return: the observation and ``{"hidden_params": {...}}``.
        """
        initial = initial_state_option(options, self.observation_space)
        # Seed through gymnasium.Env.reset, skipping MountainCarEnv.reset: that one draws the
        # start from np_random with Gymnasium's bounds before we could draw the gravity scale
        # (the contract draws the parameters first), and renders a state we then replace.
        super(MountainCarEnv, self).reset(seed=seed)
        low, high = _start_bounds(options, self._start_low, self._start_high)
        params = self.param_prior.draw(self.np_random, options)
        self.hidden_params = params
        self._neg_gravity = -self.gravity * params["gravity_scale"]
        self.state = np.array([self.np_random.uniform(low=low, high=high), 0.0])
        if initial is not None:
            self.state = initial

        if self.render_mode == "human":
            self.render()
        return np.array(self.state, dtype=np.float32), {"hidden_params": dict(params)}

    def render(self) -> np.ndarray | None:
        """Gymnasium's mountain-car drawing (see Rendering).

        :return: the RGB frame for ``"rgb_array"``; ``None`` for ``"human"``, or with a
            warning without a render mode (also for an env made without ``gymnasium.make``).
        """
        if not check_can_render("HP-MountainCar-v0", self.render_mode, self.state is not None):
            return None
        return super().render()


@configure_kwargs
class HPMountainCarVectorEnv(_MountainCarSetup, NextStepAutoreset, VectorEnv):
    """A native NumPy vector version of :class:`HPMountainCarEnv`.

    Every sub-env has its own gravity scale, drawn from the vector env's ``np_random`` at
    ``reset()`` and again at each sub-env's autoreset (``AutoresetMode.NEXT_STEP``: the step
    after an episode ends resets that sub-env, ignores its action and returns reward 0).
    ``info["hidden_params"]`` is ``{"gravity_scale": float64 array of shape (num_envs,)}`` on
    reset and at every step; ``reset(options={"hidden_params": {"gravity_scale": g}})`` with
    ``g`` a scalar or an array of shape ``(num_envs,)`` fixes the values for the episodes that
    this reset starts. The state is ``state``, a float64 array of shape ``(2, num_envs)``
    (positions, velocities). ``metadata`` names the observation entries as the single env's.

    :param num_envs: the number of sub-environments.
    :param max_episode_steps: episodes are truncated after this many steps.
    :param render_mode: ``None`` or ``"rgb_array"`` (one frame per sub-env; needs pygame).
    :param goal_velocity: the velocity needed at the goal to terminate.
    :param hidden_param_values: discrete value sets that replace the default prior, by name.
    :param hidden_param_range: continuous ``(low, high)`` ranges that replace the default prior.
    :param start_distribution: ``"track"`` (default) or ``"classic"``, as in
        :class:`HPMountainCarEnv`.
    """

    #: Gymnasium's convention: a plain class-level dict.
    metadata = vector_metadata(30, **_OBSERVATION_METADATA)

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = 200,
        render_mode: str | None = None,
        goal_velocity: float = 0,
        **kwargs: Any,
    ) -> None:
        self._check_sizes(num_envs, max_episode_steps)
        self._configure(render_mode, **kwargs)
        self.render_mode = render_mode

        self.min_position = -1.2
        self.max_position = 0.6
        self.max_speed = 0.07
        self.goal_position = 0.5
        self.goal_velocity = goal_velocity
        self.force = 0.001
        self.gravity = 0.0025

        self.low = np.array([self.min_position, -self.max_speed], dtype=np.float32)
        self.high = np.array([self.max_position, self.max_speed], dtype=np.float32)
        self._set_spaces(spaces.Box(self.low, self.high, dtype=np.float32), spaces.Discrete(3))

        n = self.num_envs
        self.state: np.ndarray | None = None
        self.hidden_params: dict[str, np.ndarray] = {}
        self._begin_episodes()
        self._reset_low, self._reset_high = self._start_low, self._start_high
        self._neg_gravity = np.full(n, -self.gravity)
        # (action - 1) * force, looked up by action
        self._force_by_action = np.array([-1, 0, 1], dtype=np.int64) * self.force
        self._action_shape = (n,)
        self._tmp = np.empty(n, dtype=np.float64)
        self._mask = np.empty(n, dtype=np.bool_)
        self._mask2 = np.empty(n, dtype=np.bool_)
        self._reward_template = np.full(n, -1.0, dtype=np.float64)
        self._render_envs: list[HPMountainCarEnv] | None = None

    def _check_actions(self, actions: Any) -> np.ndarray:
        """Return ``actions`` as an integer array of shape ``(num_envs,)`` in {0, 1, 2}."""
        a = actions if type(actions) is np.ndarray else np.asarray(actions)
        if a.shape != self._action_shape:
            raise ValueError(
                f"actions must have shape {self._action_shape} (one action per sub-env), "
                f"got shape {a.shape}"
            )
        kind = a.dtype.kind
        if kind == "i":
            # negative values become huge: one reduction checks both ends
            bad = a.view(f"u{a.dtype.itemsize}").max() > 2
        elif kind == "u":
            bad = a.max() > 2
        else:
            raise ValueError(f"actions must be integers in {{0, 1, 2}}, got dtype {a.dtype}")
        if bad:
            raise ValueError(f"actions must be integers in {{0, 1, 2}}, got {a!r}")
        return a

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = self._check_actions(actions)
        check_reset(self.state is not None, vector=True)
        assert self.state is not None

        pos = self.state[0]
        vel = self.state[1]
        tmp = self._tmp
        # velocity += (action - 1) * force + cos(3 * position) * (-gravity * scale), in place
        np.multiply(pos, 3.0, out=tmp)
        np.cos(tmp, out=tmp)
        tmp *= self._neg_gravity
        tmp += self._force_by_action.take(a)
        vel += tmp
        np.maximum(vel, -self.max_speed, out=vel)  # np.clip, without its python overhead
        np.minimum(vel, self.max_speed, out=vel)
        pos += vel
        np.maximum(pos, self.min_position, out=pos)
        np.minimum(pos, self.max_position, out=pos)
        wall = np.equal(pos, self.min_position, out=self._mask)
        wall &= np.less(vel, 0.0, out=self._mask2)
        if wall.any():
            vel[wall] = 0.0

        terminated = pos >= self.goal_position
        terminated &= vel >= self.goal_velocity
        reward = self._reward_template.copy()
        truncated = self._end_step(reward, terminated)
        return self._observation(), reward, terminated, truncated, self._info()

    def _start_episodes(self, idx: np.ndarray, params: dict[str, np.ndarray]) -> None:
        """Start new episodes in the sub-envs ``idx`` (autoreset), with the parameters drawn."""
        for name, values in params.items():
            self.hidden_params[name][idx] = values
        self._neg_gravity[idx] = -self.gravity * params["gravity_scale"]
        assert self.state is not None
        self.state[0, idx] = self.np_random.uniform(
            self._reset_low, self._reset_high, size=idx.size
        )
        self.state[1, idx] = 0.0

    def _observation(self) -> np.ndarray:
        """The float32 observations, shape ``(num_envs, 2)``."""
        assert self.state is not None
        obs = np.empty((self.num_envs, 2), dtype=np.float32)
        obs[:, 0] = self.state[0]
        obs[:, 1] = self.state[1]
        return obs

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env, drawing new gravity scales and starting states from ``np_random``.

        :param seed: the seed of ``np_random``.
        :param options: ``{"hidden_params": {"gravity_scale": g}}`` with ``g`` a scalar or an
            array of shape ``(num_envs,)`` fixes the values for these episodes; ``"low"``/
            ``"high"`` override the starting-position bounds (also for later autoresets);
            ``{"initial_state": obs}``, shape ``(num_envs, 2)`` or ``(2,)``, starts these
            episodes from the observations ``obs``.
        :return: the observations, shape ``(num_envs, 2)``, and ``{"hidden_params": {...}}``.
        """
        initial = initial_state_option(options, self.single_observation_space, self.num_envs)
        super().reset(seed=seed)
        low, high = _start_bounds(options, self._start_low, self._start_high)
        params = self.param_prior.draw_batch(self.np_random, self.num_envs, options)
        self.hidden_params = params
        self._neg_gravity = -self.gravity * params["gravity_scale"]
        self._reset_low, self._reset_high = low, high
        state = np.zeros((2, self.num_envs), dtype=np.float64)
        state[0] = self.np_random.uniform(low, high, size=self.num_envs)
        if initial is not None:
            state = np.ascontiguousarray(initial.T)
        self.state = state
        self._begin_episodes()
        return self._observation(), self._info()

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Render every sub-env with Gymnasium's mountain-car drawing (needs pygame).

        :return: one RGB frame per sub-env, or ``None`` without a render mode.
        """
        is_reset = self.state is not None
        if not check_can_render("HP-MountainCar-v0", self.render_mode, is_reset, vector=True):
            return None
        assert self.state is not None
        if self._render_envs is None:
            self._render_envs = [
                HPMountainCarEnv(render_mode=self.render_mode, goal_velocity=self.goal_velocity)
                for _ in range(self.num_envs)
            ]
        frames: list[np.ndarray] = []
        for i, env in enumerate(self._render_envs):
            env.state = self.state[:, i].copy()
            frame = env.render()
            assert frame is not None  # rgb_array
            frames.append(frame)
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        """Close the render windows, if any."""
        if self._render_envs is not None:
            for env in self._render_envs:
                env.close()
            self._render_envs = None
