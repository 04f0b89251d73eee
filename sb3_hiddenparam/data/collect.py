"""collect_trajectories: seeded, vectorised data collection from any Gymnasium env id."""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable, Mapping
from typing import Any, cast

import gymnasium as gym
import numpy as np
import pandas as pd
from gymnasium import spaces
from tqdm.auto import tqdm

from sb3_hiddenparam.common import check_bool, check_float, check_int
from sb3_hiddenparam.data.dataset import TrajectoryDataset

#: Largest number of sub-envs stepped together (unless the vector env prefers fewer).
MAX_NUM_ENVS = 1024
#: The collection policy of ``collect_trajectories``, the evaluation and the pipeline alike.
DEFAULT_POLICY = "sticky"
#: The ``"sticky"`` policy's chance of repeating the previous action, everywhere by default.
DEFAULT_HOLD_PROBABILITY = 0.8


def default_num_envs(env_id: str, n_trajectories: int) -> int:
    """
    Sub-envs per batch: ``min(n_trajectories, cap)``, the cap being :data:`MAX_NUM_ENVS` or the
    registered vector env class's ``preferred_num_envs`` (an env whose sub-envs are costly to
    build, such as MuJoCo ones, can ask for smaller batches).

    :param env_id: a registered env id
    :param n_trajectories: trajectories to collect
    :return: the number of sub-envs
    """
    cap = MAX_NUM_ENVS
    try:
        # "module:EnvId" as in gym.make: import the module, then look the id up
        module, _, name = env_id.rpartition(":")
        if module:
            importlib.import_module(module)
        entry_point: Any = gym.spec(name).vector_entry_point
        if isinstance(entry_point, str):
            entry_point = gym.envs.registration.load_env_creator(entry_point)
        preferred = getattr(entry_point, "preferred_num_envs", None)
        if isinstance(preferred, int) and preferred >= 1:
            cap = min(cap, preferred)
    except (gym.error.Error, ModuleNotFoundError, AttributeError, ValueError):
        pass  # an unknown id is reported by gym.make_vec with the usual message
    return min(n_trajectories, cap)


def make_policy(
    policy: str | Callable[..., Any] | Any, action_space: spaces.Space, *, hold_probability: float
) -> Callable[[np.ndarray, np.random.Generator, np.ndarray | None], np.ndarray]:
    """
    Turn a policy description into ``act(observations, rng, previous_actions) -> actions``.

    :param policy: ``"random"`` (i.i.d. uniform actions), ``"sticky"`` (uniform actions, each
        kept for the next step with probability ``hold_probability``), a callable
        ``policy(observations, rng) -> actions`` or an SB3 model (anything with ``predict``)
    :param action_space: the single-env action space
    :param hold_probability: for ``"sticky"``: chance of repeating the previous action
    :return: the batched policy
    """

    def sample(n: int, rng: np.random.Generator) -> np.ndarray:
        if isinstance(action_space, spaces.Discrete):
            return action_space.start + rng.integers(0, action_space.n, size=n)
        if isinstance(action_space, spaces.Box):
            low = np.where(np.isfinite(action_space.low), action_space.low, -1.0)
            high = np.where(np.isfinite(action_space.high), action_space.high, 1.0)
            return rng.uniform(low, high, size=(n, *action_space.shape)).astype(action_space.dtype)
        raise TypeError(f"random policies need a Discrete or Box action space, got {action_space}")

    if isinstance(policy, str):
        if policy == "random":
            return lambda obs, rng, previous: sample(len(obs), rng)
        if policy == "sticky":
            check_float(hold_probability, "hold_probability", low=0.0, high=1.0, high_open=True)

            def sticky(obs: np.ndarray, rng: np.random.Generator, previous: Any) -> np.ndarray:
                fresh = sample(len(obs), rng)
                if previous is None:
                    return fresh
                hold = rng.random(len(obs)) < hold_probability
                return np.where(hold.reshape(-1, *([1] * (fresh.ndim - 1))), previous, fresh)

            return sticky
        raise ValueError(
            f"policy must be 'random', 'sticky', a callable or an SB3 model, got {policy!r}"
        )
    if hasattr(policy, "predict"):
        return lambda obs, rng, previous: np.asarray(policy.predict(obs, deterministic=False)[0])
    if callable(policy):
        return lambda obs, rng, previous: np.asarray(policy(obs, rng))
    raise TypeError(
        f"policy must be a string, a callable or an SB3 model, got {type(policy).__name__}"
    )


