"""How strongly each hidden parameter shows in one step of the env, before any model is fitted.

A world model learns a hidden parameter only as far as the parameter changes the next state,
relative to how much the state changes anyway (its loss is the one-step error in units of the
state change's standard deviation). This script measures that on the env itself: along
trajectories of the data-collection policy (sticky random, as the pipeline collects), each
sampled state and action is stepped again twice from the same state (``reset(options=
{"initial_state": ..., "hidden_params": ...})``), once with the parameter at the low end of
its prior and once at the high end (the others at their prior's middle), and the difference
of the two state changes is divided by the state change's standard deviation over the
trajectories. Per parameter, the ``effect`` of each state variable is the mean of that ratio
over the sampled steps, and ``moving`` the share of the steps where it changes at all.

An effect near 0 says the env gives a world model nothing to learn the parameter from; the
parameter with the smaller effect is the one a bisimulation embedding spreads less (and the
kNN probe then estimates worse). On HP-UAV-v0 the payload's effect on the vertical velocity
is about 1.8 over the prior's range.

The docs table ``docs/results/parameter_effect.csv`` (the largest effect per parameter, on
the configurations of :data:`DOCS_CONFIGS`, the default) is written by

    OMP_NUM_THREADS=1 python experiments/parameter_effect.py --csv docs/results/parameter_effect.csv

and a smoke test is ``python experiments/parameter_effect.py --quick``.

Prints a table (the largest effect per parameter and the variable it is on) and writes the
per-variable ``parameter_effect.csv`` into ``--out``; ``--csv PATH`` also writes the docs
table (:func:`docs_table`: ``configuration``, ``parameter``, ``variable``, ``effect`` to 3
significant digits, ``share of steps it moves``).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

import gym_hp_envs
from sb3_hiddenparam.analysis import parameter_task, task_range
from sb3_hiddenparam.data import DEFAULT_HOLD_PROBABILITY, make_policy
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.pipeline import load_configurations

#: The count's configurations (``hp-analyze count --configs``): name -> env, kwargs, settings.
CONFIGS = load_configurations(*sorted(Path(__file__).resolve().parent.glob("count_configs*.json")))
#: The configurations of the docs table, in its order, and their names there.
DOCS_CONFIGS = {
    "mountain_car": "mountain car",
    "pusher": "pusher",
    "uav_payload": "UAV, payload hidden",
    "uav_both": "UAV, both hidden",
    "puck_both": "puck, served, both varying",
    "puck_tether": "puck, tethered, both varying",
    "puck_tow": "puck, tethered, friction in [0.05, 0.25]",
    "puck_tow_mass": "puck, tethered, mass varying",
}
#: The docs table's columns.
DOCS_COLUMNS = ("configuration", "parameter", "variable", "effect", "share of steps it moves")


def parameter_effect(
    env_id: str,
    env_kwargs: Mapping[str, Any] | None = None,
    *,
    n_envs: int = 400,
    n_steps: int = 50,
    every: int = 2,
    seed: int = 0,
) -> pd.DataFrame:
    """
    The one-step effect of each varying hidden parameter's prior range, per state variable.

    :param env_id: a registered env that takes the ``initial_state`` and ``hidden_params``
        reset options (every ``gym_hp_envs`` env, and those wrapped in ``HiddenParams``
        where the observation fixes the state; without a native vector env, one sub-env at
        a time)
    :param env_kwargs: its kwargs
    :param n_envs: trajectories (sub-envs)
    :param n_steps: their length; steps ``0, every, 2 * every, ...`` are sampled
    :param every: the sampling stride
    :param seed: seed of the trajectories and the policy
    :return: one row per (parameter, variable): ``low``, ``high``, ``effect`` (mean
        ``|delta(high) - delta(low)| / delta_std``), ``moving`` (share of the sampled steps
        where the variable changes with the parameter at its low end)
    """
    native = gym.spec(env_id).vector_entry_point is not None
    mode = None if native else "sync"  # a wrapped env: its sub-envs, one by one
    envs = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode=mode, **dict(env_kwargs or {}))
    try:
        prior = (
            envs.unwrapped.hidden_param_prior  # type: ignore[attr-defined]
            if native
            else envs.get_attr("hidden_param_prior")[0]
        ).to_dict()
        if not prior:
            return pd.DataFrame(
                columns=["parameter", "variable", "low", "high", "effect", "moving"]
            )
        ranges = {name: task_range(parameter_task(prior, name)) for name in prior}
        act = make_policy(
            "sticky", envs.single_action_space, hold_probability=DEFAULT_HOLD_PROBABILITY
        )
        rng = np.random.default_rng(seed)
        obs, _ = envs.reset(seed=seed)
        states, actions, previous = [obs], [], None
        for _ in range(n_steps):
            previous = act(obs, rng, previous)
            obs, *_ = envs.step(previous)
            states.append(obs)
            actions.append(previous)
        states_arr, actions_arr = np.asarray(states, np.float64), np.asarray(actions)
        delta_std = (states_arr[1:] - states_arr[:-1]).reshape(-1, states_arr.shape[-1]).std(0)
        middle = {name: 0.5 * (low + high) for name, (low, high) in ranges.items()}

        def delta(t: int, values: Mapping[str, float]) -> np.ndarray:
            if not native:  # a SyncVectorEnv gives every sub-env the same options
                return np.stack(
                    [
                        one_step(e, states_arr[t, i], actions_arr[t, i], values)
                        for i, e in enumerate(envs.envs)
                    ]
                )  # type: ignore[attr-defined]
            options = {
                "initial_state": states_arr[t].astype(np.float32),
                "hidden_params": {k: np.full(n_envs, v) for k, v in values.items()},
            }
            start, _ = envs.reset(seed=seed + 1, options=options)
            after, *_ = envs.step(actions_arr[t])
            return np.asarray(after, np.float64) - np.asarray(start, np.float64)

        variables = gym_hp_envs.observation_names(envs)
        rows = []
        steps = range(0, n_steps, every)
        for name, (low, high) in ranges.items():
            lows = [delta(t, {**middle, name: low}) for t in steps]
            highs = [delta(t, {**middle, name: high}) for t in steps]
            diff = np.abs(np.asarray(highs) - np.asarray(lows))
            with np.errstate(divide="ignore", invalid="ignore"):
                effect = np.where(delta_std > 0, diff / delta_std, 0.0).mean(axis=(0, 1))
            moving = (np.abs(np.asarray(lows)) > 1e-9).mean(axis=(0, 1))
            rows.extend(
                {
                    "parameter": name,
                    "variable": variable,
                    "low": low,
                    "high": high,
                    "effect": float(effect[i]),
                    "moving": float(moving[i]),
                }
                for i, variable in enumerate(variables)
            )
        return pd.DataFrame(rows)
    finally:
        envs.close()


def one_step(
    env: gym.Env, state: np.ndarray, action: Any, values: Mapping[str, float]
) -> np.ndarray:
    """The state change of one step of a single ``env`` from ``state`` with the parameters
    ``values`` (what the native vector envs do for all their sub-envs at once)."""
    options = {"initial_state": state, "hidden_params": dict(values)}
    start, _ = env.reset(seed=0, options=options)
    after, *_ = env.step(action)
    return np.asarray(after, np.float64) - np.asarray(start, np.float64)


def summarize(table: pd.DataFrame) -> pd.DataFrame:
    """The largest effect per (config, parameter), with its variable, and the parameters'
    ratio to the config's largest."""
    top = table.loc[table.groupby(["config", "parameter"], sort=False)["effect"].idxmax()]
    top = top[["config", "parameter", "low", "high", "variable", "effect", "moving"]]
    largest = top.groupby("config")["effect"].transform("max")
    return top.assign(share_of_largest=(top["effect"] / largest).round(2)).reset_index(drop=True)


