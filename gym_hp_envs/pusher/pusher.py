"""A planar two-link arm that pushes a ball to a target, with a hidden torque strength (MuJoCo)."""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import mujoco
import numpy as np
from gymnasium import spaces, utils
from gymnasium.envs.mujoco import MujocoEnv

from gym_hp_envs.core.checks import (
    check_positive_int,
    check_render_mode,
    check_reset,
    warn_no_render_mode,
)
from gym_hp_envs.core.headless import has_display
from gym_hp_envs.core.initial_state import initial_state_option
from gym_hp_envs.core.observation_metadata import OBSERVATION_NAMES_KEY, OBSERVATION_UNITS_KEY
from gym_hp_envs.core.prior import HiddenParamPrior

#: The default prior: the torque strength is drawn uniformly from this set at every reset.
DEFAULT_HIDDEN_PARAM_VALUES: dict[str, tuple[float, ...]] = {"torque_strength": (0.5, 0.75, 1.0)}


def pusher_prior(
    hidden_param_values: Mapping[str, Sequence[float]] | None = None,
    hidden_param_range: Mapping[str, tuple[float, float]] | None = None,
) -> HiddenParamPrior:
    """The prior from the constructor kwargs: the torque strength must be positive (a
    negative one would invert the motors)."""
    return HiddenParamPrior.from_kwargs(
        DEFAULT_HIDDEN_PARAM_VALUES,
        hidden_param_values,
        hidden_param_range,
        positive=("torque_strength",),
    )


#: The MJCF model, shipped as package data and found from this package's own path (a bare file
#: name would resolve into Gymnasium's assets folder).
XML_PATH: Final[str] = str(Path(__file__).resolve().parent / "assets" / "hp_pusher.xml")

#: A top-down view of the table.
DEFAULT_CAMERA_CONFIG: Final[dict[str, Any]] = {
    "distance": 0.9,
    "elevation": -90.0,
    "azimuth": 90.0,
    "lookat": np.array([0.0, 0.0, 0.0]),
}

_OBS_DIM: Final = 12
#: The names and units of the observation entries (``metadata["observation_names"]`` and
#: ``metadata["observation_units"]``, as the docstring's Observation Space table).
OBSERVATION_NAMES: Final[tuple[str, ...]] = (
    "cos shoulder angle",
    "cos elbow angle",
    "sin shoulder angle",
    "sin elbow angle",
    "shoulder angular velocity",
    "elbow angular velocity",
    "ball x",
    "ball y",
    "ball velocity x",
    "ball velocity y",
    "target x",
    "target y",
)
OBSERVATION_UNITS: Final[tuple[str, ...]] = (
    ("",) * 4 + ("rad/s",) * 2 + ("m", "m", "m/s", "m/s", "m", "m")
)
#: Starting elbow angle range ``(-x, x)`` (rad); the shoulder starts anywhere in ``[-pi, pi)``.
_START_ELBOW: Final = 2.0
#: The ball starts beside the outer link: at this fraction of its length from the elbow ...
_BALL_ALONG: Final = (0.5, 1.0)
#: ... with this free gap (m) between the ball's and the link's surfaces, on either side.
_BALL_GAP: Final = (0.005, 0.03)
#: The smallest free gap (m) between the ball and the inner link.
_BALL_CLEARANCE: Final = 0.005
#: The target's distance from the shoulder (m) and its smallest distance from the ball.
_TARGET_RADIUS: Final = (0.05, 0.2)
_TARGET_BALL_DISTANCE: Final = 0.05
_MJ_MAXVAL: Final = float(mujoco.mjMAXVAL)  # MuJoCo's "bad value" threshold (mju_isBad)
_FULLPHYSICS: Final = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
#: How far cos^2 + sin^2 of an angle of ``options["initial_state"]`` may be from 1.
_UNIT_TOLERANCE: Final = 1e-3


