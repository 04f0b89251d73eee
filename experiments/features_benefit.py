"""Do our features help an SB3 policy? Six arms, the same env steps and seeds, per-value returns.

Trains, on a task (``--task``, :data:`TASKS`: HP-UAVHover-v0 with its payload hidden, the
default, or Pendulum-v1 with its length hidden) with the same env steps, settings and seeds:

- ``blind``: PPO on the observations alone;
- ``oracle``: PPO with the true parameter appended (CARL's visible context);
- ``frame_stack``: PPO on a window of the last ``frame_stack`` observations (``VecFrameStack``);
- ``recurrent_ppo``: sb3-contrib's ``RecurrentPPO`` (``MlpLstmPolicy``);
- ``ours``: PPO with the latent bisimulation embedding of the time-invariant world model's
  memory beside the observation (``HiddenParamVecEnv(features="embedding",
  observation_layout="dict")``), left out of VecNormalize as the docs advise;
- ``baseline_memory``: the ablation, PPO with the baseline world model's full memory beside it.

Not run by default (``--arms``): the diagnosis arms below (``ours_normalised`` and
``baseline_memory_normalised``: the features appended to the observation, inside
VecNormalize), ``ours_flat`` (``ours`` on the flat layout and ``MlpPolicy``, the features kept
out of the normalisation by ``HiddenParamVecNormalize``: no Dict observations), and ``rma``,
the supervised baseline robotics teams use (Rapid Motor Adaptation,
:mod:`sb3_hiddenparam.sb3.adaptation`): phase 1, PPO with z = encoder(true
parameter), on ``1 - rma_phase2_fraction`` of the budget (whole PPO rollouts, rounded down);
phase 2, the adaptation module (a 1-D convolution over the last ``rma_history`` transitions)
regressing z on the phase-1 policy's rollouts acting with its estimate, on the rest of the env
steps a PPO arm takes; evaluated deployed (policy + module, no labels). Its ``env_steps``
count both phases; a budget inside phase 1 evaluates the policy with the module as it then is
(not yet trained): a deployable policy needs phase 2.

Every arm is SB3's ``MlpPolicy`` (``MultiInputPolicy`` for a Dict layout, ``MlpLstmPolicy``
for RecurrentPPO) on ``make_vec_env`` inside ``VecNormalize(norm_obs=True, norm_reward=True,
clip_obs=10)``, the wrappers of each arm between them. The world models are those of
``hp-analyze run`` on the task (e.g. ``--env HP-UAVHover-v0 --out runs/uav_hover``: 5000
random-policy trajectories, the paper's scale), fitted before and frozen; their data and time
are reported in their own columns.

Each policy is evaluated at each of ``eval_at`` (fractions of the budget) per value of the
parameter: the training values, interpolated values and extrapolated values,
``eval_episodes`` episodes each, deterministic actions, frozen normalisation statistics, raw
rewards, the same start states for every arm and seed, the arm's own wrappers (so ``ours``
runs through ``HiddenParamVecEnv`` online). Reported per arm and split: the final return
(mean ± sd over seeds), its IQM over seeds x values with a 95 % stratified-bootstrap interval
(``rliable``), the same for the area under the evaluated curve (the mean return over the
budgets), and the fraction of the oracle gap closed, ``(R - R_blind) / (R_oracle - R_blind)``,
with a 95 % bootstrap interval over seeds; and each arm's slope over the last 20 % of its
training curve (near 0: flattened). Writes to ``--out``: ``episodes.csv``, ``runs.csv``,
``summary.csv``, ``learning_curves.csv``, ``learning_curves.png`` and ``experiment.json`` (the
settings). The arms x seeds run through the sweep's runner
(``sb3_hiddenparam.pipeline.executor.run_cells``: ``--backend processes``, the default, or
``ray``); a failing job is reported and the others go on. A rerun on the same ``--out`` with
the same settings keeps the finished (arm, seed) runs and trains the rest (more seeds or arms
may be added); other settings are refused.

    python experiments/features_benefit.py --jobs 2       # 3 seeds x 6 arms, about 1 h
    python experiments/features_benefit.py --task pendulum_length --jobs 2
    python experiments/features_benefit.py --jobs 2 --backend ray
    python experiments/features_benefit.py --quick --out /tmp/benefit   # a smoke test
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import itertools
import json
import re
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from gym_hp_envs.uav import PHYSICAL_LIMITS
from gym_hp_envs.wrappers import AppendHiddenParams, AppendPositionIntegral
from sb3_hiddenparam.io import atomic_write_text, save_figure

ARMS = ("blind", "oracle", "frame_stack", "recurrent_ppo", "ours", "baseline_memory")
#: the normalisation diagnosis arms (not run by default): ``ours`` and ``baseline_memory`` with
#: the features inside VecNormalize (the flat layout, features appended to the observation;
#: the default arms keep them out: the Dict layout, ``norm_obs_keys=["observation"]``, SB3's
#: MultiInputPolicy with its CombinedExtractor, which flattens and concatenates the two keys)
DIAGNOSIS_ARMS = ("ours_normalised", "baseline_memory_normalised")
#: the integral-action diagnosis arms (not run by default): ``blind`` and ``oracle`` with the
#: running integral of the position error appended (:class:`AppendPositionIntegral`), what a
#: recurrent policy can compute and a memoryless one cannot
INTEGRAL_ARMS = ("blind_integral", "oracle_integral")
#: RecurrentPPO with our embedding beside the observation (Dict layout, the embedding left out
#: of VecNormalize as in ``ours``; sb3-contrib's ``MultiInputLstmPolicy``)
RECURRENT_ARMS = ("recurrent_ppo", "ours_recurrent")
#: the capacity diagnosis arms: ``blind``, ``oracle``, ``frame_stack``, ``ours`` and
#: ``baseline_memory`` with a third hidden layer (``net_arch=[64, 64, 64]``), as deep as
#: RecurrentPPO's policy (an LSTM layer, then 64, 64)
DEEP_ARMS = ("blind_deep", "oracle_deep", "frame_stack_deep", "ours_deep", "baseline_memory_deep")
DEEP_NET_ARCH = [64, 64, 64]
#: ``ours`` on the flat layout (one Box, ``MlpPolicy``: no Dict observations) with the features
#: left out of the normalisation by ``HiddenParamVecNormalize`` (not run by default)
FLAT_ARMS = ("ours_flat",)
#: arms that use the pre-trained world models
PRETRAINED = {
    "ours": "time_invariant_world_model",
    "ours_flat": "time_invariant_world_model",
    "ours_normalised": "time_invariant_world_model",
    "ours_recurrent": "time_invariant_world_model",
    "ours_deep": "time_invariant_world_model",
    "baseline_memory": "baseline_world_model",
    "baseline_memory_normalised": "baseline_world_model",
    "baseline_memory_deep": "baseline_world_model",
}


#: VecNormalize's norm_obs_keys of the Dict-layout arms: the observation only. Every feature
#: arm but the two normalisation diagnoses keeps its features out (the others: all of a Box);
#: rma's Dict also holds the true parameter, its estimate and a flag.
NORM_OBS_KEYS = {
    arm: ["observation"]
    for arm in (*PRETRAINED, "rma")
    if arm not in DIAGNOSIS_ARMS and arm not in FLAT_ARMS
}
ALL_ARMS = (*ARMS, *DIAGNOSIS_ARMS, *INTEGRAL_ARMS, "ours_recurrent", *DEEP_ARMS, "rma", *FLAT_ARMS)


def uav_env_kwargs(args: Args) -> dict[str, Any]:
    """HP-UAVHover-v0's kwargs: the hidden parameter on its training values."""
    values = {args.hidden: list(args.train_values)}
    return {
        "hidden": args.hidden,
        "hidden_param_values": values,
        "reward_length": args.reward_length,
    }


