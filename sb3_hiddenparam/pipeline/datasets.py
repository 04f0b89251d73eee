"""The datasets of a run, and the only place the pipeline collects: the policy (the run's), and
the seed plan (each dataset its own seed, none the training data's); or, for a run on recorded
trajectories (``config.data``), the file's split into training and held-out trajectories."""

from __future__ import annotations

import functools
import json
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

from sb3_hiddenparam.analysis.maps import MAP_STEPS
from sb3_hiddenparam.analysis.tasks import data_tasks, parameter_tasks
from sb3_hiddenparam.common import check_int
from sb3_hiddenparam.data.collect import HiddenParamsNotTaken, collect_trajectories
from sb3_hiddenparam.data.dataset import TrajectoryDataset
from sb3_hiddenparam.data.policies import FilePolicy, load_policy_file
from sb3_hiddenparam.pipeline.config import PipelineConfig, base_settings
from sb3_hiddenparam.type_aliases import PathLike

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
#: The metadata entry of a file written by :func:`save_collection` (``hp-analyze collect``):
#: its first ``train`` trajectories are the run's training data, the rest held out.
SPLIT_KEY = "pipeline_split"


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
    if config.data is not None:
        if name == "train" and horizon is None and env_kwargs is None and hidden_params is None:
            return _training_part(config, n_trajectories)
        raise ValueError(
            f"the {name!r} trajectories{'' if env_kwargs is None else ' with other env kwargs'} "
            f"need a simulator, and this run reads recorded data ({config.data})"
        )
    return collect_trajectories(
        config.env_id,
        n_trajectories,
        config.horizon if horizon is None else horizon,
        policy=collection_policy(config),
        seed=config.seed + SEED_OFFSETS[name] + index,
        env_kwargs=config.env_kwargs if env_kwargs is None else env_kwargs,
        hold_probability=config.hold_probability,
        progress_bar=progress_bar,
        hidden_params=hidden_params,
    )


def collection_policy(config: PipelineConfig) -> Any:
    """The run's collection policy: ``"random"`` or ``"sticky"``, or the SB3 model of its file
    (:class:`~sb3_hiddenparam.data.policies.FilePolicy`, read once)."""
    if config.policy in ("random", "sticky"):
        return config.policy
    return _file_policy(
        config.policy, config.policy_algorithm, config.env_id, json.dumps(config.env_kwargs)
    )


@functools.lru_cache(maxsize=2)
def _file_policy(path: str, algorithm: str, env_id: str, env_kwargs: str) -> FilePolicy:
    env = gym.make(env_id, **json.loads(env_kwargs))
    try:
        model = load_policy_file(path, env.observation_space, env.action_space, algorithm=algorithm)
    finally:
        env.close()
    return FilePolicy(model, f"{algorithm} policy file {path}")


def check_contract(config: PipelineConfig) -> None:
    """
    Check the hidden-parameter contract (:func:`gym_hp_envs.check_hidden_param_env`) on one
    env of the run, made apart (the data's random streams are not touched), before anything
    is collected.

    :param config: the run's settings
    :raises ValueError: naming what the env lacks
    """
    from gym_hp_envs import check_hidden_param_env

    if config.data is not None:
        return  # recorded data: no env to check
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
    if config.data is not None:
        data = _training_part(config, config.n_train)
        data_tasks(data)  # each labelled parameter varies
        return data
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
    if config.data is not None:
        held = _held_out_part(config)
        if not len(held.hidden_params.columns):
            return [held]  # no labels: nothing to score
        if len(held) < config.n_eval_seeds * n:
            raise ValueError(
                f"the evaluation needs {config.n_eval_seeds} sets of n_labelled + n_test = {n} "
                f"held-out trajectories, and {config.data} holds {len(held)} after its "
                f"{_split_at(config)} training ones: fewer sets (--set n_eval_seeds=...) or "
                "trajectories per set (n_labelled, n_test)"
            )
        sets = [held[i * n : (i + 1) * n] for i in range(config.n_eval_seeds)]
        for i, part in enumerate(sets):  # each set its seed (a column of the results)
            part.metadata = {**part.metadata, "seed": _evaluation_seed(config, i)}
        return sets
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
    if config.data is not None and env_kwargs is None:
        return _held_out_part(config)[: config.n_effect_trajectories]
    return collect(config, "state_effects", config.n_effect_trajectories, env_kwargs=env_kwargs)


def map_data(config: PipelineConfig) -> TrajectoryDataset:
    """The maps' fresh trajectories: ``n_map_trajectories``, as long as the last mapped step
    (of a recorded file: its held-out ones)."""
    if config.data is not None:
        return _held_out_part(config)[: config.n_map_trajectories]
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
    """The disentanglement scores' labelled trajectories (:func:`structure_trajectories`; of a
    recorded file: its held-out ones)."""
    if config.data is not None:
        return _held_out_part(config)[: structure_trajectories(config)]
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


# ---------------------------------------------------------------------------- recorded data
def save_collection(config: PipelineConfig, path: PathLike, *, progress_bar: bool = False) -> int:
    """
    Collect a run's training data and evaluation sets (the seed plan's, as :func:`run_pipeline
    <sb3_hiddenparam.pipeline.run.run_pipeline>` does) into one file that ``hp-analyze run
    --data`` reads: the training trajectories first, then the sets; the metadata
    (:data:`SPLIT_KEY`) says where they split, so the run on the file fits the same models.

    :param config: the run's settings
    :param path: the file to write (a :class:`TrajectoryDataset`, atomically)
    :param progress_bar: show a tqdm bar for the training data
    :return: the number of trajectories written
    """
    train = training_data(config, progress_bar=progress_bar)
    sets = evaluation_sets(config) if len(train.hidden_params.columns) else []
    recorded = [[len(part), part.metadata.get("seed")] for part in sets]
    metadata = {**train.metadata, SPLIT_KEY: {"train": len(train), "evaluation_sets": recorded}}
    TrajectoryDataset.concatenate([train, *sets], metadata=metadata).save(path)
    return len(train) + sum(len(part) for part in sets)


