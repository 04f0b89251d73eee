"""Is there something to win? PPO blind vs PPO oracle (the hidden parameter appended).

Trains PPO on observations only ("blind") and PPO with the true hidden parameter appended to
each observation ("oracle", CARL's visible context), with the same env steps, settings and
seeds, then evaluates every trained policy per hidden-parameter value: the training values,
interpolated values and extrapolated values, ``eval_episodes`` episodes each (one native vector
env, ``reset(options={"hidden_params": {name: value}})``, the same start states for both arms),
deterministic actions. Prints a table of the return per arm (mean ± sd over seeds) and the gap,
and writes CSVs to ``--out``:

- ``episodes.csv``: one row per evaluated episode (arm, seed, split, value, return, the mean
  distance from the set point and the signed altitude error over the second half);
- ``summary.csv``: per arm and value, the mean and sd over seeds of the per-seed mean return;
- ``learning_curves.csv``: per arm, seed and rollout, the mean training-episode return;
- ``runs.csv``: per arm and seed, the wall time of training and evaluation.

Settings: SB3's ``PPO("MlpPolicy")`` with ``make_vec_env`` (``n_envs`` copies in a
``DummyVecEnv``, each in SB3's ``Monitor``) inside ``VecNormalize(norm_obs=True,
norm_reward=True, clip_obs=10, gamma=gamma)``; the evaluation uses the frozen observation
statistics (``training=False``) and the raw rewards. One torch thread.

    python experiments/oracle_gap.py                 # seeds 0-2: about 15 min of one core
    python experiments/oracle_gap.py --quick --out /tmp/gap   # a smoke test, seconds
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from gym_hp_envs.uav import PHYSICAL_LIMITS
from gym_hp_envs.wrappers import AppendHiddenParams
from sb3_hiddenparam.io import atomic_write_text

ARMS = ("blind", "oracle")


@dataclass
class Args:
    """The experiment's arguments (CleanRL style: every field is a ``--flag``)."""

    env_id: str = "HP-UAVHover-v0"
    #: the hidden parameter (the oracle's extra observation)
    hidden: str = "payload_mass"
    #: HP-UAVHover-v0's reward_length (m)
    reward_length: float = 0.5
    #: the training prior: a discrete set of the hidden parameter
    train_values: tuple[float, ...] = (0.0, 0.125, 0.25, 0.375, 0.5)
    interp_values: tuple[float, ...] = (0.0625, 0.3125)
    extrap_values: tuple[float, ...] = (0.6, 0.7)
    seeds: tuple[int, ...] = (0, 1, 2)
    arms: tuple[str, ...] = ARMS
    total_timesteps: int = 500_000
    n_envs: int = 8
    n_steps: int = 256
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    #: the initial log standard deviation of PPO's Gaussian actions (SB3's default 0)
    log_std_init: float = -1.0
    eval_episodes: int = 20
    #: seed of the evaluation starts (the same for every arm and training seed)
    eval_seed: int = 10_000
    out: Path = Path("runs/oracle_gap")
    threads: int = 1
    #: tiny sizes, a smoke test whose numbers mean nothing
    quick: bool = False
    #: train nothing: summarise the CSVs of earlier runs (their folders; seeds pooled)
    summarize_from: tuple[str, ...] = ()