def _hidden_params_from_info(info: Mapping[str, Any], num_envs: int) -> dict[str, np.ndarray]:
    params = info.get("hidden_params", {})
    out = {}
    for name, value in params.items():
        if name.startswith("_"):  # SyncVectorEnv's "present" masks
            continue
        out[name] = np.broadcast_to(np.asarray(value, dtype=np.float64), (num_envs,)).copy()
    return out


class HiddenParamsNotTaken(ValueError):
    """An env did not set the hidden parameters that ``collect_trajectories(hidden_params=...)``
    gave its resets (``reset(options={"hidden_params": ...})``)."""


def _check_given_params(hidden_params: Any, n_trajectories: int) -> pd.DataFrame | None:
    """``collect_trajectories``' ``hidden_params`` as a float DataFrame with a row per
    trajectory, or a ``ValueError`` naming what is wrong."""
    if hidden_params is None:
        return None
    if not isinstance(hidden_params, pd.DataFrame):
        raise TypeError(
            "hidden_params must be a pandas DataFrame (one row per trajectory, one column per "
            f"hidden parameter), got {type(hidden_params).__name__}"
        )
    if len(hidden_params) != n_trajectories:
        raise ValueError(
            f"hidden_params must have one row per trajectory ({n_trajectories}), got "
            f"{len(hidden_params)}"
        )
    values = hidden_params.reset_index(drop=True).astype(np.float64)
    if not np.all(np.isfinite(values.to_numpy())):
        raise ValueError("hidden_params must hold finite numbers")
    return values


def _reset_options(given: pd.DataFrame, first: int, num_envs: int) -> dict[str, Any]:
    """The reset options that give sub-envs ``0..num_envs-1`` the parameters of trajectories
    ``first, first + 1, ...`` (the last one repeated past the end): arrays for a native vector
    env, numbers for one sub-env."""
    rows = np.minimum(first + np.arange(num_envs), len(given) - 1)
    values = {name: given[name].to_numpy()[rows] for name in given.columns}
    if num_envs == 1:
        return {"hidden_params": {name: float(v[0]) for name, v in values.items()}}
    return {"hidden_params": values}


def _check_given_taken(
    given: pd.DataFrame, at_reset: Mapping[str, np.ndarray], first: int, count: int, env_id: str
) -> None:
    """Raise a ``ValueError`` unless the env reports the given parameters after the reset."""
    if set(given.columns) != set(at_reset):
        raise ValueError(
            f"hidden_params has the columns {sorted(given.columns)}, but {env_id} reports the "
            f"hidden parameters {sorted(at_reset)}: give a value for each of these"
        )
    for name in given.columns:
        wanted = given[name].to_numpy()[first : first + count]
        if not np.allclose(at_reset[name][:count], wanted, rtol=1e-6, atol=0.0):
            raise HiddenParamsNotTaken(
                f"{env_id} did not take the given hidden_params[{name!r}] at reset (its "
                "reset(options={'hidden_params': ...}) must set them)"
            )


def _check_step_params(
    info: Mapping[str, Any],
    at_reset: Mapping[str, np.ndarray],
    rows: np.ndarray,
    num_envs: int,
    env_id: str,
    step: int,
) -> None:
    """Raise a ``ValueError`` if a step's ``info["hidden_params"]`` disagrees with the reset's
    for the sub-envs ``rows`` still in their first episode (names or values)."""
    if "hidden_params" not in info and not at_reset:
        return
    now = _hidden_params_from_info(info, num_envs)
    if set(now) != set(at_reset):
        raise ValueError(
            f"{env_id} reports hidden parameters {sorted(at_reset)} at reset but {sorted(now)} "
            f"at step {step}; info['hidden_params'] must name the same parameters on reset and "
            "every step"
        )
    for name, values in now.items():
        differ = values[rows] != at_reset[name][rows]
        if differ.any():
            i = int(rows[np.argmax(differ)])
            raise ValueError(
                f"{env_id} changed hidden parameter {name!r} within an episode: "
                f"{at_reset[name][i]!r} at reset, {values[i]!r} at step {step} (sub-env {i}); "
                "a hidden parameter must stay fixed until the episode ends"
            )


