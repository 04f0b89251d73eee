"""``check_hidden_param_env``: the hidden-parameter contract, checked on any env.

In the spirit of Gymnasium's ``check_env``: it runs the contract that the pipeline and the
analysis rely on and raises an ``AssertionError`` naming the first part that is missing.
"""

from __future__ import annotations

import pickle
from typing import Any

import gymnasium as gym
import numpy as np

from gym_hp_envs.core.initial_state import INITIAL_STATE_KEY
from gym_hp_envs.core.prior import HiddenParamPrior

__all__ = ["check_hidden_param_env"]

#: Where the contract is described (the error messages point there).
CONTRACT_DOCS = "the docs' 'The hidden-parameter contract' (docs/guide/environments.md)"


def _fail(env: gym.Env, what: str) -> None:
    raise AssertionError(f"{env.unwrapped.__class__.__name__}: {what} ({CONTRACT_DOCS})")


def _prior(env: gym.Env) -> HiddenParamPrior:
    try:
        prior = env.get_wrapper_attr("hidden_param_prior")
    except AttributeError:
        prior = None
    if not isinstance(prior, HiddenParamPrior):
        _fail(
            env,
            "it has no hidden_param_prior attribute (a gym_hp_envs.HiddenParamPrior), which the "
            f"pipeline reads; got {type(prior).__name__}. Wrap it: gym_hp_envs.HiddenParams(env, "
            "{'mass': gym_hp_envs.Uniform(0.5, 2.0, target='m')})",
        )
    return prior


def _params(env: gym.Env, info: Any, prior: HiddenParamPrior, where: str) -> dict[str, float]:
    if not isinstance(info, dict) or not isinstance(info.get("hidden_params"), dict):
        _fail(env, f"{where} returns no info['hidden_params'] dict")
    params = info["hidden_params"]
    if list(params) != list(prior.names):
        _fail(env, f"{where}'s info['hidden_params'] has {list(params)}, its prior {prior.names}")
    for name, value in params.items():
        if not isinstance(value, float | np.floating) or not np.isfinite(value):
            _fail(env, f"{where}'s info['hidden_params'][{name!r}] = {value!r} is not a float")
    return dict(params)


def _in_prior(env: gym.Env, params: dict[str, float], prior: HiddenParamPrior) -> None:
    for name, value in params.items():
        low, high = prior.bounds(name)
        inside = (
            value in prior.values(name) if prior.kind(name) == "discrete" else low <= value <= high
        )
        if not inside:
            _fail(env, f"the drawn {name} = {value!r} lies outside its prior {prior!r}")


def check_hidden_param_env(env: gym.Env, *, seed: int = 0, n_seeds: int = 20) -> None:
    """Check the hidden-parameter contract on ``env`` (a single env, made and not reset yet).

    Checks, in order: the prior (``hidden_param_prior``); ``info["hidden_params"]`` on reset
    and at every step, constant within the episode and inside the prior; the draw, the same
    for the same seed and varying over ``n_seeds`` seeds; ``options={"hidden_params": ...}``
    fixing a value without changing the start (the parameters are drawn before the start);
    an unknown name refused; ``options={"initial_state": obs}`` honoured or refused with an
    error, never ignored; a pickled env continuing identically.

    :param env: the env
    :param seed: the first seed used
    :param n_seeds: seeds over which the draws must vary (a prior of one value: none)
    :raises AssertionError: naming the first part of the contract that is missing
    """
    prior = _prior(env)
    obs, info = env.reset(seed=seed)
    first = _params(env, info, prior, "reset")
    _in_prior(env, first, prior)
    action_space = env.action_space
    action_space.seed(seed)
    actions = [action_space.sample() for _ in range(5)]
    stepped = obs
    for action in actions:
        stepped, _, terminated, truncated, info = env.step(action)
        if _params(env, info, prior, "step") != first:
            _fail(env, "info['hidden_params'] changes within an episode")
        if terminated or truncated:
            break
    again, info = env.reset(seed=seed)
    if _params(env, info, prior, "reset") != first or not np.array_equal(again, obs):
        _fail(env, f"reset(seed={seed}) twice gives different parameters or observations")
    draws = {
        tuple(_params(env, env.reset(seed=s)[1], prior, "reset").values())
        for s in range(seed, seed + n_seeds)
    }
    single = all(prior.bounds(n)[0] == prior.bounds(n)[1] for n in prior.names)
    if len(draws) == 1 and not single:
        _fail(env, f"{n_seeds} seeds all draw the same parameters {first}")
    if prior.names:  # an env with no varying parameter has nothing to fix
        _check_override(env, prior, seed, obs)
    _check_initial_state(env, seed, np.asarray(stepped))
    clone = pickle.loads(pickle.dumps(env))
    a, _ = env.reset(seed=seed + 1)
    b, _ = clone.reset(seed=seed + 1)
    if not np.array_equal(a, b):
        _fail(env, "a pickled copy does not reset like the env")
    clone.close()


def _check_override(env: gym.Env, prior: HiddenParamPrior, seed: int, obs: Any) -> None:
    """``options={"hidden_params": ...}`` fixes a value without changing the start ``obs`` of
    ``reset(seed=seed)``; an unknown name is refused."""
    name = prior.names[0]
    low, high = prior.bounds(name)
    fixed = float(low + 0.37 * (high - low))
    obs_fixed, info = env.reset(seed=seed, options={"hidden_params": {name: fixed}})
    if _params(env, info, prior, "reset")[name] != fixed:
        _fail(env, "reset(options={'hidden_params': {...}}) does not fix the value")
    if not np.array_equal(obs_fixed, obs):
        _fail(
            env,
            "fixing a hidden parameter changes the start state: draw the parameters before "
            "the start (the same stream either way)",
        )
    try:
        env.reset(seed=seed, options={"hidden_params": {"not_a_parameter": 1.0}})
    except (ValueError, KeyError):
        pass
    else:
        _fail(env, "reset accepts an unknown hidden parameter name without an error")


def _check_initial_state(env: gym.Env, seed: int, target: np.ndarray) -> None:
    """``initial_state`` honoured (the observation comes back) or refused, never ignored."""
    try:
        obs, _ = env.reset(seed=seed + 1, options={INITIAL_STATE_KEY: target})
    except (ValueError, TypeError, NotImplementedError):
        return  # refused, with an error: allowed
    if not np.allclose(np.asarray(obs, dtype=np.float64), target, rtol=1e-5, atol=1e-5):
        _fail(
            env,
            "reset(options={'initial_state': obs}) ignores the option (it returned another "
            "observation); honour it or raise an error",
        )
