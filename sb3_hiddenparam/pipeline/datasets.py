"""The datasets of a run, and the only place the pipeline collects: the policy (the run's), and
the seed plan (each dataset its own seed, none the training data's)."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

from sb3_hiddenparam.analysis.maps import MAP_STEPS
from sb3_hiddenparam.analysis.tasks import parameter_tasks
from sb3_hiddenparam.common import check_int
from sb3_hiddenparam.data.collect import HiddenParamsNotTaken, collect_trajectories
from sb3_hiddenparam.data.dataset import TrajectoryDataset
from sb3_hiddenparam.pipeline.config import PipelineConfig

#: Dataset ``name`` of a run is collected with seed ``config.seed + SEED_OFFSETS[name]``
#: (evaluation set ``i`` with ``+ i`` more): every analysis reads trajectories of its own.
SEED_OFFSETS = {
    "train": 0,
    "evaluation": 10_000,
    "maps": 20_000,
    "state_effects": 30_000,
    "imagine": 40_000,
    "count": 50_000,
    "disentanglement": 60_000,
    "count_second": 70_000,
}
#: Labelled trajectories for the imagined trajectories' memories: this many per value (a
#: discrete prior) or in all (continuous).
IMAGINE_PER_VALUE = 30
IMAGINE_CONTINUOUS = 150


def collect(
    config: PipelineConfig,
    name: str,
    n_trajectories: int,
    *,
    horizon: int | None = None,
    index: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    hidden_params: pd.DataFrame | None = None,
    progress_bar: bool = False,
) -> TrajectoryDataset:
    """
    Collect dataset ``name`` of a run: ``n_trajectories`` trajectories with the run's env,
    env kwargs and policy, and the seed of the seed plan (:data:`SEED_OFFSETS`).

    :param config: the run's settings
    :param name: a key of :data:`SEED_OFFSETS`
    :param n_trajectories: trajectories to collect
    :param horizon: transitions per trajectory (default: the run's ``horizon``)
    :param index: added to the seed (the evaluation sets)
    :param env_kwargs: env keyword arguments (default: the run's)
    :param hidden_params: the hidden parameters of each trajectory (default: drawn)
    :param progress_bar: show a tqdm bar
    :return: the trajectories
    """
    if name not in SEED_OFFSETS:
        raise ValueError(f"name must be one of the seed plan's {list(SEED_OFFSETS)}, got {name!r}")
    return collect_trajectories(
        config.env_id,
        n_trajectories,
        config.horizon if horizon is None else horizon,
        policy=config.policy,
        seed=config.seed + SEED_OFFSETS[name] + index,
        env_kwargs=config.env_kwargs if env_kwargs is None else env_kwargs,
        hold_probability=config.hold_probability,
        progress_bar=progress_bar,
        hidden_params=hidden_params,
    )


def check_contract(config: PipelineConfig) -> None:
    """
    Check the hidden-parameter contract (:func:`gym_hp_envs.check_hidden_param_env`) on one
    env of the run, made apart (the data's random streams are not touched), before anything
    is collected.

    :param config: the run's settings
    :raises ValueError: naming what the env lacks
    """
    from gym_hp_envs import check_hidden_param_env

    try:
        env = gym.make(config.env_id, **config.env_kwargs)
    except (TypeError, gym.error.Error, ModuleNotFoundError):
        return  # a bad id or kwargs: the collection says which, with its message
    try:
        check_hidden_param_env(env, seed=config.seed)
    except AssertionError as error:
        raise ValueError(
            f"{config.env_id} does not keep the hidden-parameter contract: {error}"
        ) from None
    finally:
        env.close()


def training_data(config: PipelineConfig, *, progress_bar: bool = False) -> TrajectoryDataset:
    """
    The run's training data (``n_train`` trajectories, seed ``config.seed``), checked to come
    from an env that keeps the hidden-parameter contract: a prior for every parameter it
    reports, each varying (so the run fails before training, not after); the contract is
    checked on an env of its own first (:func:`check_contract`).

    :param config: the run's settings
    :param progress_bar: show a tqdm bar
    :return: the trajectories
    :raises ValueError: if the env has no ``hidden_param_prior``, or a parameter no prior or
        a single value
    """
    check_contract(config)
    data = collect(config, "train", config.n_train, progress_bar=progress_bar)
    prior = data.metadata.get("hidden_param_prior")
    if prior is None:
        raise ValueError(
            f"{config.env_id} has no hidden_param_prior (it reports "
            f"{list(data.hidden_params.columns)} in info['hidden_params']): the pipeline needs "
            "an env that keeps the hidden-parameter contract (an env attribute "
            "hidden_param_prior, empty for an env with no varying parameter, and "
            "info['hidden_params'] on reset and every step)"
        )
    parameter_tasks(prior, data.hidden_params.columns)
    return data


def evaluation_sets(config: PipelineConfig) -> list[TrajectoryDataset]:
    """
    The paper's evaluation sets: ``n_eval_seeds`` sets of ``n_labelled + n_test`` fresh
    trajectories (the first ``n_labelled`` labelled), set ``i`` with seed ``config.seed +
    10_000 + i``; what :func:`~sb3_hiddenparam.analysis.evaluate_hidden_param_estimation` reads.

    :param config: the run's settings
    :return: the sets
    """
    n = config.n_labelled + config.n_test
    return [collect(config, "evaluation", n, index=i) for i in range(config.n_eval_seeds)]


def held_out(
    config: PipelineConfig, *, env_kwargs: dict[str, Any] | None = None
) -> TrajectoryDataset:
    """
    The state-effect table's held-out trajectories (``n_effect_trajectories``).

    :param config: the run's settings
    :param env_kwargs: env keyword arguments (default: the run's)
    :return: the trajectories
    """
    return collect(config, "state_effects", config.n_effect_trajectories, env_kwargs=env_kwargs)


def map_data(config: PipelineConfig) -> TrajectoryDataset:
    """The maps' fresh trajectories: ``n_map_trajectories``, as long as the last mapped step."""
    return collect(config, "maps", config.n_map_trajectories, horizon=max(MAP_STEPS))


def imagine_labelled(config: PipelineConfig, task: dict[str, Any]) -> TrajectoryDataset:
    """
    The labelled trajectories whose memories stand for each value in the imagined
    trajectories: :data:`IMAGINE_PER_VALUE` per value of a discrete prior,
    :data:`IMAGINE_CONTINUOUS` for a continuous one.

    :param config: the run's settings
    :param task: the parameter's task (:func:`~sb3_hiddenparam.analysis.parameter_task`)
    :return: the trajectories
    """
    if task["kind"] == "classification":
        n = IMAGINE_PER_VALUE * len(task["classes"])
    else:
        n = IMAGINE_CONTINUOUS
    return collect(config, "imagine", n)


def structure_trajectories(config: PipelineConfig) -> int:
    """Trajectories of the count and of the disentanglement scores: ``n_train / 5``, within
    [100, 1000]."""
    return min(1000, max(100, config.n_train // 5))


def disentanglement_data(config: PipelineConfig) -> TrajectoryDataset:
    """The disentanglement scores' labelled trajectories (:func:`structure_trajectories`)."""
    return collect(config, "disentanglement", structure_trajectories(config))


def count_window(config: PipelineConfig) -> int:
    """Transitions per part of a trajectory of the count's ``views="within"`` (for an env
    whose resets do not take the hidden parameters): half the training horizon, or a third
    of the env's episode limit (``gymnasium.spec(env_id).max_episode_steps``) where the two
    parts and the gap between them (``3 * window``) would not fit in an episode. The count's
    two episodes (``views="episodes"``) each last the training horizon."""
    window = max(1, config.horizon // 2)
    try:
        limit = gym.spec(config.env_id).max_episode_steps
    except gym.error.Error:  # an env id the registry does not know: no limit known
        limit = None
    if limit is not None and 3 * window > limit:
        window = max(1, limit // 3)
    return window


def count_views(
    config: PipelineConfig,
) -> tuple[TrajectoryDataset, TrajectoryDataset | None, int | None]:
    """
    The count's two views of :func:`structure_trajectories` systems: two episodes of each, as
    long as the training trajectories, the second from other starts with the first one's
    hidden parameters given to its reset (``views="episodes"``); for an env whose resets do
    not take them (with a warning), one trajectory of each, read as two parts of
    :func:`count_window` transitions with as many between them (``views="within"``).

    :param config: the run's settings
    :return: ``(first, second, None)``: the systems whose two episodes both last the horizon;
        or ``(trajectories, None, window)``
    :raises ValueError: if fewer than 20 systems have two full episodes
    """
    n = check_int(structure_trajectories(config), "n_trajectories", low=20)
    first = collect(config, "count", n)
    given = first.hidden_params if len(first.hidden_params.columns) else None
    try:
        second = collect(config, "count_second", n, hidden_params=given)
    except HiddenParamsNotTaken as error:
        warnings.warn(
            f"{error}; the count reads two parts of one trajectory instead (views='within')",
            stacklevel=2,
        )
        window = count_window(config)
        return collect(config, "count", n, horizon=3 * window), None, window
    kept = np.flatnonzero((first.lengths == config.horizon) & (second.lengths == config.horizon))
    if len(kept) < 20:
        raise ValueError(
            f"the count needs at least 20 systems whose two episodes last {config.horizon} "
            f"transitions, got {len(kept)} of {len(first)}: the episodes end early under the "
            "collection policy (a shorter horizon, --set horizon=N, or an env that does not "
            "end them, e.g. --env-kwargs terminate_when_unhealthy=false on a MuJoCo "
            "locomotion env)"
        )
    return first[kept], second[kept], None