def _prior_of(envs: gym.vector.VectorEnv) -> dict | None:
    prior = getattr(envs.unwrapped, "hidden_param_prior", None)
    if prior is None:
        try:
            prior = cast(Any, envs).get_attr("hidden_param_prior")[0]
        except (AttributeError, IndexError):
            return None
    return prior.to_dict() if hasattr(prior, "to_dict") else None


def _declared_observation_facts(
    envs: gym.vector.VectorEnv,
) -> tuple[tuple[str, ...], tuple[float, ...]]:
    """The names and periods that the env declares for its observation entries (``x0``, ...
    and ``0`` if none)."""
    # imported here, not with the module: gym_hp_envs registers its envs on import, which
    # importing sb3_hiddenparam should not do
    from gym_hp_envs import observation_names, observation_periods

    return observation_names(envs), observation_periods(envs)


def _jsonable(value: Any) -> Any:
    try:
        return json.loads(json.dumps(value))
    except TypeError:
        return repr(value)


def _collect_open_loop(
    rollout: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]],
    act: Callable[[np.ndarray, np.random.Generator, np.ndarray | None], np.ndarray],
    obs: np.ndarray,
    rng: np.random.Generator,
    horizon: int,
    obs_block: np.ndarray,
    act_block: np.ndarray,
    count: int,
) -> np.ndarray:
    """Draw a whole open-loop action sequence, roll it out in one call, fill the blocks.

    The policy is called once per step exactly as on the ``step`` path, so the same seed gives
    the same actions. Returns the lengths (first termination or truncation, else ``horizon``).
    """
    sequence = []
    previous = None
    for _ in range(horizon):
        previous = act(obs, rng, previous)
        sequence.append(previous)
    actions = np.stack(sequence, axis=1)  # (num_envs, T, ...)
    observations, terminated, truncated = rollout(actions)
    done = (np.asarray(terminated) | np.asarray(truncated))[:count]
    length = np.where(done.any(axis=1), done.argmax(axis=1) + 1, horizon)
    rows = np.arange(count)
    after = np.arange(horizon + 1)[None, :] > length[:, None]
    final = observations[rows, length][:, None, :]
    obs_block[:] = np.where(after[..., None], final, observations[:count])
    shape = (count, horizon) + (1,) * (act_block.ndim - 2)
    # act_block arrives filled with the padding value; keep it past each length
    act_block[:] = np.where(after[:, 1:].reshape(shape), act_block, actions[:count])
    return length