def check_initial_observations(rows: np.ndarray) -> None:
    """Check that the cosines and sines of start observations ``(k, 12)`` make angles."""
    norm = rows[:, 0:2] ** 2 + rows[:, 2:4] ** 2
    bad = np.abs(norm - 1.0) > _UNIT_TOLERANCE
    if bad.any():
        row, joint = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"options['initial_state'] must hold the cosine and sine of each joint angle "
            f"(entries {joint} and {joint + 2}, cos^2 + sin^2 = 1), got "
            f"{rows[row, joint]!r} and {rows[row, joint + 2]!r} (row {row})"
        )


def state_from_observation(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``(qpos, qvel, target)`` whose observation is ``obs`` (12,): the inverse of
    ``_observations`` (the angles by ``arctan2``, exact to float32 precision)."""
    angles = np.arctan2(obs[2:4], obs[0:2])
    qpos = np.array([angles[0], angles[1], obs[6], obs[7]], dtype=np.float64)
    qvel = np.array([obs[4], obs[5], obs[8], obs[9]], dtype=np.float64)
    return qpos, qvel, np.array(obs[10:12], dtype=np.float64)


def _observations(qpos: np.ndarray, qvel: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The observations of states ``(..., 4)`` and targets ``(..., 2)``, float32 ``(..., 12)``.

    Shared by ``step`` and ``rollout_open_loop``, so that both give the same bits.
    """
    obs = np.empty((*qpos.shape[:-1], _OBS_DIM), dtype=np.float32)
    angles = np.ascontiguousarray(qpos[..., :2])
    obs[..., 0:2] = np.cos(angles)
    obs[..., 2:4] = np.sin(angles)
    obs[..., 4:6] = qvel[..., :2]
    obs[..., 6:8] = qpos[..., 2:4]
    obs[..., 8:10] = qvel[..., 2:4]
    obs[..., 10:12] = target
    return obs


def _is_bad(x: np.ndarray) -> bool:
    """Whether ``x`` holds a NaN or a value beyond MuJoCo's ``mjMAXVAL`` (as ``mju_isBad``)."""
    return not bool(np.all(np.abs(x) <= _MJ_MAXVAL))


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """The distance from point ``p`` to the segment ``[a, b]`` (2-D)."""
    ab = b - a
    t = min(max(float(np.dot(p - a, ab) / np.dot(ab, ab)), 0.0), 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


#: Compiled models by XML path: each env gets a copy instead of parsing the XML again.
_COMPILED_MODELS: dict[str, mujoco.MjModel] = {}


class HPPusherEnv(MujocoEnv, utils.EzPickle):
    """
    ## Description

    A planar two-link arm (like Gymnasium's
    [Reacher](https://gymnasium.farama.org/environments/mujoco/reacher/)) on a table, that must
    push a ball to a target (as in
    [Pusher](https://gymnasium.farama.org/environments/mujoco/pusher/)). The arm has two
    unlimited, damped hinges (shoulder at the origin, elbow), each driven by a motor, and two
    0.1 m capsule links (radius 0.01 m); the ball (radius 0.02 m, 0.05 kg) slides on the table
    on two damped slide joints (the damping plays the part of table friction) and is pushed by
    the links through frictionless contacts. The target is a marker, placed at every reset.

    The *hidden parameter* is the relative strength of the joint torques, `torque_strength`:
    every actuator's gear is the model's base gear (0.3 N m per unit of control) times the
    strength. It is fixed during an episode, drawn anew at every reset, and not observed.

    Physics: MuJoCo's `implicitfast` integrator with a timestep of 0.01 s and `frame_skip=2`,
    so one step lasts `dt = 0.02` s. Warm starts are off, so that each step depends only on the
    physics state and the action (batched rollouts reproduce stepping exactly).

    A native vector version, `HPPusherVectorEnv`, is used by `gymnasium.make_vec`; its
    `rollout_open_loop` runs batched open-loop trajectories with `mujoco.rollout`.

    ## Action Space

    The action is a `Box(-1, 1, (2,), float32)`: the controls of the two motors (values outside
    `[-1, 1]` are clipped by MuJoCo).

    | Num | Action                          | Control Min | Control Max | Joint    | Unit         |
    |-----|---------------------------------|-------------|-------------|----------|--------------|
    | 0   | torque applied at the shoulder  | -1          | 1           | shoulder | torque (N m) |
    | 1   | torque applied at the elbow     | -1          | 1           | elbow    | torque (N m) |

    The torque is `control * 0.3 * torque_strength` N m.

    ## Observation Space

    The observation is a `float32` `ndarray` with shape `(12,)`:

    | Num | Observation                                        | Min  | Max | Unit  |
    |-----|----------------------------------------------------|------|-----|-------|
    | 0   | cos shoulder angle                                 | -1   | 1   | -     |
    | 1   | cos elbow angle (relative to the inner link)       | -1   | 1   | -     |
    | 2   | sin shoulder angle                                 | -1   | 1   | -     |
    | 3   | sin elbow angle (relative to the inner link)       | -1   | 1   | -     |
    | 4   | shoulder angular velocity                          | -Inf | Inf | rad/s |
    | 5   | elbow angular velocity                             | -Inf | Inf | rad/s |
    | 6   | ball x                                             | -Inf | Inf | m     |
    | 7   | ball y                                             | -Inf | Inf | m     |
    | 8   | ball velocity x                                    | -Inf | Inf | m/s   |
    | 9   | ball velocity y                                    | -Inf | Inf | m/s   |
    | 10  | target x                                           | -Inf | Inf | m     |
    | 11  | target y                                           | -Inf | Inf | m     |

    Coordinates are in the table's frame, with the shoulder at the origin. The elbow angle is
    that of the outer link relative to the inner one; both joints wrap freely.

    The names (without the remarks in brackets) and the units (`""` for a `-`) are the env's
    `metadata["observation_names"]` and `metadata["observation_units"]` (read them with
    `gym_hp_envs.observation_names(env)` and `observation_units(env)`).

    ## Rewards

    As in Pusher: *reward = reward_near + reward_dist + reward_ctrl*, with

    - *reward_near* = `-reward_near_weight * |fingertip - ball|` (default weight 0.5),
    - *reward_dist* = `-reward_dist_weight * |ball - target|` (default weight 1),
    - *reward_ctrl* = `-reward_control_weight * |action|^2` (default weight 0.1),

    distances being in the table's plane (m), the fingertip being the end of the outer link.
    `info` holds the three terms.

    ## Starting State

    All velocities are 0. The shoulder angle is uniform in `[-pi, pi)` and the elbow angle in
    `[-2, 2]` rad. The ball starts beside the outer link, where the arm's sweep will hit it:
    its centre is at a uniform fraction in `[0.5, 1]` of the link's length from the elbow,
    offset to a random side so that the free gap between ball and link is uniform in
    `[0.005, 0.03]` m (starts closer than 0.005 m to the inner link are drawn again, so the ball
    never starts inside or touching a link). The target is uniform in the disc of radius 0.2 m
    around the shoulder, at least 0.05 m from the shoulder and from the ball.

    `reset(options={"initial_state": obs})` starts from a given state instead: `obs` is an
    observation of this env (shape `(12,)`, each cos/sin pair with cos^2 + sin^2 = 1 within
    1e-3), and the returned observation equals it within float32 precision. The observation
    fixes the whole physics state: the joint angles (`arctan2` of the sines and cosines), the
    angular velocities, the ball's position and velocity (`set_state`) and the target
    (entries 10-11). It combines with `"hidden_params"`; the torque strength and the start
    are still drawn from `np_random` (then replaced). The ball is not checked against the
    links: a start that overlaps them is the caller's (it is resolved by the contacts at the
    first step). The vector env takes an array `(num_envs, 12)` (or `(12,)` for all).

    The physics checks (how often random actions move the ball, the joint and ball speeds per
    strength) are in `docs/environments.md`.

    ## Episode End

    1. Termination: only on a physics error (a MuJoCo warning such as NaN or huge values in
       the state or accelerations, or a non-finite state). The step then returns the last
       valid observation, `terminated=True` and `info["physics_error"] = True` (it is `False`
       at every other step).
    2. Truncation: the episode reaches 100 steps (the `TimeLimit` added by `gymnasium.make`).

    ## Hidden Parameters

    | Name              | Default prior                         | Effect                         |
    |-------------------|---------------------------------------|--------------------------------|
    | `torque_strength` | uniform over the set {0.5, 0.75, 1.0} | multiplies both actuator gears |

    - The value is drawn at every `reset()` from `self.np_random`, before the starting state,
      and applied to the model (`model.actuator_gear[:, 0]` = base gear times the value).
    - `hidden_param_values={"torque_strength": [...]}` sets another discrete set, and
      `hidden_param_range={"torque_strength": (low, high)}` a continuous uniform range (e.g. for
      out-of-range test splits).
    - `reset(options={"hidden_params": {"torque_strength": 0.6}})` fixes the value for one
      episode (any positive value, inside the prior or not; the prior too must be positive);
      the start state is the same as without the option.
    - The true value is in `info["hidden_params"]` (`{"torque_strength": float}`) on reset and
      at every step, and in the attribute `hidden_params`; the prior is in `hidden_param_prior`
      (and in `param_prior`, the prior that `reset()` draws from: the same one here).

    ## Rendering

    `render_mode="rgb_array"` (also `"depth_array"`, `"rgbd_tuple"`) renders offscreen with
    MuJoCo, from a top-down camera on the table: the arm, the ball and the target marker.
    Offscreen rendering needs an OpenGL backend, chosen by the environment variable
    `MUJOCO_GL` (`egl`: GPU or Mesa EGL; `osmesa`: software; `glfw`: a window system). On a
    Linux machine without a display (`DISPLAY` and `WAYLAND_DISPLAY` unset), `import
    gym_hp_envs` sets `MUJOCO_GL=egl` when `MUJOCO_GL` is unset (set it yourself before that
    import, or before MuJoCo is first imported, to choose another). `render_mode="human"`
    opens MuJoCo's GLFW viewer window and needs a display; without one, `render()` raises a
    `RuntimeError` instead of MuJoCo aborting the process. Construction never needs an OpenGL
    context.

    ## Arguments

    | Argument                | Default      | Description                                    |
    |-------------------------|--------------|------------------------------------------------|
    | `frame_skip`            | `2`          | MuJoCo steps per env step (`dt = 0.02` s)      |
    | `default_camera_config` | top-down     | the render camera                              |
    | `reward_near_weight`    | `0.5`        | weight of `reward_near`, see Rewards           |
    | `reward_dist_weight`    | `1.0`        | weight of `reward_dist`, see Rewards           |
    | `reward_control_weight` | `0.1`        | weight of `reward_ctrl`, see Rewards           |
    | `hidden_param_values`   | `None`       | discrete value sets that replace the default   |
    |                         |              | prior, by name                                 |
    | `hidden_param_range`    | `None`       | continuous `(low, high)` ranges that replace   |
    |                         |              | the default prior, by name                     |
    | `render_mode`           | `None`       | `None`, `"human"`, `"rgb_array"`,              |
    |                         |              | `"depth_array"` or `"rgbd_tuple"`              |
    | `**kwargs`              |              | further arguments of Gymnasium's `MujocoEnv`   |
    |                         |              | (`width`, `height`, `camera_id`, ...)          |

    ```python
    >>> import gymnasium as gym
    >>> import gym_hp_envs
    >>> env = gym.make("HP-Pusher-v0", hidden_param_range={"torque_strength": (0.5, 1.0)})
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, sorted(info["hidden_params"])
    ((12,), ['torque_strength'])
    >>> obs, info = env.reset(options={"hidden_params": {"torque_strength": 1.5}})
    >>> info["hidden_params"]
    {'torque_strength': 1.5}

    ```

    ## Version History

    * v0: Initial version.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012  (Gymnasium's convention)
        "render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"],
        OBSERVATION_NAMES_KEY: OBSERVATION_NAMES,
        OBSERVATION_UNITS_KEY: OBSERVATION_UNITS,
    }

    def __init__(
        self,
        frame_skip: int = 2,
        default_camera_config: dict[str, Any] = DEFAULT_CAMERA_CONFIG,
        reward_near_weight: float = 0.5,
        reward_dist_weight: float = 1.0,
        reward_control_weight: float = 0.1,
        *,
        hidden_param_values: Mapping[str, Sequence[float]] | None = None,
        hidden_param_range: Mapping[str, tuple[float, float]] | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        utils.EzPickle.__init__(
            self,
            frame_skip,
            default_camera_config,
            reward_near_weight,
            reward_dist_weight,
            reward_control_weight,
            hidden_param_values=hidden_param_values,
            hidden_param_range=hidden_param_range,
            render_mode=render_mode,
            **kwargs,
        )
        frame_skip = check_positive_int("frame_skip", frame_skip)
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.hidden_param_prior = pusher_prior(hidden_param_values, hidden_param_range)
        #: The prior that ``reset()`` draws from: here the hidden parameter's own.
        self.param_prior = self.hidden_param_prior
        self._reward_near_weight = float(reward_near_weight)
        self._reward_dist_weight = float(reward_dist_weight)
        self._reward_control_weight = float(reward_control_weight)

        low = np.full(_OBS_DIM, -np.inf, dtype=np.float32)
        high = np.full(_OBS_DIM, np.inf, dtype=np.float32)
        low[:4], high[:4] = -1.0, 1.0
        observation_space = spaces.Box(low, high, dtype=np.float32)
        MujocoEnv.__init__(
            self,
            XML_PATH,
            frame_skip,
            observation_space=observation_space,
            default_camera_config=default_camera_config,
            render_mode=render_mode,
            **kwargs,
        )
        self.metadata = {
            **type(self).metadata,
            "render_modes": list(type(self).metadata["render_modes"]),
            "render_fps": int(np.round(1.0 / self.dt)),
        }

        model = self.model
        self._base_gear = model.actuator_gear[:, 0].copy()
        self._inner_length = float(model.body("link1").pos[0])
        self._outer_length = float(model.site("fingertip").pos[0])
        self._link_radius = float(model.geom("link1").size[0])
        self._ball_radius = float(model.geom("ball").size[0])
        self._target_z = float(model.body("target").pos[2])

        self.hidden_params: dict[str, float] = {}
        #: The target's (x, y) position in this episode.
        self.target = np.zeros(2)
        self._reset_options: dict[str, Any] | None = None
        self._initial_state: np.ndarray | None = None  # options["initial_state"], for reset_model
        self._last_obs: np.ndarray | None = None  # None until the first reset
        self._last_reward_terms = (0.0, 0.0)
        self._physics_error = False

    # ------------------------------------------------------------------ helpers
    def _fingertip(self, qpos: np.ndarray) -> np.ndarray:
        """The fingertip's (x, y) position for joint positions ``qpos`` (forward kinematics)."""
        shoulder, elbow = float(qpos[0]), float(qpos[1])
        return np.array(
            [
                self._inner_length * np.cos(shoulder)
                + self._outer_length * np.cos(shoulder + elbow),
                self._inner_length * np.sin(shoulder)
                + self._outer_length * np.sin(shoulder + elbow),
            ]
        )

    def _reward_terms(self, qpos: np.ndarray) -> tuple[float, float]:
        """``(reward_near, reward_dist)`` at joint positions ``qpos``."""
        ball = qpos[2:4]
        near = -float(np.linalg.norm(self._fingertip(qpos) - ball)) * self._reward_near_weight
        dist = -float(np.linalg.norm(ball - self.target)) * self._reward_dist_weight
        return near, dist

    def _get_obs(self) -> np.ndarray:
        return _observations(self.data.qpos, self.data.qvel, self.target)

    def _physics_broke(self) -> bool:
        """Whether MuJoCo raised a warning or the state holds NaN or huge values."""
        data = self.data
        return bool(data.warning.number.any()) or _is_bad(data.qpos) or _is_bad(data.qvel)

    def _set_episode_state(
        self, obs: np.ndarray, qpos: np.ndarray | None, physics_error: bool = False
    ) -> None:
        """Record the last valid observation and reward terms (at joint positions ``qpos``;
        ``None`` keeps the current ones) after the state was set, e.g. by a batched rollout."""
        self._physics_error = physics_error
        self._last_obs = obs.copy()
        if qpos is not None:
            self._last_reward_terms = self._reward_terms(qpos)

    def _sample_start(self) -> tuple[np.ndarray, np.ndarray]:
        """Draw the joint positions (arm and ball) and the target from ``np_random``."""
        rng = self.np_random
        l0, l1 = self._inner_length, self._outer_length
        contact = self._link_radius + self._ball_radius
        origin = np.zeros(2)
        while True:
            shoulder = rng.uniform(-np.pi, np.pi)
            elbow = rng.uniform(-_START_ELBOW, _START_ELBOW)
            joint = l0 * np.array([np.cos(shoulder), np.sin(shoulder)])
            direction = np.array([np.cos(shoulder + elbow), np.sin(shoulder + elbow)])
            along = rng.uniform(*_BALL_ALONG)
            gap = rng.uniform(*_BALL_GAP)
            side = 1.0 if rng.integers(2) else -1.0
            normal = side * np.array([-direction[1], direction[0]])
            ball = joint + along * l1 * direction + (contact + gap) * normal
            if _segment_distance(ball, origin, joint) - contact >= _BALL_CLEARANCE:
                break
        while True:
            radius = _TARGET_RADIUS[1] * np.sqrt(rng.uniform())
            angle = rng.uniform(-np.pi, np.pi)
            target = radius * np.array([np.cos(angle), np.sin(angle)])
            if (
                radius >= _TARGET_RADIUS[0]
                and np.linalg.norm(target - ball) >= _TARGET_BALL_DISTANCE
            ):
                break
        return np.array([shoulder, elbow, ball[0], ball[1]]), target

    # ------------------------------------------------------------------ Gymnasium API
    # MujocoEnv annotates float64 observations and rewards; ours are float32 and float
    def step(  # type: ignore[override]
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        check_reset(self._last_obs is not None)
        assert self._last_obs is not None
        self.do_simulation(action, self.frame_skip)
        physics_error = self._physics_error or self._physics_broke()
        if physics_error:
            # keep the last valid observation and distances; the episode ends here
            self._physics_error = True
            obs = self._last_obs.copy()
        else:
            obs = self._get_obs()
            self._last_obs = obs.copy()
            self._last_reward_terms = self._reward_terms(self.data.qpos)
        reward_near, reward_dist = self._last_reward_terms
        reward_ctrl = -float(np.square(action).sum()) * self._reward_control_weight
        info = {
            "hidden_params": dict(self.hidden_params),
            "reward_near": reward_near,
            "reward_dist": reward_dist,
            "reward_ctrl": reward_ctrl,
            "physics_error": physics_error,
        }
        if self.render_mode == "human":
            self.render()
        # truncated=False: the time limit is the TimeLimit wrapper added by gymnasium.make
        return obs, reward_near + reward_dist + reward_ctrl, physics_error, False, info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the arm, drawing a new torque strength and start state from ``np_random``.

        :param seed: the seed of ``np_random``, as in ``gymnasium.Env.reset``.
        :param options: ``{"hidden_params": {"torque_strength": s}}`` fixes the torque strength
            for this episode; ``{"initial_state": obs}`` starts from the observation ``obs``
            (shape ``(12,)``, see Starting State); other keys are ignored.
        :return: the observation and ``{"hidden_params": {...}}``.
        """
        self.param_prior.parse_options(options)  # bad options raise before anything changes
        self._initial_state = initial_state_option(
            options, self.observation_space, check=check_initial_observations
        )
        self._reset_options = options  # for reset_model, which draws after the seeding
        return super().reset(seed=seed, options=options)

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """As ``MujocoEnv``'s, but copying a cached compiled model (parsing the XML costs more
        than the copy, and a vector env builds one env per sub-env)."""
        template = _COMPILED_MODELS.get(self.fullpath)
        if template is None:
            template = _COMPILED_MODELS[self.fullpath] = mujoco.MjModel.from_xml_path(self.fullpath)
        model = copy.copy(template)  # an independent copy: the gears are changed per episode
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    def reset_model(self) -> np.ndarray:
        params = self.param_prior.draw(self.np_random, self._reset_options)
        self._reset_options = None
        self.hidden_params = params
        self.model.actuator_gear[:, 0] = self._base_gear * params["torque_strength"]
        qpos, self.target = self._sample_start()
        qvel = np.zeros(self.model.nv)
        if self._initial_state is not None:
            qpos, qvel, self.target = state_from_observation(self._initial_state)
            self._initial_state = None
        self.data.mocap_pos[0] = (self.target[0], self.target[1], self._target_z)
        self.set_state(qpos, qvel)
        obs = self._get_obs()
        self._set_episode_state(obs, self.data.qpos)
        return obs

    def _get_reset_info(self) -> dict[str, Any]:
        return {"hidden_params": dict(self.hidden_params)}

    def render(self) -> Any:
        """Render as Gymnasium's ``MujocoEnv`` (see Rendering).

        :return: the frame (``None`` for ``"human"``, or with a warning without a render mode,
            as Gymnasium's classic-control envs; ``MujocoEnv`` would raise).
        :raises RuntimeError: for ``render_mode="human"`` without a display.
        """
        if self.render_mode is None:
            warn_no_render_mode("HP-Pusher-v0")
            return None
        if self.render_mode == "human" and not has_display():
            raise RuntimeError(
                "render_mode='human' opens a window and needs a display, but DISPLAY and "
                "WAYLAND_DISPLAY are unset; use render_mode='rgb_array' (offscreen, with "
                f"MUJOCO_GL={os.environ.get('MUJOCO_GL', 'egl')!s})"
            )
        return super().render()

    # ------------------------------------------------------------------ pickling
    def __getstate__(self) -> dict[str, Any]:
        """EzPickle's constructor arguments plus the episode (RNG, MuJoCo state, parameter)."""
        state = dict(utils.EzPickle.__getstate__(self))
        mj_state = None
        if self._last_obs is not None:
            spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
            mj_state = np.empty(mujoco.mj_stateSize(self.model, spec))
            mujoco.mj_getState(self.model, self.data, mj_state, spec)
        state["_hp_episode"] = {
            "np_random": self._np_random,
            "np_random_seed": self._np_random_seed,
            "hidden_params": dict(self.hidden_params),
            "target": self.target.copy(),
            "last_obs": self._last_obs,
            "last_reward_terms": self._last_reward_terms,
            "physics_error": self._physics_error,
            "mj_state": mj_state,
        }
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        episode = state.pop("_hp_episode", None)
        utils.EzPickle.__setstate__(self, state)
        if episode is None:
            return
        self._np_random = episode["np_random"]
        self._np_random_seed = episode["np_random_seed"]
        self.hidden_params = episode["hidden_params"]
        self.target = episode["target"]
        self._last_obs = episode["last_obs"]
        self._last_reward_terms = episode["last_reward_terms"]
        self._physics_error = episode["physics_error"]
        if episode["mj_state"] is not None:
            strength = self.hidden_params["torque_strength"]
            self.model.actuator_gear[:, 0] = self._base_gear * strength
            spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
            mujoco.mj_setState(self.model, self.data, episode["mj_state"], spec)
            mujoco.mj_forward(self.model, self.data)
