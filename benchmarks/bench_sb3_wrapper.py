"""
What HiddenParamVecEnv adds to PPO's wall time, and its step time alone.

One table, every row measured in the same run:

1. **PPO wall time**, the same env steps and seeds, SB3's PPO defaults with ``n_steps=512``
   and 8 envs (``--n-envs``) from ``make_vec_env`` in ``VecNormalize`` (the issue's setting):
   ``blind`` (``MlpPolicy`` on the env's observations), ``wrapper, flat`` (``MlpPolicy`` on
   ``VecNormalize(HiddenParamVecEnv(..., observation_layout="flat"))``: the wrapper's cost on
   the same policy, which only gets ``embedding_dim`` more inputs), ``wrapper, dict (SB3's
   CombinedExtractor)`` (``MultiInputPolicy`` as it is: what SB3's Dict observations cost on
   top, the Dict rollout buffer and per-key tensors), the two ways to keep the features out of
   the normalisation as the guide advises (the Dict layout with
   ``norm_obs_keys=["observation"]``, and the flat layout in ``HiddenParamVecNormalize`` on an
   unchanged ``MlpPolicy``) and ``wrapper, dict +
   HiddenParamFeaturesExtractor`` with ``features_net_arch=()`` (the features as they are: the
   same network as ``CombinedExtractor``'s) and with the default ``(64,)`` (the whole recipe,
   whose policy also trains the 64-unit features MLP and a wider first layer). Repeats
   alternate between the arms; the median is reported. Target: the wrapper adds <= 10 % (the
   ``flat`` row: the same policy with and without it; and the flat recipe row).
2. **Vector step alone**: ``venv.step(actions)`` of the bare ``DummyVecEnv`` and of the
   wrapper around it (actions drawn before timing), per vector step, for 8 and 16 envs; and
   ``world_model.memory_step`` for 16 envs (median of single calls; target <= 0.2 ms).

The world model and embedder have the default sizes (hidden size 32, embedding 16, embedding
MLP 128x128) but are fitted only briefly: the timings do not depend on their quality.
HP-MountainCar-v0 is the default env because it is the cheapest to step, so the wrapper's share
is largest there (``--env HP-Pusher-v0`` for a MuJoCo env).

With ``--clock cpu`` PPO's times are this process's CPU time (with ``--threads 1``, what the
wall time is on a quiet machine), which other processes on the cores disturb far less.

Run: ``.venv/bin/python benchmarks/bench_sb3_wrapper.py [--quick] [--threads 1] [--clock cpu]
[--out FILE]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from sb3_hiddenparam import LatentBisimEmbedder, TimeInvariantWorldModel, collect_trajectories
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.sb3 import (
    HiddenParamFeaturesExtractor,
    HiddenParamVecEnv,
    HiddenParamVecNormalize,
)

TARGET_OVERHEAD = 0.10
#: the guide's recipe: the features left out of the normalisation, on an unchanged MlpPolicy
RECIPE = "wrapper, flat, features raw (HiddenParamVecNormalize)"
#: the rows the overhead target applies to: the wrapper on the same policy, and the recipe
TARGET_ROWS = ("wrapper, flat", RECIPE)
TARGET_MEMORY_STEP_MS = 0.2


def fit_models(env_id: str, quick: bool) -> tuple[TimeInvariantWorldModel, LatentBisimEmbedder]:
    """Default-size world model and embedder, fitted briefly."""
    data = collect_trajectories(env_id, 64 if quick else 256, 50, seed=0, progress_bar=False)
    world_model = TimeInvariantWorldModel(
        data.observation_space,
        data.action_space,
        n_epochs=1,
        seed=0,
        device="cpu",
        progress_bar=False,
    ).fit(data)
    embedder = LatentBisimEmbedder(
        world_model, n_memories=256, n_steps=10, seed=0, progress_bar=False
    ).fit(data)
    return world_model, embedder


def ppo_arms(
    env_id: str,
    world_model: TimeInvariantWorldModel,
    embedder: LatentBisimEmbedder,
    n_envs: int = 8,
) -> dict[str, Callable[[], tuple[VecEnv, str, dict[str, Any]]]]:
    """Arm name -> a builder of (env, policy, policy_kwargs), built afresh for each run."""

    def venv() -> VecEnv:
        return make_vec_env(env_id, n_envs=n_envs, seed=0)

    def blind() -> tuple[VecEnv, str, dict[str, Any]]:
        return VecNormalize(venv()), "MlpPolicy", {}

    def flat() -> tuple[VecEnv, str, dict[str, Any]]:
        wrapped = HiddenParamVecEnv(venv(), world_model, embedder, observation_layout="flat")
        return VecNormalize(wrapped), "MlpPolicy", {}

    def combined() -> tuple[VecEnv, str, dict[str, Any]]:
        wrapped = HiddenParamVecEnv(venv(), world_model, embedder)
        return VecNormalize(wrapped), "MultiInputPolicy", {}

    def dict_raw_features() -> tuple[VecEnv, str, dict[str, Any]]:
        wrapped = HiddenParamVecEnv(venv(), world_model, embedder)
        return VecNormalize(wrapped, norm_obs_keys=["observation"]), "MultiInputPolicy", {}

    def flat_raw_features() -> tuple[VecEnv, str, dict[str, Any]]:
        wrapped = HiddenParamVecEnv(venv(), world_model, embedder, observation_layout="flat")
        return HiddenParamVecNormalize(wrapped), "MlpPolicy", {}

    def extractor(arch: tuple[int, ...]) -> Callable[[], tuple[VecEnv, str, dict[str, Any]]]:
        def build() -> tuple[VecEnv, str, dict[str, Any]]:
            wrapped = HiddenParamVecEnv(venv(), world_model, embedder)
            kwargs = {
                "features_extractor_class": HiddenParamFeaturesExtractor,
                "features_extractor_kwargs": {"features_net_arch": arch},
            }
            return VecNormalize(wrapped), "MultiInputPolicy", kwargs

        return build

    return {
        "blind": blind,
        "wrapper, flat": flat,
        "wrapper, dict (SB3's CombinedExtractor)": combined,
        "wrapper, dict, features raw (norm_obs_keys)": dict_raw_features,
        RECIPE: flat_raw_features,
        "wrapper, dict + HiddenParamFeaturesExtractor, features_net_arch=()": extractor(()),
        "wrapper, dict + HiddenParamFeaturesExtractor (64,)": extractor((64,)),
    }


def time_ppo(
    build: Callable[[], tuple[VecEnv, str, dict[str, Any]]],
    steps: int,
    n_steps: int,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """Seconds of ``PPO(...).learn(steps)`` on ``clock`` (construction not timed)."""
    env, policy, policy_kwargs = build()
    model = PPO(
        policy, env, n_steps=n_steps, policy_kwargs=policy_kwargs, seed=0, device="cpu", verbose=0
    )
    start = clock()
    model.learn(steps)
    seconds = clock() - start
    env.close()
    return seconds


def step_time(venv: VecEnv, n_steps: int) -> float:
    """Mean seconds per ``venv.step`` with random actions drawn before timing."""
    space = venv.action_space
    space.seed(0)
    actions = [np.array([space.sample() for _ in range(venv.num_envs)]) for _ in range(n_steps)]
    venv.reset()
    for action in actions[:50]:  # warm-up
        venv.step(action)
    start = time.perf_counter()
    for action in actions:
        venv.step(action)
    return (time.perf_counter() - start) / n_steps


def memory_step_median(world_model: TimeInvariantWorldModel, n_envs: int, calls: int) -> float:
    """Median seconds of one ``memory_step`` call for ``n_envs`` envs."""
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(n_envs, world_model.obs_dim)).astype(np.float32)
    if hasattr(world_model.action_space, "n"):
        actions = rng.integers(0, int(world_model.action_space.n), n_envs)
    else:
        actions = rng.uniform(-1, 1, (n_envs, world_model.action_space.shape[0]))
    memory = world_model.initial_memory(n_envs)
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        memory = world_model.memory_step(memory, obs, actions, obs)
        times.append(time.perf_counter() - start)
    return statistics.median(times[10:])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument("--env", default="HP-MountainCar-v0", help="env id")
    parser.add_argument("--n-envs", type=int, default=8, help="PPO's sub-envs (default 8)")
    parser.add_argument(
        "--steps", type=int, default=None, help="PPO env steps per run (default 3 rollouts)"
    )
    parser.add_argument("--repeats", type=int, default=3, help="PPO runs per arm (median)")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="PPO's time: wall clock (default), or this process's CPU time, which another "
        "process on the cores disturbs less (with --threads 1 it is the wall time of a quiet "
        "machine)",
    )
    parser.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    parser.add_argument("--out", type=Path, help="also write the table as Markdown here")
    parser.add_argument("--csv", metavar="FILE", help="also write the table as CSV")
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)
    n_steps = 64 if args.quick else 512
    steps = args.n_envs * n_steps * (1 if args.quick else 3)
    if args.steps is not None and not args.quick:
        steps = args.steps
    repeats = 1 if args.quick else args.repeats
    step_calls = 200 if args.quick else 3000
    print(
        f"torch {th.__version__} ({th.get_num_threads()} threads), numpy {np.__version__}, "
        f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}; env {args.env}, PPO {steps} steps x {repeats} "
        f"with {args.n_envs} envs, {args.clock} clock"
    )
    clock = time.process_time if args.clock == "cpu" else time.perf_counter
    world_model, embedder = fit_models(args.env, args.quick)
    rows = []
    arms = ppo_arms(args.env, world_model, embedder, args.n_envs)
    seconds: dict[str, list[float]] = {name: [] for name in arms}
    for _ in range(repeats):
        for name, build in arms.items():
            seconds[name].append(time_ppo(build, steps, n_steps, clock))
    blind = statistics.median(seconds["blind"])
    for name, values in seconds.items():
        median = statistics.median(values)
        overhead = median / blind - 1
        rows.append(
            {
                "measure": f"PPO learn: {name}",
                "time": f"{median:.2f} s" + (" CPU" if args.clock == "cpu" else ""),
                "rate": f"{steps / median:,.0f} steps/s",
                "vs blind": "" if name == "blind" else f"{overhead:+.1%}",
                "target": f"<= +{TARGET_OVERHEAD:.0%}" if name in TARGET_ROWS else "",
                "met": ("yes" if overhead <= TARGET_OVERHEAD else "no")
                if name in TARGET_ROWS
                else "",
            }
        )
    for n_envs in (8, 16):
        raw = step_time(make_vec_env(args.env, n_envs=n_envs, seed=0), step_calls)
        wrapped = step_time(
            HiddenParamVecEnv(make_vec_env(args.env, n_envs=n_envs, seed=0), world_model, embedder),
            step_calls,
        )
        for name, value in (("DummyVecEnv", raw), ("HiddenParamVecEnv(DummyVecEnv)", wrapped)):
            rows.append(
                {
                    "measure": f"vector step, {n_envs} envs: {name}",
                    "time": f"{value * 1e3:.3f} ms",
                    "rate": f"{n_envs / value:,.0f} steps/s",
                    "vs blind": "" if value is raw else f"+{(wrapped - raw) * 1e3:.3f} ms",
                    "target": "",
                    "met": "",
                }
            )
    median = memory_step_median(world_model, 16, step_calls)
    rows.append(
        {
            "measure": "world_model.memory_step, 16 envs (median)",
            "time": f"{median * 1e3:.3f} ms",
            "rate": f"{16 / median:,.0f} steps/s",
            "vs blind": "",
            "target": f"<= {TARGET_MEMORY_STEP_MS} ms",
            "met": "yes" if median * 1e3 <= TARGET_MEMORY_STEP_MS else "no",
        }
    )
    table = pd.DataFrame(rows)
    print(table.to_markdown(index=False))
    if args.csv is not None:  # the docs' Results table (docs/results/benchmarks_sb3_wrapper.csv)
        atomic_write_text(args.csv, table.to_csv(index=False))
    if args.out is not None:
        args.out.write_text(table.to_markdown(index=False) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