def collect_trajectories(
    env_id: str,
    n_trajectories: int,
    horizon: int,
    *,
    policy: str | Callable[..., Any] | Any = DEFAULT_POLICY,
    seed: int | None = 0,
    env_kwargs: dict[str, Any] | None = None,
    num_envs: int | None = None,
    hold_probability: float = DEFAULT_HOLD_PROBABILITY,
    use_rollout: bool = True,
    progress_bar: bool = True,
    hidden_params: pd.DataFrame | None = None,
) -> TrajectoryDataset:
    """
    Collect ``n_trajectories`` trajectories of up to ``horizon`` transitions each.

    Uses the env's native vector env when it registers one (``gymnasium.make_vec``), else a
    ``SyncVectorEnv``. Every trajectory starts from a fresh reset, so each one has its own
    hidden-parameter draw; episodes that end early keep their length in ``lengths``.

    :param env_id: a registered Gymnasium id (``"module:Id"`` imports the module first)
    :param n_trajectories: number of trajectories N
    :param horizon: transitions per trajectory T
    :param policy: ``"sticky"`` (the default, as in the pipeline: uniform random actions, each
        repeated at the next step with probability ``hold_probability``), ``"random"`` (i.i.d.
        uniform actions), a callable ``policy(obs, rng)`` or an SB3 model. Evaluate models on
        data from the policy they were trained on: ``evaluate_hidden_param_estimation`` does
        so by default (the world models remember it in ``data_metadata_``)
    :param seed: seed of the env resets and of the policy's randomness (``None``: fresh
        entropy, not reproducible)
    :param env_kwargs: keyword arguments for the env (e.g. ``hidden_param_values``)
    :param num_envs: sub-envs stepped together (default: :func:`default_num_envs`)
    :param hold_probability: for the ``"sticky"`` policy (default 0.8, as in the pipeline)
    :param use_rollout: for open-loop policies (``"random"``, ``"sticky"``), use the vector env's
        batched ``rollout_open_loop(actions)`` when it has one (same trajectories as ``step``)
    :param progress_bar: show a tqdm progress bar
    :param hidden_params: the hidden parameters of each trajectory (one row per trajectory, one
        column per parameter the env reports, e.g. another dataset's ``hidden_params``: the
        same systems run again from other starts), given to every reset as
        ``options={"hidden_params": ...}``; ``None``: drawn from the env's prior. An env that
        does not set them raises :class:`HiddenParamsNotTaken` (a ``ValueError``)
    :return: the dataset, with ``metadata`` recording env id, kwargs, prior, policy and seed,
        and the ``observation_names`` that the env declares (``gym_hp_envs.observation_names``:
        its ``metadata["observation_names"]``; ``x0``, ``x1``, ... for an env without them);
        ``metadata["observation_periods"]`` holds the periods it declares (0: not periodic)
    """
    if not isinstance(env_id, str) or not env_id:
        raise TypeError(f"env_id must be a registered Gymnasium env id, got {env_id!r}")
    n_trajectories = check_int(n_trajectories, "n_trajectories", low=1)
    horizon = check_int(horizon, "horizon", low=1)
    if seed is not None:
        seed = check_int(seed, "seed", low=0)
    if env_kwargs is not None and not isinstance(env_kwargs, Mapping):
        raise TypeError(
            f"env_kwargs must be a dict of env keyword arguments, got {type(env_kwargs).__name__}"
        )
    hold_probability = check_float(
        hold_probability, "hold_probability", low=0.0, high=1.0, high_open=True
    )
    use_rollout = check_bool(use_rollout, "use_rollout")
    progress_bar = check_bool(progress_bar, "progress_bar")
    env_kwargs = dict(env_kwargs or {})
    given = _check_given_params(hidden_params, n_trajectories)
    if num_envs is not None:
        num_envs = check_int(num_envs, "num_envs", low=1)
    num_envs = int(num_envs or default_num_envs(env_id, n_trajectories))
    try:
        envs = gym.make_vec(env_id, num_envs=num_envs, **env_kwargs)
        if given is not None and isinstance(envs, gym.vector.SyncVectorEnv) and num_envs > 1:
            # a SyncVectorEnv gives every sub-env the same options: one sub-env at a time
            envs.close()
            num_envs = 1
            envs = gym.make_vec(env_id, num_envs=1, **env_kwargs)
    except TypeError as error:  # a keyword argument the env does not take
        raise ValueError(
            f"env_kwargs {sorted(env_kwargs)} are not all accepted by {env_id!r}: {error}"
        ) from error
    except (gym.error.Error, ModuleNotFoundError) as error:
        raise ValueError(
            f"unknown or unusable env id {env_id!r}: {error}. Import the package that registers "
            "it (e.g. `import gym_hp_envs`) or pass 'module:EnvId'."
        ) from error
    try:
        single_obs_space = envs.single_observation_space
        single_act_space = envs.single_action_space
        if not isinstance(single_obs_space, spaces.Box) or len(single_obs_space.shape) != 1:
            raise TypeError(
                f"{env_id} must have a 1-D Box observation space, got {single_obs_space}"
            )
        # before collecting: bad names or periods raise ValueError
        names, periods = _declared_observation_facts(envs)
        act = make_policy(policy, single_act_space, hold_probability=hold_probability)
        obs_dim = single_obs_space.shape[0]
        discrete = isinstance(single_act_space, spaces.Discrete)
        act_shape: tuple[int, ...] = (
            () if discrete else cast(tuple[int, ...], single_act_space.shape)
        )
        observations = np.empty((n_trajectories, horizon + 1, obs_dim), dtype=np.float32)
        actions = np.full(  # padding: 0, or the first action of a Discrete space
            (n_trajectories, horizon, *act_shape),
            single_act_space.start if isinstance(single_act_space, spaces.Discrete) else 0,
            dtype=np.int64 if discrete else np.float32,
        )
        lengths = np.full(n_trajectories, horizon, dtype=np.int64)
        hidden: dict[str, np.ndarray] = {}
        seed_sequence = np.random.SeedSequence(seed)
        n_batches = -(-n_trajectories // num_envs)
        reset_seeds = seed_sequence.generate_state(n_batches, dtype=np.uint32)
        rng = np.random.default_rng(seed_sequence.spawn(1)[0])
        rows_all = np.arange(num_envs)
        # open-loop policies on envs with a batched rollout (e.g. mujoco.rollout) skip step()
        rollout = getattr(envs.unwrapped, "rollout_open_loop", None)
        if not (use_rollout and isinstance(policy, str)):
            rollout = None
        with tqdm(
            total=n_trajectories, desc=f"collect {env_id}", unit="traj", disable=not progress_bar
        ) as bar:
            for batch in range(n_batches):
                first = batch * num_envs
                count = min(num_envs, n_trajectories - first)
                options = None if given is None else _reset_options(given, first, num_envs)
                obs, info = envs.reset(seed=int(reset_seeds[batch]), options=options)
                at_reset = _hidden_params_from_info(info, num_envs)
                if given is not None:
                    _check_given_taken(given, at_reset, first, count, env_id)
                for name, values in at_reset.items():
                    hidden.setdefault(name, np.empty(n_trajectories))[first : first + count] = (
                        values[:count]
                    )
                obs_block = observations[first : first + count]
                act_block = actions[first : first + count]
                obs_block[:, 0] = obs[:count]
                if rollout is not None:
                    length = _collect_open_loop(
                        rollout, act, obs, rng, horizon, obs_block, act_block, count
                    )
                    lengths[first : first + count] = length
                    bar.update(count)
                    continue
                active = np.ones(num_envs, dtype=bool)
                previous = None
                for t in range(horizon):
                    action = act(obs, rng, previous)
                    previous = action
                    obs, _, terminated, truncated, info = envs.step(action)
                    rows = rows_all[:count][active[:count]]
                    _check_step_params(info, at_reset, rows, num_envs, env_id, t + 1)
                    act_block[rows, t] = action[rows]
                    obs_block[rows, t + 1] = obs[rows]
                    done = (terminated | truncated) & active
                    if done.any():
                        ended = rows_all[:count][done[:count]]
                        lengths[first + ended] = t + 1
                        active &= ~done
                        # pad: repeat the final observation of ended trajectories
                        obs_block[ended, t + 2 :] = obs_block[ended, t + 1 : t + 2]
                    if not active[:count].any():
                        break
                bar.update(count)
        prior = _prior_of(envs)
    finally:
        envs.close()
    hidden_df = pd.DataFrame(hidden, index=pd.RangeIndex(n_trajectories))
    metadata = {
        "env_id": env_id,
        "env_kwargs": _jsonable(env_kwargs),
        "hidden_param_prior": prior,
        "policy": policy
        if isinstance(policy, str)
        else str(getattr(policy, "description", type(policy).__name__)),
        "hold_probability": hold_probability if policy == "sticky" else None,
        "seed": None if seed is None else int(seed),
        "horizon": int(horizon),
        "observation_periods": list(periods),
    }
    return TrajectoryDataset(
        observations,
        actions,
        hidden_df,
        lengths,
        observation_space=single_obs_space,
        action_space=single_act_space,
        metadata=metadata,
        observation_names=names,
    )