def data_config(
    path: PathLike,
    *,
    quick: bool = False,
    seed: int = 0,
    overrides: dict[str, Any] | None = None,
    auto: bool = False,
) -> PipelineConfig:
    """
    The settings of a run on the recorded trajectories in ``path`` (``hp-analyze run
    --data``): the env id and kwargs the file records (with its preset, for one of ours, or
    with ``auto`` the automatic settings of its sizes:
    :func:`~sb3_hiddenparam.pipeline.config.base_settings`), the
    file's horizon, and as training data its first :func:`split_at` trajectories (unless
    ``overrides`` or ``quick`` set ``n_train``); the rest are held out.

    :param path: a saved :class:`TrajectoryDataset`
    :param quick: use :data:`~sb3_hiddenparam.pipeline.config.QUICK_OVERRIDES`
    :param seed: seed of everything
    :param overrides: further settings (field name -> value), applied last
    :param auto: choose the world models' sizes and training length from the data
    :return: the settings
    """
    data = load_recorded(path)
    env_id = str(data.metadata.get("env_id") or Path(path).name)
    spaces = (data.observation_space, data.action_space) if auto else None
    settings = base_settings(env_id, quick=quick, spaces=spaces)
    env_kwargs = data.metadata.get("env_kwargs")
    settings.update(
        env_id=env_id,
        env_kwargs=env_kwargs if isinstance(env_kwargs, dict) else {},
        seed=seed,
        data=str(path),
        horizon=data.horizon,
        **(overrides or {}),
    )
    config = PipelineConfig.from_dict(settings)
    n_train = _split_at(config)
    if n_train < 1:
        raise ValueError(
            f"{path} holds {len(data)} trajectories, all needed as held-out ones "
            f"({config.n_eval_seeds} evaluation sets of {config.n_labelled + config.n_test}): "
            "fewer sets (n_eval_seeds) or trajectories per set (n_labelled, n_test)"
        )
    if "n_train" not in (overrides or {}) and not quick:
        config.n_train = n_train
    return config


def split_description(config: PipelineConfig) -> dict[str, Any]:
    """How a run on recorded data split its file (``config.json``'s ``data``, the report's
    Settings), or ``{}`` for a run that collected its data."""
    if config.data is None:
        return {}
    data, start = load_recorded(config.data), _split_at(config)
    k = config.n_labelled + config.n_test
    labelled = bool(len(data.hidden_params.columns))
    return {
        "file": config.data,
        "n_in_file": len(data),
        "train": [0, config.n_train],
        "held_out": [start, len(data)],
        "evaluation_sets": [config.n_eval_seeds if labelled else 0, k],
        "recorded_split": SPLIT_KEY in data.metadata,
    }


@functools.lru_cache(maxsize=2)
def _load_cached(path: str, stamp: tuple[int, int]) -> TrajectoryDataset:
    return TrajectoryDataset.load(path)


def load_recorded(path: PathLike) -> TrajectoryDataset:
    """A recorded file's trajectories, read once while the file is unchanged."""
    file = Path(path)
    if not file.is_file():
        raise ValueError(f"data must be a saved TrajectoryDataset file, but {path} is not a file")
    stat = file.stat()
    return _load_cached(str(file), (stat.st_mtime_ns, stat.st_size))


def _split_at(config: PipelineConfig) -> int:
    """Where the held-out trajectories of ``config.data`` start: where the file says
    (:data:`SPLIT_KEY`), else after all but the evaluation sets (labelled data) or all but a
    fifth (unlabelled: the state effects' held-out trajectories)."""
    assert config.data is not None
    data = load_recorded(config.data)
    recorded = data.metadata.get(SPLIT_KEY)
    if isinstance(recorded, dict) and "train" in recorded:
        return int(recorded["train"])
    if len(data.hidden_params.columns):
        return len(data) - config.n_eval_seeds * (config.n_labelled + config.n_test)
    return len(data) - max(1, len(data) // 5)


def _evaluation_seed(config: PipelineConfig, index: int) -> int:
    """The seed of recorded evaluation set ``index``: the one the file records for it (where
    its sets are the run's size), else the seed plan's."""
    assert config.data is not None
    recorded = load_recorded(config.data).metadata.get(SPLIT_KEY) or {}
    sets = recorded.get("evaluation_sets") if isinstance(recorded, dict) else None
    n = config.n_labelled + config.n_test
    if isinstance(sets, list) and index < len(sets) and sets[index][0] == n:
        return int(sets[index][1])
    return config.seed + SEED_OFFSETS["evaluation"] + index


def _training_part(config: PipelineConfig, n_trajectories: int) -> TrajectoryDataset:
    assert config.data is not None
    data, start = load_recorded(config.data), _split_at(config)
    if n_trajectories > start:
        raise ValueError(
            f"n_train is {n_trajectories}, but {config.data} holds {start} training "
            f"trajectories (of {len(data)}; the rest are held out)"
        )
    if data.horizon != config.horizon:
        raise ValueError(f"horizon is {config.horizon}, but {config.data} holds {data.horizon}")
    return data[:n_trajectories]


def _held_out_part(config: PipelineConfig) -> TrajectoryDataset:
    assert config.data is not None
    data, start = load_recorded(config.data), _split_at(config)
    if start >= len(data):
        raise ValueError(
            f"{config.data} holds no held-out trajectory after its {start} training ones"
        )
    return data[start:]
