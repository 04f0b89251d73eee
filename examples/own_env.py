"""Your own env, end to end: give a standard Gymnasium env hidden parameters, run the pipeline
on it, read the report, and give the run's features to PPO.

Pendulum-v1's mass ``m`` becomes a hidden parameter (uniform in [0.5, 1.5]) through
``gym_hp_envs.HiddenParams``; the pipeline fits the world models and the embedder, scores them
and writes the report folder; PPO is then trained on the env with the run's features
(``HiddenParamVecEnv`` over the same wrapped env, from the run's saved models) and, with the
same budget, without them, and both are evaluated on fresh episodes.

    python examples/own_env.py                                   # the paper's scale (minutes)
    python examples/own_env.py --quick                           # seconds
    python examples/own_env.py --env CartPole-v1 --hidden 'pole_length=uniform(0.25, 1)@length'
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecNormalize

from gym_hp_envs import check_hidden_param_env
from gym_hp_envs.adapt import WRAPPED_ID, parse_hidden
from sb3_hiddenparam.analysis.estimation import summary_table
from sb3_hiddenparam.pipeline import RunFolder, default_config, run_pipeline
from sb3_hiddenparam.sb3 import HiddenParamFeaturesExtractor, HiddenParamVecEnv


def train_and_evaluate(env_kwargs: dict, models, args: argparse.Namespace) -> tuple[float, float]:
    """PPO on the wrapped env, with the run's features (``models``) or without (``None``);
    its mean and sd return on fresh episodes."""

    def wrap(n_envs: int, seed: int) -> VecNormalize:
        venv = make_vec_env(WRAPPED_ID, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
        if models is not None:  # the world model reads raw observations: VecNormalize outside
            venv = HiddenParamVecEnv(venv, models.time_invariant, models.embedder)
            return VecNormalize(venv, norm_obs_keys=["observation"])
        return VecNormalize(venv)

    venv = wrap(args.n_envs, args.seed)
    policy_kwargs = {"features_extractor_class": HiddenParamFeaturesExtractor} if models else {}
    model = PPO(
        "MultiInputPolicy" if models is not None else "MlpPolicy",
        venv,
        n_steps=args.n_steps,
        batch_size=64,
        policy_kwargs=policy_kwargs,
        seed=args.seed,
        device="cpu",
    ).learn(args.timesteps)
    eval_env = wrap(1, args.seed + 1000)
    eval_env.obs_rms, eval_env.training, eval_env.norm_reward = venv.obs_rms, False, False
    mean, std = evaluate_policy(model, eval_env, n_eval_episodes=args.n_eval_episodes)
    return float(mean), float(std)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Pendulum-v1", help="a standard Gymnasium env id")
    parser.add_argument(
        "--hidden",
        nargs="+",
        default=["mass=uniform(0.5, 1.5)@m"],
        help="the hidden parameters, as hp-analyze run --hidden takes them",
    )
    parser.add_argument("--out", default="runs/own_env", help="the run folder")
    parser.add_argument("--quick", action="store_true", help="tiny budgets (seconds)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timesteps", type=int, default=100_000, help="PPO steps per arm")
    args = parser.parse_args(argv)
    args.n_envs, args.n_steps, args.n_eval_episodes = 8, 256, 10
    if args.quick:
        args.timesteps, args.n_envs, args.n_steps, args.n_eval_episodes = 256, 2, 64, 2

    # 1. Wrap the env, and check the whole hidden-parameter contract on it.
    hidden = dict(parse_hidden(item) for item in args.hidden)
    env_kwargs = {"env": args.env, "hidden": hidden}
    env = gym.make(WRAPPED_ID, **env_kwargs)  # gym_hp_envs.HiddenParams(gym.make(args.env), ...)
    check_hidden_param_env(env)
    print(f"{args.env} with {', '.join(hidden)} hidden: the contract holds")
    env.close()

    # 2. Run the pipeline (collect, fit, evaluate, structure, understanding, report).
    config = default_config(WRAPPED_ID, quick=args.quick, seed=args.seed, env_kwargs=env_kwargs)
    result = run_pipeline(config, args.out, progress_bar=not args.quick)

    # 3. Read the report: the estimation table (report.md has it, with the other stages).
    print(summary_table(result.summary).to_string())
    print(f"report: {Path(args.out) / 'report.md'}")

    # 4. PPO with the run's features (its saved models) and without, on the same budget.
    models = RunFolder(args.out).load_models()
    for name, given in (("with the features", models), ("without", None)):
        mean, std = train_and_evaluate(env_kwargs, given, args)
        print(f"PPO {name}: return {mean:.1f} +/- {std:.1f} over {args.n_eval_episodes} episodes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