def parse_args(argv: Sequence[str] | None = None) -> Args:
    """An ``argparse`` parser made from the fields of :class:`Args`."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        default = f.default
        if isinstance(default, bool):
            parser.add_argument(flag, action="store_true")
        elif isinstance(default, tuple):
            kind = type(default[0]) if default else str
            default = default or None
            parser.add_argument(flag, type=kind, nargs="+", default=default)
        else:
            parser.add_argument(flag, type=type(default), default=default)
    ns = vars(parser.parse_args(argv))
    ns["summarize_from"] = ns["summarize_from"] or ()
    args = Args(**{k: tuple(v) if isinstance(v, list) else v for k, v in ns.items()})
    if args.quick:
        args = dataclasses.replace(
            args,
            train_values=args.train_values[::4],
            interp_values=args.interp_values[:1],
            extrap_values=args.extrap_values[:1],
            seeds=args.seeds[:1],
            total_timesteps=256,
            n_envs=2,
            n_steps=64,
            batch_size=64,
            n_epochs=1,
            eval_episodes=2,
        )
    return args


def env_kwargs(args: Args) -> dict[str, Any]:
    return {
        "hidden": args.hidden,
        "hidden_param_values": {args.hidden: list(args.train_values)},
        "reward_length": args.reward_length,
    }


def train(args: Args, arm: str, seed: int) -> tuple[Any, Any, list[dict[str, float]]]:
    """Train one arm with one seed: ``(model, vec_normalize, learning curve)``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    oracle = arm == "oracle"
    venv = make_vec_env(
        args.env_id,
        n_envs=args.n_envs,
        seed=seed,
        env_kwargs=env_kwargs(args),
        wrapper_class=AppendHiddenParams if oracle else None,
        wrapper_kwargs={"names": args.hidden, "bounds": PHYSICAL_LIMITS} if oracle else None,
    )
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=args.gamma)
    curve: list[dict[str, float]] = []

    class Curve(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            returns = [info["r"] for info in self.model.ep_info_buffer]
            if returns:
                curve.append({"timesteps": self.num_timesteps, "return": float(np.mean(returns))})

    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.n_epochs,
        learning_rate=args.learning_rate,
        gamma=args.gamma,
        gae_lambda=args.gae_lambda,
        policy_kwargs={"log_std_init": args.log_std_init},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    model.learn(total_timesteps=args.total_timesteps, callback=Curve())
    venv.training = False
    venv.norm_reward = False
    return model, venv, curve


def evaluate(args: Args, arm: str, model: Any, vec_normalize: Any, value: float) -> list[dict]:
    """``eval_episodes`` episodes with the hidden parameter fixed to ``value``, one per sub-env
    of a native vector env, deterministic actions; one row per episode."""
    n = args.eval_episodes
    envs = gym.make_vec(
        args.env_id, num_envs=n, vectorization_mode="vector_entry_point", **env_kwargs(args)
    )
    obs, _ = envs.reset(seed=args.eval_seed, options={"hidden_params": {args.hidden: value}})
    returns, done = np.zeros(n), np.zeros(n, dtype=bool)
    distances: list[list[float]] = [[] for _ in range(n)]
    z_errors: list[list[float]] = [[] for _ in range(n)]
    step, horizon = 0, envs.unwrapped.max_episode_steps  # type: ignore[attr-defined]
    while not done.all():
        if arm == "oracle":
            obs = np.concatenate([obs, np.full((n, 1), value, dtype=np.float32)], axis=1)
        action, _ = model.predict(vec_normalize.normalize_obs(obs), deterministic=True)
        obs, reward, terminated, truncated, _ = envs.step(action)
        live = ~done
        returns[live] += reward[live]
        if step >= horizon // 2:
            for i in np.flatnonzero(live):
                x, y, z = (float(v) for v in obs[i, :3])
                distances[i].append(float(np.sqrt(x * x + y * y + (z - 10.0) ** 2)))
                z_errors[i].append(z - 10.0)
        done |= terminated | truncated
        step += 1
    envs.close()
    return [
        {
            "return": float(returns[i]),
            "steady_distance": float(np.mean(distances[i])) if distances[i] else float("nan"),
            "steady_z_error": float(np.mean(z_errors[i])) if z_errors[i] else float("nan"),
        }
        for i in range(n)
    ]


def splits(args: Args) -> list[tuple[str, float]]:
    return (
        [("train", v) for v in args.train_values]
        + [("interp", v) for v in args.interp_values]
        + [("extrap", v) for v in args.extrap_values]
    )


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write ``rows`` (dicts with the same keys) as CSV to ``path``, atomically."""
    atomic_write_text(path, pd.DataFrame(rows).to_csv(index=False))


def _nan_mean(values: list[float]) -> float:
    """The mean of the values that are not nan; nan (without a warning) when all are."""
    finite = [v for v in values if not np.isnan(v)]
    return float(np.mean(finite)) if finite else float("nan")


def summarize(args: Args, episodes: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per arm and value: mean and sd over seeds of the per-seed mean return and distance."""
    rows = []
    for split, value in splits(args):
        for arm in args.arms:
            per_seed = [
                [e for e in episodes if (e["arm"], e["seed"], e["value"]) == (arm, s, value)]
                for s in args.seeds
            ]
            # an episode that ended in the first half has no steady errors (nan)
            ret = [np.mean([e["return"] for e in eps]) for eps in per_seed]
            dist = [_nan_mean([e["steady_distance"] for e in eps]) for eps in per_seed]
            zerr = [_nan_mean([e["steady_z_error"] for e in eps]) for eps in per_seed]
            ended = sum(np.isnan(e["steady_distance"]) for eps in per_seed for e in eps)
            rows.append(
                {
                    "split": split,
                    "value": value,
                    "arm": arm,
                    "return_mean": float(np.mean(ret)),
                    "return_sd": float(np.std(ret, ddof=1)) if len(ret) > 1 else 0.0,
                    "steady_distance_mean": float(np.mean(dist)),
                    "steady_z_error_mean": float(np.mean(zerr)),
                    "episodes_ended_early": int(ended),
                    "seed_returns": " ".join(f"{r:.1f}" for r in ret),
                }
            )
    return rows


def print_table(args: Args, summary: list[dict[str, Any]]) -> None:
    def cell(split: str, value: float, arm: str) -> dict[str, Any]:
        return next(r for r in summary if (r["split"], r["value"], r["arm"]) == (split, value, arm))

    head = f"{'split':7} {args.hidden:>13}"
    for arm in args.arms:
        head += f" | {arm + ' return':>16} {'dist m':>6}"
    if set(ARMS) <= set(args.arms):
        head += f" | {'oracle - blind':>14}"
    print(head)
    for split, value in splits(args):
        line = f"{split:7} {value:13.4g}"
        for arm in args.arms:
            r = cell(split, value, arm)
            mean, sd, dist = r["return_mean"], r["return_sd"], r["steady_distance_mean"]
            line += f" | {mean:8.1f} ± {sd:5.1f} {dist:6.3f}"
        if set(ARMS) <= set(args.arms):
            gap = cell(split, value, "oracle")["return_mean"]
            gap -= cell(split, value, "blind")["return_mean"]
            line += f" | {gap:14.1f}"
        print(line)


def gap_verdict(args: Args, episodes: list[dict[str, Any]]) -> str:
    """Oracle - blind on the training values, against the seed spread (per-seed means)."""
    if not set(ARMS) <= set(args.arms):
        return ""
    train_values = set(args.train_values)
    per_seed = {
        arm: [
            np.mean(
                [e["return"] for e in episodes
                 if e["arm"] == arm and e["seed"] == s and e["value"] in train_values]
            )
            for s in args.seeds
        ]
        for arm in ARMS
    }  # fmt: skip
    blind, oracle = np.array(per_seed["blind"]), np.array(per_seed["oracle"])
    gap = oracle.mean() - blind.mean()
    spread = max(blind.std(ddof=1), oracle.std(ddof=1)) if len(args.seeds) > 1 else float("nan")
    clear = bool(oracle.min() > blind.max() and gap > 2 * spread)
    sd_blind, sd_oracle = (x.std(ddof=1) if len(x) > 1 else 0.0 for x in (blind, oracle))
    return (
        f"training values: blind {blind.mean():.1f} ± {sd_blind:.1f}, "
        f"oracle {oracle.mean():.1f} ± {sd_oracle:.1f} "
        f"(per-seed: blind {np.round(blind, 1).tolist()}, oracle {np.round(oracle, 1).tolist()}); "
        f"gap {gap:.1f} vs the larger seed sd {spread:.1f}: "
        + ("clearly more than the seed spread" if clear else "NOT clearly more than the spread")
    )


def curve_milestones(args: Args, curves: list[dict[str, Any]]) -> None:
    """The training return (stochastic actions, SB3's Monitor) at 1/4, 1/2 and all of the
    budget, mean ± sd over seeds: how fast each arm learns."""
    for arm in args.arms:
        cells = []
        for fraction in (0.25, 0.5, 1.0):
            at = []
            for seed in args.seeds:
                points = [c for c in curves if (c["arm"], c["seed"]) == (arm, seed)]
                points = [c for c in points if c["timesteps"] <= fraction * args.total_timesteps]
                if points:
                    at.append(points[-1]["return"])
            sd = np.std(at, ddof=1) if len(at) > 1 else 0.0
            cells.append(f"{fraction:.0%}: {np.mean(at):.1f} ± {sd:.1f}" if at else "-")
        print(f"training return, {arm}: " + ", ".join(cells))


def read_csv(path: Path) -> list[dict[str, Any]]:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    numeric = {"seed", "value", "episode", "return", "steady_distance", "steady_z_error"}
    numeric |= {"timesteps"}
    for row in rows:
        for key in numeric & set(row):
            row[key] = int(row[key]) if key in ("seed", "episode", "timesteps") else float(row[key])
    return rows


def report(args: Args, episodes: list[dict[str, Any]], curves: list[dict[str, Any]]) -> None:
    summary = summarize(args, episodes)
    write_csv(args.out / "summary.csv", summary)
    print(f"\n{args.env_id}, {args.total_timesteps} env steps per run, seeds {list(args.seeds)}, "
          f"{args.eval_episodes} episodes per value; return: mean ± sd over seeds; dist: mean "
          "distance (m) from the set point over the second half of the episodes")  # fmt: skip
    print_table(args, summary)
    verdict = gap_verdict(args, episodes)
    if verdict:
        print(verdict)
    if curves:
        curve_milestones(args, curves)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.summarize_from:
        episodes, curves = [], []
        for folder in args.summarize_from:
            episodes += read_csv(Path(folder) / "episodes.csv")
            if (Path(folder) / "learning_curves.csv").is_file():
                curves += read_csv(Path(folder) / "learning_curves.csv")
        seeds = tuple(sorted({e["seed"] for e in episodes}))
        args = dataclasses.replace(args, seeds=seeds)
        args.out.mkdir(parents=True, exist_ok=True)
        report(args, episodes, curves)
        return 0
    import torch

    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    episodes: list[dict[str, Any]] = []
    curves: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    for seed in args.seeds:
        for arm in args.arms:
            start = time.perf_counter()
            model, vec_normalize, curve = train(args, arm, seed)
            trained = time.perf_counter()
            for split, value in splits(args):
                for i, row in enumerate(evaluate(args, arm, model, vec_normalize, value)):
                    episodes.append(
                        {"arm": arm, "seed": seed, "split": split, "value": value, "episode": i}
                        | row
                    )
            done = time.perf_counter()
            curves += [{"arm": arm, "seed": seed} | point for point in curve]
            runs.append(
                {"arm": arm, "seed": seed, "train_s": trained - start, "eval_s": done - trained}
            )
            last = curve[-1]["return"] if curve else float("nan")
            print(
                f"{arm} seed {seed}: trained {args.total_timesteps} steps "
                f"in {trained - start:.0f} s "
                f"(last training return {last:.1f}), evaluated in {done - trained:.0f} s",
                flush=True,
            )
            write_csv(args.out / "episodes.csv", episodes)  # as it goes: a killed run keeps them
    write_csv(args.out / "runs.csv", runs)
    if curves:
        write_csv(args.out / "learning_curves.csv", curves)
    report(args, episodes, curves)
    total = sum(r["train_s"] + r["eval_s"] for r in runs)
    print(f"compute: {total / 60:.1f} min ({args.threads} torch thread); CSVs in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