def pendulum_env_kwargs(args: Args) -> dict[str, Any]:
    """HP-Wrapped-v0's kwargs for Pendulum-v1 with its length hidden, on the training values."""
    values = {args.hidden: list(args.train_values)}
    # HP-Wrapped-v0's JSON description of a parameter: Uniform(0.5, 1.5, target="l")
    length = {"kind": "uniform", "low": 0.5, "high": 1.5, "target": "l", "scale": False}
    return {"env": "Pendulum-v1", "hidden": {args.hidden: length}, "hidden_param_values": values}


def set_point_distance(observation: np.ndarray) -> np.ndarray:
    """The UAV's distance (m) from its set point (0, 0, 10), per env."""
    offset = observation[:, :3] - np.array([0.0, 0.0, 10.0])
    return np.sqrt((offset**2).sum(axis=1))


def angle_from_upright(observation: np.ndarray) -> np.ndarray:
    """The pendulum's angle (rad) from upright, per env (its observation: cos, sin, velocity)."""
    return np.abs(np.arctan2(observation[:, 1], observation[:, 0]))


@dataclass(frozen=True)
class Task:
    """
    What differs between the tasks of ``--task``: the :class:`Args` fields the task sets (a
    flag given on the command line wins), the env's kwargs, the steady-state error an
    evaluation reports, and the bounds of the oracle's appended entry (``None``: unbounded).
    """

    defaults: dict[str, Any]
    env_kwargs: Callable[[Args], dict[str, Any]]
    steady_error: Callable[[np.ndarray], np.ndarray]
    oracle_bounds: dict[str, tuple[float, float]] | None = None


#: The tasks (``--task``). ``uav_hover``: HP-UAVHover-v0 with its payload hidden (the default);
#: ``pendulum_length``: Pendulum-v1 with its length hidden through ``HP-Wrapped-v0``
#: (``gym_hp_envs.HiddenParams``), trained on five lengths, the world models fitted on lengths
#: uniform in [0.5, 1.5] (``hp-analyze run --env Pendulum-v1 --hidden 'length=uniform(0.5,
#: 1.5)@l' --auto --out runs/pendulum_length``), PPO with the discount and learning rate of
#: rl-baselines3-zoo's Pendulum-v1 settings.
TASKS: dict[str, Task] = {
    "uav_hover": Task({}, uav_env_kwargs, set_point_distance, PHYSICAL_LIMITS),
    "pendulum_length": Task(
        {
            "env_id": "HP-Wrapped-v0",
            "hidden": "length",
            "train_values": (0.5, 0.75, 1.0, 1.25, 1.5),
            "interp_values": (0.625, 1.125),
            "extrap_values": (0.4, 1.75),
            "pretrained": Path("runs/pendulum_length"),
            "gamma": 0.9,
            "learning_rate": 1e-3,
            "out": Path("runs/features_benefit_pendulum"),
        },
        pendulum_env_kwargs,
        angle_from_upright,
    ),
}


def env_kwargs(args: Args) -> dict[str, Any]:
    """The env kwargs of the task: the hidden parameter on its training values."""
    return TASKS[args.task].env_kwargs(args)


def oracle_bounds(args: Args) -> dict[str, tuple[float, float]] | None:
    """The bounds of the oracle's appended entry (the UAV's physical limits), or none."""
    return TASKS[args.task].oracle_bounds


def horizon(args: Args) -> int:
    """The episodes' length (steps): the registered limit of the env id, or its inner env's."""
    inner = env_kwargs(args).get("env")  # HP-Wrapped-v0's env
    return gym.spec(inner or args.env_id).max_episode_steps or 0


def steady_error(args: Args, observation: np.ndarray) -> np.ndarray:
    """Per env, the task's steady-state error in ``observation`` (the env's own, one row per
    env): the UAV's distance (m) from its set point, the pendulum's angle (rad) from upright."""
    return TASKS[args.task].steady_error(observation)


@dataclass
class Args:
    """The experiment's arguments (CleanRL style: every field is a ``--flag``)."""

    #: the task (:data:`TASKS`): it sets the env, the values and the folders below
    task: str = "uav_hover"
    env_id: str = "HP-UAVHover-v0"
    hidden: str = "payload_mass"
    #: HP-UAVHover-v0's reward_length (m)
    reward_length: float = 0.5
    train_values: tuple[float, ...] = (0.0, 0.125, 0.25, 0.375, 0.5)
    interp_values: tuple[float, ...] = (0.0625, 0.3125)
    extrap_values: tuple[float, ...] = (0.6, 0.7)
    seeds: tuple[int, ...] = (0, 1, 2)
    arms: tuple[str, ...] = ARMS
    total_timesteps: int = 300_000
    n_envs: int = 8
    n_steps: int = 256
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    log_std_init: float = -1.0
    #: the window of the frame_stack arm (observations)
    frame_stack: int = 8
    #: the LSTM size of the recurrent_ppo arm (sb3-contrib's default is 256)
    lstm_hidden_size: int = 64
    #: the rma arm's share of the env steps for phase 2 (the adaptation module); phase 1 (PPO
    #: with z of the true payload) takes the rest, rounded down to whole PPO rollouts
    rma_phase2_fraction: float = 0.2
    #: the size of the rma arm's z, and the transitions its adaptation module reads
    rma_latent_dim: int = 8
    rma_history: int = 50
    #: the report folder of ``hp-analyze run`` whose models/ the ours arms use
    pretrained: Path = Path("runs/uav_hover")
    eval_episodes: int = 20
    #: evaluate each policy after these fractions of total_timesteps (1.0: the trained one);
    #: the area under the curve is the mean return over them (equally spaced budgets)
    eval_at: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    eval_seed: int = 10_000
    bootstrap_reps: int = 2000
    #: the arms whose returns are 0 and 1 in the fraction of the gap closed (blind, oracle)
    gap_reference: tuple[str, ...] = ("blind", "oracle")
    out: Path = Path("runs/features_benefit")
    #: processes training in parallel (one torch thread each)
    jobs: int = 1
    #: how the arms x seeds run (sb3_hiddenparam.pipeline.executor.run_cells): "processes"
    #: (local processes), "ray" (Ray tasks), "auto" (Ray when installed) or "serial"
    backend: str = "processes"
    #: tiny sizes (and a tiny pre-training run), a smoke test whose numbers mean nothing
    quick: bool = False
    #: train nothing: summarise the episodes.csv and learning_curves.csv in --out
    summarize_only: bool = False
    #: train nothing: pool the CSVs of these earlier runs' folders into --out, and summarise
    summarize_from: tuple[str, ...] = ()
    #: also write the final budget's table (the Markdown one, with each arm's slope over the
    #: last 20 % of its training curve) as CSV to this file (e.g. a docs Results table), and
    #: each seed's final return per split beside it (``<name>_seeds.csv``)
    table_csv: Path | None = None
    #: also save the learning-curves figure to this file (e.g. a docs figure)
    figure: Path | None = None


