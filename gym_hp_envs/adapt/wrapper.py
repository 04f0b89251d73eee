"""``HiddenParams``: the hidden-parameter contract for any Gymnasium env."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding

from gym_hp_envs.adapt.params import HiddenParam, prior_of
from gym_hp_envs.adapt.start_states import (
    StartStateSetter,
    observation_names_of,
    start_state_setter,
)
from gym_hp_envs.adapt.targets import Targets
from gym_hp_envs.core.checks import prior_kwarg
from gym_hp_envs.core.initial_state import INITIAL_STATE_KEY, initial_state_option
from gym_hp_envs.core.observation_metadata import OBSERVATION_NAMES_KEY

__all__ = ["HiddenParams"]

#: ``apply(env, params)``: write the episode's parameters into the unwrapped ``env``.
Apply = Callable[[Any, Mapping[str, float]], None]
#: The options the wrapper takes (the rest go to the env).
OWN_OPTIONS = ("hidden_params", INITIAL_STATE_KEY)


class HiddenParams(gym.Wrapper):
    """Give any env the hidden-parameter contract of ``gym_hp_envs``.

    At every reset the parameters are drawn from the env's seeded generator, before the env
    draws its start state, and written into the env (:mod:`gym_hp_envs.adapt.params` lists
    the targets: MuJoCo model fields by name, env attributes); the originals are written back
    first, so nothing leaks between episodes. ``info["hidden_params"]`` holds the true values
    on reset and at every step; ``reset(options={"hidden_params": {...}})`` fixes some for one
    episode; ``reset(options={"initial_state": obs})`` starts from an observation where the
    env's state can be read from one (else it raises, never ignores it).

    >>> import gymnasium as gym
    >>> from gym_hp_envs import HiddenParams, Uniform
    >>> env = HiddenParams(gym.make("Pendulum-v1"), {"mass": Uniform(0.5, 2.0, target="m")})
    >>> obs, info = env.reset(seed=0)
    >>> sorted(info["hidden_params"])
    ['mass']

    :param env: the env (``gym.make(...)`` or an env instance)
    :param params: the hidden parameters by name: :class:`~gym_hp_envs.Uniform` or
        :class:`~gym_hp_envs.Choice`, each with its ``target`` and ``scale``
    :param apply: ``apply(env, params)`` writes the parameters into ``env.unwrapped`` itself
        (the targets are then not used; restoring between episodes is its job)
    :param initial_state: ``setter(env, obs) -> obs`` for ``options["initial_state"]``, for an
        env the wrapper cannot set from an observation
    :param hidden_param_values: discrete sets that replace the parameters' priors, by name
    :param hidden_param_range: ``(low, high)`` ranges that replace them, by name
    :param observation_names: the observation entries' names (default: known ones, else
        ``obs[i]``)
    """

    def __init__(
        self,
        env: gym.Env,
        params: Mapping[str, HiddenParam],
        *,
        apply: Apply | None = None,
        initial_state: StartStateSetter | None = None,
        hidden_param_values: Mapping[str, Sequence[float]] | None = None,
        hidden_param_range: Mapping[str, tuple[float, float]] | None = None,
        observation_names: Sequence[str] | None = None,
    ) -> None:
        super().__init__(env)
        if apply is not None and not callable(apply):
            raise TypeError(f"apply must be a callable apply(env, params), got {apply!r}")
        self.hidden_param_prior = prior_of(params, hidden_param_values, hidden_param_range)
        #: The prior that ``reset()`` draws from (the same one).
        self.param_prior = self.hidden_param_prior
        self._apply = apply
        self._targets = None if apply is not None else Targets(env.unwrapped, params)
        prior = self.hidden_param_prior
        if self._targets is not None:
            for name in prior.names:  # the prior's ends or values, against the physics
                discrete = prior.kind(name) == "discrete"
                ends = prior.values(name) if discrete else np.asarray(prior.bounds(name))
                field = prior_kwarg(name, hidden_param_values, hidden_param_range, "params")
                self._targets.check({name: ends}, field)
        self._set_state = initial_state or start_state_setter(env.unwrapped)
        names = observation_names or observation_names_of(env.unwrapped)
        self.metadata = dict(env.metadata)
        if names is not None:
            self.metadata[OBSERVATION_NAMES_KEY] = tuple(names)
        self.hidden_params: dict[str, float] = {}

    def _check(self, override: Mapping[str, Any]) -> None:
        if self._targets is not None:
            self._targets.check(override, "options['hidden_params']")

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Draw and apply the episode's parameters, then reset the env.

        :param seed: seeds the env's generator (as ``Env.reset`` does) before the draw
        :param options: ``"hidden_params"`` and ``"initial_state"`` are the wrapper's; the
            others go to the env
        :return: the observation and the env's info with ``"hidden_params"``
        """
        initial = initial_state_option(options, self.observation_space)
        if initial is not None and self._set_state is None:
            raise ValueError(
                f"options['initial_state']: {type(self.env.unwrapped).__name__}'s state cannot "
                "be set from an observation here; give HiddenParams(..., initial_state=setter), "
                "setter(env, obs) -> obs"
            )
        unwrapped = self.env.unwrapped
        if seed is not None:  # what Env.reset(seed=seed) does, before the draw
            unwrapped._np_random, unwrapped._np_random_seed = seeding.np_random(seed)
        params = self.hidden_param_prior.draw(self.np_random, options, self._check)
        if self._apply is not None:
            self._apply(unwrapped, dict(params))
        else:
            assert self._targets is not None
            self._targets.apply(params)
        rest = {k: v for k, v in (options or {}).items() if k not in OWN_OPTIONS}
        obs, info = self.env.reset(options=rest or None)
        if initial is not None:
            obs = self._start_from(initial)
        self.hidden_params = params
        return obs, {**info, "hidden_params": dict(params)}

    def _start_from(self, initial: np.ndarray) -> Any:
        """Set the state whose observation is ``initial``; raise if the env gives another."""
        assert self._set_state is not None  # reset refused initial_state without a setter
        obs = self._set_state(self.env.unwrapped, initial)
        got = np.asarray(obs, dtype=np.float64)
        if got.shape != initial.shape or not np.allclose(got, initial, rtol=1e-6, atol=1e-6):
            raise ValueError(
                f"options['initial_state']: {type(self.env.unwrapped).__name__} cannot start "
                f"from {initial.tolist()}: setting its state gave the observation "
                f"{got.tolist()} (an observation that does not fix its state, or clipped)"
            )
        return np.asarray(obs, dtype=self.observation_space.dtype)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = {**info, "hidden_params": dict(self.hidden_params)}
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        if self._targets is not None:
            self._targets.restore()
        super().close()
