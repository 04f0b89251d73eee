"""``reset(options={"initial_state": obs})`` for wrapped envs: the state an observation fixes.

A setter takes the unwrapped env, just reset, and an observation, puts the env in the state
that gives it and returns the env's observation there. Known: Gymnasium's Pendulum, CartPole,
Acrobot and MountainCarContinuous, and the MuJoCo envs whose observation is their joint
positions (without the leading ones they exclude) and velocities (Hopper, HalfCheetah,
Walker2d, Swimmer, InvertedPendulum, ...). Other envs get ``None``: the wrapper refuses the
option, unless it is given a setter of its own.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["StartStateSetter", "observation_names_of", "start_state_setter"]

#: ``setter(env, obs) -> obs``: put the unwrapped ``env`` in the state whose observation is
#: ``obs`` and return its observation there.
StartStateSetter = Callable[[Any, np.ndarray], np.ndarray]


def _pendulum(env: Any, obs: np.ndarray) -> np.ndarray:
    env.state = np.array([np.arctan2(obs[1], obs[0]), obs[2]])
    return env._get_obs()


def _cartpole(env: Any, obs: np.ndarray) -> np.ndarray:
    env.state = np.array(obs, dtype=np.float64)
    return np.array(env.state, dtype=np.float32)


def _acrobot(env: Any, obs: np.ndarray) -> np.ndarray:
    env.state = np.array([np.arctan2(obs[1], obs[0]), np.arctan2(obs[3], obs[2]), obs[4], obs[5]])
    return env._get_ob()


CLASSIC_SETTERS: dict[str, StartStateSetter] = {
    "PendulumEnv": _pendulum,
    "CartPoleEnv": _cartpole,
    "AcrobotEnv": _acrobot,
    "Continuous_MountainCarEnv": _cartpole,  # the observation is the state (position, speed)
}
#: Their observation entries' names.
CLASSIC_NAMES = {
    "PendulumEnv": ("cos angle", "sin angle", "angular velocity"),
    "CartPoleEnv": ("cart position", "cart velocity", "pole angle", "pole angular velocity"),
    "AcrobotEnv": (
        "cos angle 1",
        "sin angle 1",
        "cos angle 2",
        "sin angle 2",
        "angular velocity 1",
        "angular velocity 2",
    ),
    "Continuous_MountainCarEnv": ("position", "velocity"),
}


def _mujoco_excluded(env: Any) -> int | None:
    """How many leading joint positions a MuJoCo env's observation leaves out, or ``None``
    when its observation is not (some of) its positions and all its velocities."""
    model = getattr(env, "model", None)
    if model is None or not hasattr(env, "set_state") or not hasattr(env, "_get_obs"):
        return None
    size = int(np.prod(env.observation_space.shape))
    excluded = model.nq + model.nv - size
    return excluded if 0 <= excluded <= 2 else None


def _mujoco(env: Any, obs: np.ndarray) -> np.ndarray:
    excluded = _mujoco_excluded(env)
    qpos = env.data.qpos.copy()
    qpos[excluded:] = obs[: env.model.nq - excluded]
    env.set_state(qpos, np.asarray(obs[env.model.nq - excluded :], dtype=np.float64))
    return env._get_obs()


def start_state_setter(env: Any) -> StartStateSetter | None:
    """The setter of the unwrapped ``env``, or ``None`` when its state cannot be read from an
    observation here."""
    if type(env).__name__ in CLASSIC_SETTERS:
        return CLASSIC_SETTERS[type(env).__name__]
    return _mujoco if _mujoco_excluded(env) is not None else None


def observation_names_of(env: Any) -> tuple[str, ...] | None:
    """The names of the unwrapped ``env``'s observation entries where they are known: the
    classic-control envs', and a MuJoCo env's joints (position, then velocity)."""
    if type(env).__name__ in CLASSIC_NAMES:
        return CLASSIC_NAMES[type(env).__name__]
    excluded = _mujoco_excluded(env)
    if excluded is None:
        return None
    import mujoco

    model = env.model
    positions: list[str] = []
    velocities: list[str] = []
    for joint in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, joint) or f"joint{joint}"
        n_pos, n_vel = {0: (7, 6), 1: (4, 3)}.get(int(model.jnt_type[joint]), (1, 1))
        positions += [name] if n_pos == 1 else [f"{name} {i}" for i in range(n_pos)]
        velocities += (
            [f"{name} velocity"] if n_vel == 1 else [f"{name} velocity {i}" for i in range(n_vel)]
        )
    return tuple(positions[excluded:] + velocities)