def task_defaults(task: str) -> Args:
    """The default :class:`Args` of ``task``: the fields :data:`TASKS` sets on the others'."""
    return dataclasses.replace(Args(), task=task, **TASKS[task].defaults)


def parse_args(argv: Sequence[str] | None = None) -> Args:
    """An ``argparse`` parser made from the fields of :class:`Args`, its defaults those of
    ``--task`` (:data:`TASKS`)."""
    task = argparse.ArgumentParser(add_help=False)
    task.add_argument("--task", choices=list(TASKS), default=Args.task)
    chosen = task.parse_known_args(argv)[0].task
    defaults = task_defaults(chosen)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        default = getattr(defaults, f.name)
        if f.name == "task":
            parser.add_argument(flag, choices=list(TASKS), default=default)
        elif isinstance(default, bool):
            parser.add_argument(flag, action="store_true")
        elif isinstance(default, tuple):
            kind = type(default[0]) if default else str
            parser.add_argument(flag, type=kind, nargs="+", default=default)
        else:  # a field that defaults to None takes a path
            kind = Path if default is None else type(default)
            parser.add_argument(flag, type=kind, default=default)
    ns = vars(parser.parse_args(argv))
    args = Args(**{k: tuple(v) if isinstance(v, list) else v for k, v in ns.items()})
    unknown = set(args.arms) - set(ALL_ARMS)
    if unknown:
        parser.error(f"--arms: unknown {sorted(unknown)}; choose from {list(ALL_ARMS)}")
    if not 0.0 < args.rma_phase2_fraction < 1.0:
        parser.error(f"--rma-phase2-fraction: in (0, 1), got {args.rma_phase2_fraction}")
    if len(args.gap_reference) != 2 or not set(args.gap_reference) <= set(ALL_ARMS):
        parser.error(
            f"--gap-reference: two arms (blind, oracle) of {list(ALL_ARMS)}, got "
            f"{list(args.gap_reference)}"
        )
    if args.quick:
        args = dataclasses.replace(
            args,
            train_values=args.train_values[::4],
            interp_values=args.interp_values[:1],
            extrap_values=args.extrap_values[:1],
            seeds=args.seeds[:2],
            total_timesteps=256,
            n_envs=2,
            n_steps=64,
            batch_size=64,
            n_epochs=1,
            frame_stack=2,
            lstm_hidden_size=8,
            eval_episodes=2,
            eval_at=(0.5, 1.0),
            bootstrap_reps=50,
            pretrained=args.out / "pretrained",
        )
    if "rma" in args.arms and rma_phase1_steps(args) >= ppo_env_steps(args):
        parser.error(
            f"--arms rma: {args.total_timesteps} env steps are {ppo_env_steps(args)} in whole "
            f"PPO rollouts of {args.n_steps * args.n_envs}, all of them phase 1; phase 2 needs "
            "more: raise --total-timesteps or --rma-phase2-fraction"
        )
    return args