def docs_table(table: pd.DataFrame) -> pd.DataFrame:
    """The docs table (:data:`DOCS_COLUMNS`) of :func:`summarize`'s rows, formatted: the
    configuration's docs name (:data:`DOCS_CONFIGS`, else its config name), the effect to 3
    significant digits, the share of steps to 2 decimals."""
    top = summarize(table)
    return pd.DataFrame(
        {
            "configuration": [DOCS_CONFIGS.get(name, name) for name in top["config"]],
            "parameter": top["parameter"],
            "variable": top["variable"],
            "effect": [f"{value:#.3g}" for value in top["effect"]],
            "share of steps it moves": [f"{value:.2f}" for value in top["moving"]],
        },
        columns=list(DOCS_COLUMNS),
    )


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--configs",
        nargs="+",
        default=list(DOCS_CONFIGS),
        choices=list(CONFIGS),
        help="configurations of experiments/count_configs*.json (default: the docs table's)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/parameter_effect"))
    parser.add_argument("--quick", action="store_true", help="few trajectories, a smoke test")
    parser.add_argument("--csv", type=Path, default=None, help="also write the docs table here")
    args = parser.parse_args(argv)
    n_envs, n_steps = (16, 6) if args.quick else (400, 50)
    tables = []
    for name in args.configs:
        env_id, env_kwargs = CONFIGS[name]["env"], CONFIGS[name].get("env_kwargs", {})
        start = time.perf_counter()
        table = parameter_effect(env_id, env_kwargs, n_envs=n_envs, n_steps=n_steps, seed=args.seed)
        tables.append(table.assign(config=name))
        print(f"{name}: {time.perf_counter() - start:.1f} s", flush=True)
    table = pd.concat(tables, ignore_index=True)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "parameter_effect.csv", table.to_csv(index=False))
    print(summarize(table).to_markdown(index=False, floatfmt=".3g"))
    if args.csv is not None:
        atomic_write_text(args.csv, docs_table(table).to_csv(index=False))
        print(f"wrote {args.csv}")
    return table


if __name__ == "__main__":
    main()
