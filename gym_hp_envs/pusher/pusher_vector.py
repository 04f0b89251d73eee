"""The native vector version of HP-Pusher-v0: sub-envs stepped in a loop, batched rollouts."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import mujoco.rollout
import numpy as np
from gymnasium.vector import VectorEnv

from gym_hp_envs.core.autoreset import NextStepAutoreset, vector_metadata
from gym_hp_envs.core.checks import check_can_render, check_render_mode, check_reset
from gym_hp_envs.core.initial_state import initial_state_option
from gym_hp_envs.core.observation_metadata import OBSERVATION_NAMES_KEY, OBSERVATION_UNITS_KEY
from gym_hp_envs.pusher.pusher import (  # DEFAULT_HIDDEN_PARAM_VALUES: the 0.1 path gave it
    _FULLPHYSICS,
    _MJ_MAXVAL,
    _OBS_DIM,
    DEFAULT_HIDDEN_PARAM_VALUES,  # noqa: F401
    OBSERVATION_NAMES,
    OBSERVATION_UNITS,
    HPPusherEnv,
    _observations,
    check_initial_observations,
    pusher_prior,
)

__all__ = ["HPPusherVectorEnv"]


class HPPusherVectorEnv(NextStepAutoreset, VectorEnv):
    """A native vector version of :class:`HPPusherEnv`, with batched open-loop rollouts.

    Holds ``num_envs`` :class:`HPPusherEnv` instances (attribute ``envs``, one ``MjModel`` and
    ``MjData`` each, the model's gear scaled by that sub-env's torque strength) and steps them
    in a loop: each sub-env gives exactly what the single env gives with the same seed, torque
    strength and actions. The torque strengths are drawn from the vector env's ``np_random`` at
    ``reset()`` and at each sub-env's autoreset (``AutoresetMode.NEXT_STEP``: the step after an
    episode ends resets that sub-env, ignores its action and returns reward 0); at ``reset()``
    each sub-env's own ``np_random`` (its start states) is seeded from the vector env's
    ``np_random`` as well (the seeds are in ``sub_env_seeds``).

    ``info["hidden_params"]`` is ``{"torque_strength": float64 array of shape (num_envs,)}`` on
    reset and at every step, and ``info["physics_error"]`` a bool array at every step;
    ``reset(options={"hidden_params": {"torque_strength": s}})`` with ``s`` a scalar or an
    array of shape ``(num_envs,)`` fixes the values for the episodes that this reset starts.

    :meth:`rollout_open_loop` runs open-loop action sequences for all sub-envs at once with
    ``mujoco.rollout``, and gives the same trajectories as stepping. It uses
    ``min(os.cpu_count(), num_envs)`` threads; when that is 1 (one CPU or one sub-env) it runs
    in the calling thread, with no thread pool.

    ``render()`` returns one frame per sub-env (a tuple, like Gymnasium's vector envs), and
    ``metadata`` names the observation entries as the single env's.

    :param num_envs: the number of sub-environments.
    :param max_episode_steps: episodes are truncated after this many steps.
    :param render_mode: ``None`` or ``"rgb_array"`` (one frame per sub-env).
    :param hidden_param_values: discrete value sets that replace the default prior, by name.
    :param hidden_param_range: continuous ``(low, high)`` ranges that replace the default prior.
    :param env_kwargs: further keyword arguments of :class:`HPPusherEnv` (``frame_skip``,
        reward weights, ``width``, ...).
    """

    #: Gymnasium's convention: a plain class-level dict.
    metadata: dict[str, Any] = vector_metadata(
        50, **{OBSERVATION_NAMES_KEY: OBSERVATION_NAMES, OBSERVATION_UNITS_KEY: OBSERVATION_UNITS}
    )
    #: Sub-envs per batch that ``sb3_hiddenparam.collect_trajectories`` builds by default:
    #: building a sub-env (an ``MjModel`` copy and an ``MjData``) costs more than a larger
    #: ``mujoco.rollout`` batch saves beyond this size (measured in ``docs/environments.md``).
    preferred_num_envs: int = 256

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = 100,
        render_mode: str | None = None,
        *,
        hidden_param_values: Mapping[str, Sequence[float]] | None = None,
        hidden_param_range: Mapping[str, tuple[float, float]] | None = None,
        **env_kwargs: Any,
    ) -> None:
        self._check_sizes(num_envs, max_episode_steps)
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.hidden_param_prior = pusher_prior(hidden_param_values, hidden_param_range)
        self.param_prior = self.hidden_param_prior
        self.render_mode = render_mode
        self.envs = [
            HPPusherEnv(
                hidden_param_values=hidden_param_values,
                hidden_param_range=hidden_param_range,
                render_mode=render_mode,
                **env_kwargs,
            )
            for _ in range(self.num_envs)
        ]
        first = self.envs[0]
        self.frame_skip: int = first.frame_skip
        self.dt: float = first.dt
        self.metadata = {**type(self).metadata, "render_fps": first.metadata["render_fps"]}
        self._set_spaces(first.observation_space, first.action_space)

        n = self.num_envs
        self.hidden_params: dict[str, np.ndarray] = {}
        #: The seeds of the sub-envs' ``np_random`` at the last ``reset()``.
        self.sub_env_seeds = np.zeros(n, dtype=np.int64)
        self._begin_episodes()
        self._is_reset = False
        self._act_dim = int(first.model.nu)
        self._action_shape = (n, self._act_dim)
        model = first.model
        self._qpos_slice = slice(
            mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME),
            mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME | mujoco.mjtState.mjSTATE_QPOS),
        )
        self._qvel_slice = slice(self._qpos_slice.stop, self._qpos_slice.stop + model.nv)
        self._nstate = mujoco.mj_stateSize(model, _FULLPHYSICS)
        self._rollout: mujoco.rollout.Rollout | None = None
        self._rollout_data: list[mujoco.MjData] = []

    # ------------------------------------------------------------------ helpers
    def _check_actions(self, actions: Any, shape: tuple[int, ...]) -> np.ndarray:
        """Return ``actions`` as a float array of ``shape`` or raise a ``ValueError``."""
        a = actions if type(actions) is np.ndarray else np.asarray(actions)
        if a.shape != shape:
            raise ValueError(f"actions must have shape {shape}, got shape {a.shape}")
        if a.dtype.kind not in "iuf":
            raise ValueError(f"actions must hold real numbers, got an array of dtype {a.dtype}")
        return a

    def _info(self, physics_error: np.ndarray | None = None) -> dict[str, Any]:
        """The info dict, with copies of the current hidden parameters (and the physics
        errors of a step)."""
        info = super()._info()
        if physics_error is not None:
            info["physics_error"] = physics_error
        return info

    def _reset_sub_env(
        self, i: int, seed: int | None, initial_state: np.ndarray | None = None
    ) -> None:
        """Reset sub-env ``i`` with its current hidden parameters (and a start observation)."""
        params = {name: float(v[i]) for name, v in self.hidden_params.items()}
        options: dict[str, Any] = {"hidden_params": params}
        if initial_state is not None:
            options["initial_state"] = initial_state
        self.envs[i].reset(seed=seed, options=options)

    def _observations(self) -> np.ndarray:
        """The sub-envs' current observations, float32 ``(num_envs, 12)``."""
        return np.stack([env._last_obs for env in self.envs])  # type: ignore[misc]

    def _start_episodes(self, idx: np.ndarray, params: dict[str, np.ndarray]) -> None:
        """Reset the sub-envs ``idx`` (autoreset) with the parameters drawn for them."""
        for name, values in params.items():
            self.hidden_params[name][idx] = values
        for i in idx:
            self._reset_sub_env(int(i), None)

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env, drawing new torque strengths and sub-env seeds.

        :param seed: the seed of ``np_random``.
        :param options: ``{"hidden_params": {"torque_strength": s}}`` with ``s`` a scalar or an
            array of shape ``(num_envs,)`` fixes the values for these episodes;
            ``{"initial_state": obs}``, shape ``(num_envs, 12)`` or ``(12,)``, starts them from
            the observations ``obs`` (as the single env's option).
        :return: the observations, shape ``(num_envs, 12)``, and ``{"hidden_params": {...}}``.
        """
        initial = initial_state_option(
            options, self.single_observation_space, self.num_envs, check_initial_observations
        )
        super().reset(seed=seed)
        self.hidden_params = self.param_prior.draw_batch(self.np_random, self.num_envs, options)
        self.sub_env_seeds = self.np_random.integers(2**32, size=self.num_envs, dtype=np.int64)
        for i in range(self.num_envs):
            row = None if initial is None else initial[i]
            self._reset_sub_env(i, int(self.sub_env_seeds[i]), row)
        self._begin_episodes()
        self._is_reset = True
        return self._observations(), self._info()

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = self._check_actions(actions, self._action_shape)
        check_reset(self._is_reset, vector=True)
        n = self.num_envs
        reward = np.zeros(n, dtype=np.float64)
        terminated = np.zeros(n, dtype=np.bool_)
        physics_error = np.zeros(n, dtype=np.bool_)
        for i, env in enumerate(self.envs):
            if self.prev_done[i]:
                continue  # restarted by _end_step (each sub-env has its own np_random)
            _, reward[i], terminated[i], _, info = env.step(a[i])
            physics_error[i] = info["physics_error"]
        truncated = self._end_step(reward, terminated)
        return self._observations(), reward, terminated, truncated, self._info(physics_error)

    def rollout_open_loop(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply open-loop action sequences to all sub-envs at once, with ``mujoco.rollout``.

        From the sub-envs' current states (e.g. right after ``reset()``), apply ``actions``
        without autoresets, each action for ``frame_skip`` MuJoCo steps, batched over the
        sub-envs and multi-threaded. The observations are those that ``step()`` would give
        with the same actions (bit for bit). After a physics error the observation stays at the
        last valid one and ``terminated`` stays ``True``; past the time limit ``truncated``
        stays ``True`` (the steps are still simulated). Afterwards the sub-envs hold their final
        states: a following ``step()`` continues from there (and autoresets the sub-envs whose
        episode ended at the last step).

        :param actions: shape ``(num_envs, T, 2)``, the actions of each sub-env.
        :return: ``(observations, terminated, truncated)``: float32 ``(num_envs, T + 1, 12)``
            (index 0 is the current observation), bool ``(num_envs, T)`` (physics error) and
            bool ``(num_envs, T)`` (``max_episode_steps`` reached).
        :raises ValueError: on actions of the wrong shape or non-finite actions, or if a
            sub-env's episode ended at the last ``step()`` (call ``reset()`` or ``step()``).
        """
        check_reset(self._is_reset, "rollout_open_loop", vector=True)
        a = np.asarray(actions)
        n, act_dim = self.num_envs, self._act_dim
        if a.ndim != 3 or a.shape[0] != n or a.shape[2] != act_dim:
            raise ValueError(
                f"actions must have shape ({n}, T, {act_dim}) (num_envs, steps, action), "
                f"got shape {a.shape}"
            )
        if a.dtype.kind not in "iuf":
            raise ValueError(f"actions must hold real numbers, got an array of dtype {a.dtype}")
        if not np.all(np.isfinite(a)):
            raise ValueError("actions must be finite, got NaN or infinite values")
        if self.prev_done.any():
            raise ValueError(
                f"sub-envs {np.flatnonzero(self.prev_done).tolist()} ended their episode at the "
                "last step(); call reset(), or step() to autoreset them, before "
                "rollout_open_loop()"
            )
        horizon = a.shape[1]
        observations = np.empty((n, horizon + 1, _OBS_DIM), dtype=np.float32)
        for i, env in enumerate(self.envs):
            assert env._last_obs is not None
            observations[i, 0] = env._last_obs
        terminated = np.zeros((n, horizon), dtype=np.bool_)
        truncated = self.steps[:, None] + np.arange(1, horizon + 1) >= self.max_episode_steps
        if horizon == 0:
            return observations, terminated, truncated

        fs = self.frame_skip
        nsub = horizon * fs
        control = np.empty((n, nsub + 1, act_dim), dtype=np.float64)
        control[:, :nsub] = np.repeat(a, fs, axis=1)
        control[:, nsub] = control[:, nsub - 1]  # one more step shows a warning in the last one
        initial_state = np.empty((n, self._nstate), dtype=np.float64)
        for i, env in enumerate(self.envs):
            mujoco.mj_getState(env.model, env.data, initial_state[i], _FULLPHYSICS)
        state, _ = self._get_rollout().rollout(
            [env.model for env in self.envs], self._rollout_data, initial_state, control
        )

        # A MuJoCo warning stops mujoco.rollout: the states after it repeat (time stands still).
        time = state[:, :, 0]
        warned = (time[:, 1:] == time[:, :-1]).reshape(n, horizon, fs).any(axis=2)
        end_state = state[:, fs - 1 : nsub : fs]
        qpos = end_state[..., self._qpos_slice]
        qvel = end_state[..., self._qvel_slice]
        bad = ~(
            np.all(np.abs(qpos) <= _MJ_MAXVAL, axis=2) & np.all(np.abs(qvel) <= _MJ_MAXVAL, axis=2)
        )
        np.logical_or.accumulate(warned | bad, axis=1, out=terminated)
        targets = np.stack([env.target for env in self.envs])
        observations[:, 1:] = _observations(qpos, qvel, targets[:, None, :])

        for i, env in enumerate(self.envs):
            mujoco.mj_setState(env.model, env.data, state[i, nsub - 1], _FULLPHYSICS)
            env.data.ctrl[:] = control[i, nsub - 1]
            mujoco.mj_forward(env.model, env.data)
            if not terminated[i, -1]:
                env._set_episode_state(observations[i, -1], qpos[i, -1])
                continue
            # hold the last valid observation (and reward terms), as step() does
            first = int(np.argmax(terminated[i]))
            observations[i, first + 1 :] = observations[i, first]
            last_valid = qpos[i, first - 1] if first > 0 else None
            env._set_episode_state(observations[i, -1], last_valid, physics_error=True)
        self.steps += horizon
        self._set_done(terminated[:, -1] | truncated[:, -1])
        return observations, terminated, truncated

    def _get_rollout(self) -> mujoco.rollout.Rollout:
        """The persistent ``mujoco.rollout.Rollout`` thread pool, created on first use."""
        if self._rollout is None:
            nthread = min(os.cpu_count() or 1, self.num_envs)
            self._rollout = mujoco.rollout.Rollout(nthread=nthread if nthread > 1 else 0)
            self._rollout_data = [mujoco.MjData(self.envs[0].model) for _ in range(nthread)]
        return self._rollout

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Render every sub-env.

        :return: one RGB frame per sub-env, or ``None`` without a render mode.
        """
        if not check_can_render("HP-Pusher-v0", self.render_mode, self._is_reset, vector=True):
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        """Close the sub-envs' renderers and the rollout thread pool."""
        for env in self.envs:
            env.close()
        if self._rollout is not None:
            self._rollout.close()
            self._rollout = None
            self._rollout_data = []

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_rollout"] = None  # a thread pool: rebuilt on first use
        state["_rollout_data"] = []
        return state