def ppo_env_steps(args: Args) -> int:
    """The env steps a PPO arm takes: ``learn(total_timesteps)`` runs whole rollouts."""
    rollout = args.n_steps * args.n_envs
    return -(-args.total_timesteps // rollout) * rollout


def rma_phase1_steps(args: Args) -> int:
    """The rma arm's phase-1 env steps: ``1 - rma_phase2_fraction`` of the budget, rounded
    down to whole PPO rollouts (at least one); phase 2 takes the rest of
    :func:`ppo_env_steps`."""
    rollout = args.n_steps * args.n_envs
    share = (1.0 - args.rma_phase2_fraction) * args.total_timesteps
    return max(1, int(share // rollout)) * rollout


def rma_bounds(args: Args) -> dict[str, tuple[float, float]]:
    """What the rma arm normalises the true payload over: the training values' range."""
    return {args.hidden: (min(args.train_values), max(args.train_values))}


def recorded_pretrain(runs_csv: Path) -> dict[str, Any] | None:
    """The pre-training facts the runs of ``runs_csv`` recorded (its first pre-trained arm's
    row), or ``None`` where it has none: summarising fits nothing."""
    import pandas as pd

    if not runs_csv.is_file():
        return None
    runs = pd.read_csv(runs_csv)
    pre = runs[runs["arm"].isin(list(PRETRAINED)) & (runs.get("pretrain_transitions", 0) > 0)]
    if pre.empty:
        return None
    row = pre.iloc[0]
    return {
        "pretrain_transitions": int(row["pretrain_transitions"]),
        "pretrain_s": row["pretrain_s"],
    }


def pretrain(args: Args) -> dict[str, float]:
    """The pre-training facts of the world models: transitions and seconds (from the
    pipeline's report). In ``--quick`` mode, runs a tiny pipeline first."""
    report = args.pretrained / "report.md"
    if args.quick and not report.is_file():
        from sb3_hiddenparam.pipeline import default_config, run_pipeline

        config = default_config(  # the world models and the embedder: no understanding stage
            args.env_id,
            quick=True,
            env_kwargs=env_kwargs(args),
            overrides={"n_stateless_seeds": 0},
        )
        run_pipeline(config, args.pretrained, progress_bar=False)
    if not report.is_file():
        raise FileNotFoundError(
            f"{report} not found: fit the world models first with `hp-analyze run --env "
            f"{args.env_id} --out {args.pretrained}` (or pass --pretrained DIR)"
        )
    text = report.read_text()
    timings = text.partition("## Timings (seconds)")[2].partition("\n## ")[0]
    seconds = {
        name: float(value)
        for name, value in re.findall(r"^\| (\w+) +\| +([\d.]+) *\|$", timings, flags=re.M)
    }
    data = re.search(r"Data: (\d+) trajectories, mean length ([\d.]+) transitions", text)
    if data is None or "total" not in seconds:
        raise ValueError(f"{report}: no data line or timings table")
    return {
        "pretrain_transitions": round(int(data.group(1)) * float(data.group(2))),
        "pretrain_s": seconds.get("collect", 0.0)
        + seconds.get("fit_world_models", 0.0)
        + seconds.get("fit_embedder", 0.0),
    }


def pretrain_facts(args: Args, arms: Any) -> dict[str, float]:
    """:func:`pretrain`'s facts where one of ``arms`` uses the world models; else none are
    fitted (nor needed): no pre-training."""
    if set(arms) & set(PRETRAINED):
        return pretrain(args)
    return {"pretrain_transitions": 0, "pretrain_s": 0.0}


@functools.cache
def load_models(models: Path, name: str) -> tuple[Any, Any]:
    """The world model ``name`` of a report folder's ``models/`` and, for the time-invariant
    one, its embedder: loaded once per process (the training env and every evaluation env
    of a run share them; the wrapper keeps its memories itself)."""
    from sb3_hiddenparam import LatentBisimEmbedder, TimeInvariantWorldModel

    world_model = TimeInvariantWorldModel.load(models / f"{name}.safetensors")
    world_model.progress_bar = False
    embedder = None
    if name == "time_invariant_world_model":
        embedder = LatentBisimEmbedder.load(models / "embedder.safetensors", world_model)
    return world_model, embedder


def make_venv(
    args: Args,
    arm: str,
    n_envs: int,
    seed: int,
    options: dict | None = None,
    module: Any = None,
) -> Any:
    """The arm's VecEnv, before VecNormalize: ``make_vec_env`` with the arm's wrappers (rma:
    the true payload for phase 1, or, given the adaptation ``module``, its estimate)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecFrameStack

    oracle, integral = arm.startswith("oracle"), arm in INTEGRAL_ARMS

    def wrap(env: gym.Env) -> gym.Env:
        env = AppendHiddenParams(env, args.hidden, oracle_bounds(args)) if oracle else env
        return AppendPositionIntegral(env) if integral else env

    venv = make_vec_env(
        args.env_id,
        n_envs=n_envs,
        seed=seed,
        env_kwargs=env_kwargs(args),
        wrapper_class=wrap if oracle or integral else None,
    )
    if options is not None:
        venv.set_options(options)
    if arm.startswith("frame_stack"):
        return VecFrameStack(venv, n_stack=args.frame_stack)
    if arm == "rma":
        from sb3_hiddenparam.sb3 import AdaptationVecEnv, PrivilegedParamsVecEnv

        if module is None:
            return PrivilegedParamsVecEnv(venv, args.rma_latent_dim, rma_bounds(args))
        return AdaptationVecEnv(venv, module, rma_bounds(args))
    if arm in PRETRAINED:
        from sb3_hiddenparam.sb3 import HiddenParamVecEnv

        layout = "dict" if arm in NORM_OBS_KEYS else "flat"
        world_model, embedder = load_models(args.pretrained / "models", PRETRAINED[arm])
        if arm.startswith("ours"):
            return HiddenParamVecEnv(
                venv, world_model, embedder, features="embedding", observation_layout=layout
            )
        return HiddenParamVecEnv(venv, world_model, features="memory", observation_layout=layout)
    return venv


def normalized(arm: str, venv: Any, **kwargs: Any) -> Any:
    """The arm's ``venv`` in its VecNormalize: ``HiddenParamVecNormalize`` for the flat arms,
    else SB3's with the arm's ``norm_obs_keys``."""
    if arm in FLAT_ARMS:
        from sb3_hiddenparam.sb3 import HiddenParamVecNormalize

        return HiddenParamVecNormalize(venv, **kwargs)
    from stable_baselines3.common.vec_env import VecNormalize

    return VecNormalize(venv, norm_obs_keys=NORM_OBS_KEYS.get(arm), **kwargs)


def train(
    args: Args, arm: str, seed: int
) -> tuple[list[dict[str, Any]], list[dict[str, float]], float, int]:
    """Train one arm with one seed, evaluating it at each of ``eval_at``: ``(evaluated
    episodes, learning curve, seconds spent evaluating, env steps used)``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    venv = normalized(
        arm,
        make_venv(args, arm, args.n_envs, seed),
        norm_obs=True,
        norm_reward=True,
        clip_obs=10.0,
        gamma=args.gamma,
    )
    module = rma_module(args, venv) if arm == "rma" else None
    curve: list[dict[str, float]] = []
    episodes: list[dict[str, Any]] = []
    budgets = sorted({max(1, round(f * args.total_timesteps)) for f in args.eval_at})
    eval_seconds = [0.0]

    def evaluate_all(model: Any, env_steps: int) -> None:
        start = time.perf_counter()
        for split, value in splits(args):
            for i, row in enumerate(evaluate(args, arm, model, venv, value, module)):
                episodes.append(
                    {"arm": arm, "seed": seed, "env_steps": env_steps, "split": split}
                    | {"value": value, "episode": i}
                    | row
                )
        eval_seconds[0] += time.perf_counter() - start

    class Curve(BaseCallback):
        def _on_step(self) -> bool:
            if budgets and budgets[0] < args.total_timesteps and self.num_timesteps >= budgets[0]:
                evaluate_all(self.model, budgets.pop(0))
            return True

        def _on_rollout_end(self) -> None:
            returns = [info["r"] for info in self.model.ep_info_buffer]
            if returns:
                curve.append({"timesteps": self.num_timesteps, "return": float(np.mean(returns))})

    settings: dict[str, Any] = dict(
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.n_epochs,
        learning_rate=args.learning_rate,
        gamma=args.gamma,
        gae_lambda=args.gae_lambda,
        seed=seed,
        device="cpu",
        verbose=0,
    )
    if arm in RECURRENT_ARMS:
        from sb3_contrib import RecurrentPPO

        policy_kwargs = {
            "log_std_init": args.log_std_init,
            "lstm_hidden_size": args.lstm_hidden_size,
        }
        policy = "MultiInputLstmPolicy" if arm in NORM_OBS_KEYS else "MlpLstmPolicy"
        model = RecurrentPPO(policy, venv, policy_kwargs=policy_kwargs, **settings)
    else:
        policy_kwargs = {"log_std_init": args.log_std_init}
        if arm in DEEP_ARMS:
            policy_kwargs["net_arch"] = DEEP_NET_ARCH
        if arm == "rma":
            from sb3_hiddenparam.sb3 import RMAFeaturesExtractor

            policy_kwargs["features_extractor_class"] = RMAFeaturesExtractor
        policy = "MultiInputPolicy" if arm in NORM_OBS_KEYS else "MlpPolicy"
        model = PPO(policy, venv, policy_kwargs=policy_kwargs, **settings)
    phase1 = rma_phase1_steps(args) if arm == "rma" else args.total_timesteps
    model.learn(total_timesteps=phase1, callback=Curve())
    env_steps = model.num_timesteps
    if arm == "rma":
        env_steps += rma_phase2(args, model, venv, module, seed, budgets, evaluate_all, curve)
    if budgets:
        evaluate_all(model, args.total_timesteps)
    return episodes, curve, eval_seconds[0], env_steps


def rma_module(args: Args, venv: Any) -> Any:
    """The rma arm's adaptation module (untrained) for the spaces of the env in ``venv``."""
    from sb3_hiddenparam.sb3 import AdaptationModule

    base = venv.unwrapped
    return AdaptationModule(
        base.observation_space,
        base.action_space,
        latent_dim=args.rma_latent_dim,
        history=args.rma_history,
    )


def rma_phase2(
    args: Args,
    model: Any,
    venv: Any,
    module: Any,
    seed: int,
    budgets: list[int],
    evaluate_all: Any,
    curve: list[dict[str, float]],
) -> int:
    """Phase 2 of the rma arm: the module learns on the rollouts of the phase-1 policy acting
    with its estimate (the same sub-envs, the phase-1 normalisation frozen), until the arm has
    used the env steps of a PPO arm; evaluated at the budgets it passes, a learning-curve point
    per rollout (Monitor's returns). Returns its env steps."""
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_hiddenparam.sb3 import AdaptationTrainer, AdaptationVecEnv

    adapt = VecNormalize(
        AdaptationVecEnv(venv.unwrapped, module, rma_bounds(args)),
        training=False,
        norm_obs=True,
        norm_reward=False,
        clip_obs=10.0,
        norm_obs_keys=NORM_OBS_KEYS["rma"],
    )
    adapt.obs_rms = venv.obs_rms
    trainer = AdaptationTrainer(
        model, adapt, n_steps=args.n_steps, batch_size=args.batch_size, seed=seed
    )
    used, total = model.num_timesteps, ppo_env_steps(args)
    while used < total:
        stop = min(total, used + args.n_steps * args.n_envs)
        if budgets and used < budgets[0] < min(stop, args.total_timesteps):
            stop = budgets[0]  # the module evaluated at a budget has used no more
        used += trainer.learn(stop - used)
        if budgets and budgets[0] < args.total_timesteps and used >= budgets[0]:
            evaluate_all(model, budgets.pop(0))
        per_env = max(1, 100 // args.n_envs)  # about the 100 episodes of PPO's curve
        returns = [r for rs in adapt.env_method("get_episode_rewards") for r in rs[-per_env:]]
        if returns:
            curve.append({"timesteps": used, "return": float(np.mean(returns))})
    return used - model.num_timesteps


def evaluate(
    args: Args, arm: str, model: Any, trained_venv: Any, value: float, module: Any = None
) -> list[dict]:
    """``eval_episodes`` episodes (one per sub-env) with the hidden parameter at ``value``,
    through the arm's own wrappers (rma: deployed, the policy fed the adaptation ``module``'s
    estimate), the trained normalisation frozen; one row per episode."""

    n = args.eval_episodes
    options = {"hidden_params": {args.hidden: value}}
    venv = normalized(
        arm,
        make_venv(args, arm, n, args.eval_seed, options, module),
        training=False,
        norm_obs=True,
        norm_reward=False,
        clip_obs=10.0,
    )
    venv.obs_rms = trained_venv.obs_rms
    obs = venv.reset()
    returns, done = np.zeros(n), np.zeros(n, dtype=bool)
    errors: list[list[float]] = [[] for _ in range(n)]
    state, episode_start = None, np.ones(n, dtype=bool)
    step, steps = 0, horizon(args)
    while not done.all():
        action, state = model.predict(
            obs, state=state, episode_start=episode_start, deterministic=True
        )
        obs, reward, dones, _ = venv.step(action)
        live = ~done
        returns[live] += reward[live]
        if step >= steps // 2:
            raw = venv.get_original_obs()
            # the env's observation is first in every arm's but VecFrameStack's, whose newest
            # frame is last in its window
            if isinstance(raw, dict):
                frame = raw["observation"]
            elif arm.startswith("frame_stack"):
                frame = raw[:, -(raw.shape[1] // args.frame_stack) :]
            else:
                frame = raw
            error = steady_error(args, frame)
            for i in np.flatnonzero(live & ~dones):
                errors[i].append(float(error[i]))
        done |= dones
        episode_start = dones
        step += 1
    venv.close()
    return [
        {
            "return": float(returns[i]),
            "steady_error": float(np.mean(errors[i])) if errors[i] else float("nan"),
        }
        for i in range(n)
    ]


def splits(args: Args) -> list[tuple[str, float]]:
    return (
        [("train", v) for v in args.train_values]
        + [("interp", v) for v in args.interp_values]
        + [("extrap", v) for v in args.extrap_values]
    )


def run_job(job: tuple[Args, str, int], threads: int) -> dict[str, Any]:
    """One (arm, seed) job of the runner (``run_cells``): :func:`run_one`."""
    return run_one(*job)


def run_one(args: Args, arm: str, seed: int) -> dict[str, Any]:
    """Train and evaluate one (arm, seed) in this process (one torch thread)."""
    import torch

    torch.set_num_threads(1)
    start = time.perf_counter()
    episodes, curve, eval_s, env_steps = train(args, arm, seed)
    total = time.perf_counter() - start
    run = {"arm": arm, "seed": seed, "train_s": total - eval_s, "eval_s": eval_s}
    return {
        "episodes": episodes,
        "curve": [{"arm": arm, "seed": seed} | point for point in curve],
        "run": run | {"env_steps_used": env_steps},
    }


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write ``rows`` (dicts with the same keys) as CSV to ``path``, atomically."""
    atomic_write_text(path, pd.DataFrame(rows).to_csv(index=False))


def per_seed_returns(episodes: Any, arm: str, split: str) -> np.ndarray:
    """``(n_seeds, n_values)``: the mean return per seed and value of one arm on one split."""
    rows = episodes[(episodes.arm == arm) & (episodes.split == split)]
    table = rows.groupby(["seed", "value"])["return"].mean().unstack("value")
    return table.sort_index().to_numpy()


def gap_closed(
    scores: dict[str, np.ndarray],
    arm: str,
    reps: int,
    rng: np.random.Generator,
    reference: tuple[str, ...] = ("blind", "oracle"),
) -> tuple[float, float, float]:
    """The fraction of the oracle gap closed, ``(R - R_blind) / (R_oracle - R_blind)`` on the
    mean over seeds and values, and a 95 % percentile bootstrap interval (seeds resampled
    within each arm)."""

    blind_arm, oracle_arm = reference

    def fraction(per_arm: dict[str, np.ndarray]) -> float:
        blind, oracle = per_arm[blind_arm].mean(), per_arm[oracle_arm].mean()
        return float((per_arm[arm].mean() - blind) / (oracle - blind))

    point = fraction(scores)
    draws = []
    for _ in range(reps):
        sample = {
            name: s[rng.integers(0, len(s), len(s))] for name, s in scores.items()
            if name in (blind_arm, oracle_arm, arm)
        }  # fmt: skip
        draws.append(fraction(sample))
    low, high = np.percentile(draws, [2.5, 97.5])
    return point, float(low), float(high)


def iqm_interval(
    scores: np.ndarray, reps: int, rng: np.random.Generator
) -> tuple[float, float, float]:
    """The interquartile mean of ``(n_runs, n_tasks)`` scores (``rliable.metrics.aggregate_iqm``)
    and its 95 % stratified-bootstrap interval (the runs resampled within each task,
    :func:`sb3_hiddenparam.analysis.stratified_bootstrap`), seeded from ``rng``."""
    from rliable.metrics import aggregate_iqm

    from sb3_hiddenparam.analysis import stratified_bootstrap

    seed = int(rng.integers(2**31))
    return stratified_bootstrap(scores, aggregate_iqm, reps=reps, seed=seed)


def area_under_curve(episodes: Any, arm: str, split: str, env_steps: int) -> np.ndarray:
    """``(n_seeds, n_values)``: the area under the evaluated learning curve up to
    ``env_steps``, divided by it: the mean return over the evaluation budgets up to there
    (equally spaced, :attr:`Args.eval_at`), per seed and value."""
    upto = episodes[episodes.env_steps <= env_steps]
    per_budget = [
        per_seed_returns(upto[upto.env_steps == budget], arm, split)
        for budget in sorted(set(upto.env_steps))
    ]
    return np.mean(per_budget, axis=0)


def summarize(args: Args, episodes: Any, facts: dict[str, float]) -> Any:
    """Per arm, split and budget: the return (mean ± sd over seeds), its IQM and that of the
    area under the curve so far (:func:`area_under_curve`) with their intervals, the gap
    closed."""
    import pandas as pd

    arms = [arm for arm in ALL_ARMS if arm in set(episodes.arm)]
    rows = []
    rng = np.random.default_rng(0)
    for env_steps, split in itertools.product(
        sorted(set(episodes.env_steps)), ("train", "interp", "extrap")
    ):
        at = episodes[(episodes.env_steps == env_steps) & (episodes.split == split)]
        scores = {arm: per_seed_returns(at, arm, split) for arm in arms}
        if not all(s.size for s in scores.values()):
            continue
        for arm in arms:
            iqm, iqm_low, iqm_high = iqm_interval(scores[arm], args.bootstrap_reps, rng)
            area = area_under_curve(episodes, arm, split, env_steps)
            auc, auc_low, auc_high = iqm_interval(area, args.bootstrap_reps, rng)
            seed_means = scores[arm].mean(axis=1)
            row = {
                "env_steps": int(env_steps),
                "split": split,
                "arm": arm,
                "n_seeds": len(seed_means),
                "return_mean": float(seed_means.mean()),
                "return_sd": float(seed_means.std(ddof=1)) if len(seed_means) > 1 else 0.0,
                "iqm": iqm,
                "iqm_low": iqm_low,
                "iqm_high": iqm_high,
                "auc": auc,
                "auc_low": auc_low,
                "auc_high": auc_high,
                "steady_error": float(at[at.arm == arm]["steady_error"].mean()),
            }
            if set(args.gap_reference) <= set(arms):
                frac, low, high = gap_closed(
                    scores, arm, args.bootstrap_reps, rng, args.gap_reference
                )
                row |= {"gap_closed": frac, "gap_closed_low": low, "gap_closed_high": high}
            pre = arm in PRETRAINED
            row["pretrain_transitions"] = facts["pretrain_transitions"] if pre else 0
            row["pretrain_s"] = round(facts["pretrain_s"], 1) if pre else 0.0
            rows.append(row)
    return pd.DataFrame(rows)


def print_table(summary: Any, args: Args) -> None:
    print(
        f"\n{args.env_id} ({args.hidden}; task {args.task}), {summary.env_steps.max()} env "
        f"steps per run, {sorted(set(summary.n_seeds))} seeds per arm. Return: "
        "mean ± sd over seeds; IQM over seeds x values [95% stratified bootstrap], of the "
        "return and of the area under the curve so far (AUC: the mean return over the "
        "budgets up to there); gap closed: (R - R_blind) / (R_oracle - R_blind) [95% "
        "bootstrap over seeds]; err: the steady-state error over the second half (UAV: m "
        "from the set point; pendulum: rad from upright); pre-training: world-model data "
        "(transitions) and seconds"
    )
    head = (
        f"{'steps':>7} {'split':6} {'arm':28} {'return':>14} {'IQM [95% CI]':>24}"
        f" {'AUC IQM [95% CI]':>24} {'gap closed [95% CI]':>22} {'err':>6} {'pre-training':>16}"
    )
    print(head)
    for row in summary.itertuples():
        closed = (
            f"{row.gap_closed:6.2f} [{row.gap_closed_low:5.2f}, {row.gap_closed_high:5.2f}]"
            if hasattr(row, "gap_closed")
            else "-"
        )
        pre = f"{row.pretrain_transitions} / {row.pretrain_s:.0f} s" if row.pretrain_s else "-"
        print(
            f"{row.env_steps:7d} {row.split:6} {row.arm:28} "
            f"{row.return_mean:6.1f} ± {row.return_sd:5.1f} "
            f"{row.iqm:7.1f} [{row.iqm_low:6.1f}, {row.iqm_high:6.1f}] "
            f"{row.auc:7.1f} [{row.auc_low:6.1f}, {row.auc_high:6.1f}] {closed:>22}"
            f" {row.steady_error:6.3f} {pre:>16}"
        )


#: The splits of the final table, and their names there.
SPLIT_NAMES = {"train": "training", "interp": "interpolated", "extrap": "extrapolated"}


def final_table(
    summary: Any, env_steps: int, reference: tuple[str, ...] = ("blind", "oracle")
) -> Any:
    """Per arm at ``env_steps`` and per split: the return (mean ± sd over seeds), its IQM,
    the IQM of the area under the curve and the gap closed, with their intervals (a
    DataFrame of formatted cells)."""
    import pandas as pd

    def cell(row: Any, column: str) -> str:
        if column == "gap_closed" and row.arm in reference:
            return "0" if row.arm == reference[0] else "1"
        value, low, high = (getattr(row, f"{column}{end}") for end in ("", "_low", "_high"))
        return (
            f"{value:.2f} [{low:.2f}, {high:.2f}]"
            if column == "gap_closed"
            else (f"{value:.1f} [{low:.1f}, {high:.1f}]")
        )

    at = summary[summary.env_steps == env_steps].set_index(["split", "arm"], drop=False)
    rows = []
    for arm in dict.fromkeys(at.arm):
        row: dict[str, Any] = {"arm": arm, "seeds": int(at.loc[("train", arm)].n_seeds)}
        for split, name in SPLIT_NAMES.items():
            cells = at.loc[(split, arm)]
            row |= {
                f"{name}: return": f"{cells.return_mean:.1f} ± {cells.return_sd:.1f}",
                f"{name}: IQM [95 % CI]": cell(cells, "iqm"),
                f"{name}: AUC IQM [95 % CI]": cell(cells, "auc"),
                f"{name}: gap closed [95 % CI]": cell(cells, "gap_closed"),
            }
        rows.append(row)
    return pd.DataFrame(rows)


def seed_table(episodes: Any) -> Any:
    """Each arm's and seed's final return (the mean over the values and episodes of a split,
    at the last budget), one column per split."""
    final = episodes[episodes.env_steps == episodes.env_steps.max()]
    table = final.groupby(["arm", "seed", "split"])["return"].mean().unstack("split")
    order = [arm for arm in ALL_ARMS if arm in set(final.arm)]
    table = table.reindex(columns=list(SPLIT_NAMES)).round(1)
    table.columns = [f"{SPLIT_NAMES[split]}: return" for split in table.columns]
    table = table.reset_index()
    table["arm"] = pd.Categorical(table["arm"], order, ordered=True)
    return table.sort_values(["arm", "seed"]).reset_index(drop=True)


def markdown_table(
    summary: Any, env_steps: int, reference: tuple[str, ...] = ("blind", "oracle")
) -> str:
    """The table of the docs: :func:`final_table` as Markdown."""
    table = final_table(summary, env_steps, reference)
    lines = ["| " + " | ".join(table.columns) + " |", "|" + "---|" * len(table.columns)]
    lines += [
        "| " + " | ".join(str(v) for v in row) + " |" for row in table.itertuples(index=False)
    ]
    return "\n".join(lines)


def curve_slopes(curves: Any, share: float = 0.2) -> Any:
    """Per arm, the slope of the training return over the last ``share`` of the env steps
    (a least-squares line per seed, in return per 100 k env steps): mean and sd over seeds;
    and whether the curve has flattened there: the rise the mean slope makes over that share
    is within the seeds' spread (the sd over seeds of their mean return there)."""
    import pandas as pd

    span = share * curves.timesteps.max()
    last = curves[curves.timesteps >= curves.timesteps.max() - span]
    slopes = {
        key: 1e5 * np.polyfit(group.timesteps, group["return"], 1)[0]
        for key, group in last.groupby(["arm", "seed"])
        if group.timesteps.nunique() > 1
    }
    per_seed = pd.Series(slopes, dtype=float)
    per_seed.index = pd.MultiIndex.from_tuples(per_seed.index, names=["arm", "seed"])
    table = per_seed.groupby("arm").agg(["mean", "std"])
    spread = last.groupby(["arm", "seed"])["return"].mean().groupby("arm").std()
    rise = table["mean"].abs() * span / 1e5
    table["flattened"] = (rise <= spread.reindex(table.index) + 1e-9).to_numpy()
    return table


def plot_curves(curves: Any, paths: Sequence[Path], title: str) -> None:
    """Training return (SB3's Monitor, stochastic actions) against env steps: the mean over
    seeds and a 95 % bootstrap band per arm (seaborn)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import seaborn as sns

    data = curves.copy()
    # rollouts end at the same env steps in every run: bin them so seeds line up
    step = max(1, int(data.timesteps.diff().abs().median() or 1)) * 4
    data["env steps"] = (data.timesteps // step + 1) * step
    data = data.groupby(["arm", "seed", "env steps"], as_index=False)["return"].mean()
    # an arm and its deep version share a colour; dashed: the policies one layer deeper (the
    # deep arms, and RecurrentPPO's LSTM + 64-64)
    deep = set(DEEP_ARMS) | set(RECURRENT_ARMS)
    data["hidden layers"] = ["3" if arm in deep else "2" for arm in data.arm]
    data["arm"] = data.arm.str.removesuffix("_deep")
    fig, ax = plt.subplots(figsize=(8.5, 4.2))
    sns.lineplot(
        data=data,
        x="env steps",
        y="return",
        hue="arm",
        hue_order=[arm for arm in ALL_ARMS if arm in set(data.arm)],
        style="hidden layers",
        style_order=["2", "3"],
        errorbar=("ci", 95),
        seed=0,  # the bootstrap of the bands: the same figure from the same runs
        ax=ax,
    )
    ax.set_ylabel("training episode return")
    ax.set_title(f"{title}: mean over seeds, 95% CI")
    sns.move_legend(ax, "upper left", bbox_to_anchor=(1.01, 1), fontsize=8, frameon=False)
    fig.tight_layout()
    for path in paths:  # one figure, saved to each path
        save_figure(fig, path, dpi=120)
    plt.close(fig)


def report(args: Args, facts: dict[str, float]) -> Any:
    import pandas as pd

    episodes = pd.read_csv(args.out / "episodes.csv")
    summary = summarize(args, episodes, facts)
    write_csv(args.out / "summary.csv", summary.to_dict("records"))
    print_table(summary, args)
    if set(args.gap_reference) <= set(summary.arm):
        final = int(summary.env_steps.max())
        table = markdown_table(summary, final, args.gap_reference)
        print(f"\nAt {final} env steps, as a Markdown table:\n" + table)
    curves_path = args.out / "learning_curves.csv"
    curves = pd.read_csv(curves_path) if curves_path.is_file() else None
    if args.table_csv is not None and set(args.gap_reference) <= set(summary.arm):
        csv_table = final_table(summary, int(summary.env_steps.max()), args.gap_reference)
        if curves is not None:
            slopes = curve_slopes(curves)
            for column in ("slope, last 20 % (per 100 k steps)", "flattened"):
                csv_table[column] = [
                    (
                        f"{slopes.loc[arm, 'mean']:.1f} ± {slopes.loc[arm, 'std']:.1f}"
                        if column.startswith("slope")
                        else ("yes" if slopes.loc[arm, "flattened"] else "no")
                    )
                    if arm in slopes.index
                    else ""
                    for arm in csv_table.arm
                ]
        runs_csv = args.out / "runs.csv"
        if runs_csv.is_file():
            seconds = pd.read_csv(runs_csv).groupby("arm")["train_s"].mean()
            csv_table["train s per run"] = [
                f"{seconds[arm]:.0f}" if arm in seconds.index else "" for arm in csv_table.arm
            ]
        write_csv(args.table_csv, csv_table.to_dict("records"))
        seeds_csv = args.table_csv.with_name(f"{args.table_csv.stem}_seeds.csv")
        write_csv(seeds_csv, seed_table(episodes).to_dict("records"))
    if curves is not None:
        env = env_kwargs(args).get("env", args.env_id)
        paths = [args.out / "learning_curves.png", *([args.figure] if args.figure else [])]
        plot_curves(curves, paths, f"{env} ({args.hidden} hidden)")
        final = curves[curves.timesteps > 0.9 * curves.timesteps.max()]
        last = final.groupby(["arm", "seed"])["return"].mean().groupby("arm").agg(["mean", "std"])
        print("training return over the last 10% of steps, mean (sd) over seeds: " + ", ".join(
            f"{arm} {r['mean']:.1f} ({r['std']:.1f})" for arm, r in last.iterrows()
        ))  # fmt: skip
    return summary


#: The fields of :class:`Args` that may differ between a run and the rerun that continues it
#: (which runs, how, where); the rest must be the same.
RESUMABLE_FIELDS = (
    "seeds", "arms", "jobs", "backend", "out", "summarize_only", "table_csv", "figure",
)  # fmt: skip


def settings(args: Args) -> dict[str, Any]:
    """The settings of ``args`` a rerun must share (JSON-able)."""
    return {
        f.name: list(v) if isinstance(v := getattr(args, f.name), tuple) else
        (str(v) if isinstance(v, Path) else v)
        for f in dataclasses.fields(Args)
        if f.name not in (*RESUMABLE_FIELDS, "summarize_from")
    }  # fmt: skip


def resume(args: Args) -> tuple[list[dict], list[dict], list[dict]]:
    """What an earlier run in ``--out`` finished (episodes, curve points, runs), kept and not
    trained again, after checking that it had the same settings (``experiment.json``); a new
    folder starts empty and records its settings.

    :raises ValueError: if the folder's run had other settings (naming them)
    """
    record = args.out / "experiment.json"
    ours = settings(args)
    if record.is_file():
        # a setting newer than the record: the record's run had its default
        defaults = settings(task_defaults(args.task))
        theirs = defaults | json.loads(record.read_text())
        changed = sorted(k for k in ours.keys() | theirs.keys() if ours.get(k) != theirs.get(k))
        if changed:
            raise ValueError(
                f"{args.out} holds a run with other settings ({', '.join(changed)}: "
                + "; ".join(f"{k} was {theirs.get(k)!r}, now {ours.get(k)!r}" for k in changed)
                + "): give another --out, or the same settings to continue it"
            )
    atomic_write_text(record, json.dumps(ours, indent=2) + "\n")
    tables = []
    for name in ("episodes.csv", "learning_curves.csv", "runs.csv"):
        path = args.out / name
        tables.append(pd.read_csv(path).to_dict("records") if path.is_file() else [])
    episodes, curves, runs = tables
    if runs:
        print(f"{args.out}: kept {len(runs)} finished runs (arm x seed); the rest run now")
    return episodes, curves, runs


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.summarize_from:
        for name in ("episodes.csv", "learning_curves.csv", "runs.csv"):
            parts = [Path(d) / name for d in args.summarize_from if (Path(d) / name).is_file()]
            if parts:
                pooled = pd.concat([pd.read_csv(part) for part in parts], ignore_index=True)
                write_csv(args.out / name, pooled.to_dict("records"))
    if args.summarize_only or args.summarize_from:
        episodes_csv = args.out / "episodes.csv"
        arms = set(pd.read_csv(episodes_csv).arm) if episodes_csv.is_file() else args.arms
        report(args, recorded_pretrain(args.out / "runs.csv") or pretrain_facts(args, arms))
        return 0
    facts = pretrain_facts(args, args.arms)
    try:
        episodes, curves, runs = resume(args)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    done = {(run["arm"], int(run["seed"])) for run in runs}
    # the longest runs first, so that parallel workers finish together
    jobs = sorted(
        ((arm, seed) for seed in args.seeds for arm in args.arms if (arm, seed) not in done),
        key=lambda job: (job[0] not in RECURRENT_ARMS, job[1]),
    )

    def finished(outcome: Any) -> None:
        if outcome.status != "finished":  # reported by the runner; the other jobs go on
            return
        result = outcome.value
        episodes.extend(result["episodes"])
        curves.extend(result["curve"])
        pre = result["run"]["arm"] in PRETRAINED
        run = result["run"] | {key: value if pre else 0 for key, value in facts.items()}
        runs.append(run)
        print(
            f"{run['arm']} seed {run['seed']}: trained {args.total_timesteps} steps in "
            f"{run['train_s']:.0f} s, evaluated in {run['eval_s']:.0f} s",
            flush=True,
        )
        # as it goes: a killed run keeps what finished
        write_csv(args.out / "episodes.csv", episodes)
        write_csv(args.out / "runs.csv", runs)
        if curves:
            write_csv(args.out / "learning_curves.csv", curves)

    from sb3_hiddenparam.pipeline import run_cells

    outcomes = run_cells(
        run_job,
        [(args, arm, seed) for arm, seed in jobs],
        [f"{arm} seed {seed}" for arm, seed in jobs],
        backend=args.backend,
        max_workers=args.jobs,
        progress_bar=False,
        on_done=finished,
    )
    if runs:
        report(args, facts)
    total = sum(r["train_s"] + r["eval_s"] for r in runs)
    print(f"compute: {total / 60:.1f} min of one core ({args.jobs} jobs); CSVs in {args.out}")
    return 1 if any(outcome.status == "failed" for outcome in outcomes) else 0


if __name__ == "__main__":
    sys.exit(main())
