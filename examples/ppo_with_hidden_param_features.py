"""Train PPO with hidden-parameter features computed online by a fitted world model.

A single-file walk through the SB3 side (CleanRL style): collect trajectories, fit a
time-invariant world model and its latent bisimulation embedder, wrap the training env in
``VecNormalize(HiddenParamVecEnv(...))``, train PPO with ``HiddenParamFeaturesExtractor``,
evaluate it on a fresh env wrapped the same way (from the saved files), and check that
``model.save`` / ``PPO.load`` round-trips (the same actions, no ``custom_objects``).

    python examples/ppo_with_hidden_param_features.py              # minutes
    python examples/ppo_with_hidden_param_features.py --quick      # seconds
    python examples/ppo_with_hidden_param_features.py --env-id HP-Pusher-v0 --out runs/pusher
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecNormalize

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from sb3_hiddenparam import LatentBisimEmbedder, TimeInvariantWorldModel, collect_trajectories
from sb3_hiddenparam.sb3 import HiddenParamFeaturesExtractor, HiddenParamVecEnv


@dataclass
class Args:
    env_id: str = "HP-MountainCar-v0"
    n_trajectories: int = 2000
    horizon: int = 50
    n_epochs: int = 60
    hidden_size: int = 32
    embedding_dim: int = 16
    embedding_steps: int = 3000
    n_memories: int = 2000
    n_envs: int = 8
    n_steps: int = 512
    total_timesteps: int = 200_000
    n_eval_episodes: int = 10
    seed: int = 0
    torch_threads: int = 0  # 0: torch's default; 1 where other jobs share the cores
    out: str = "runs/ppo_hidden_params"


QUICK = {
    "n_trajectories": 48,
    "horizon": 8,
    "n_epochs": 2,
    "hidden_size": 8,
    "embedding_dim": 4,
    "embedding_steps": 20,
    "n_memories": 64,
    "n_envs": 2,
    "n_steps": 32,
    "total_timesteps": 128,
    "n_eval_episodes": 2,
    "torch_threads": 1,
}


def main(args: Args) -> None:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    quick = args.n_trajectories < 100
    if args.torch_threads > 0:
        th.set_num_threads(args.torch_threads)

    # 1. Fit the world model and the embedder on sticky-policy trajectories (no labels used).
    data = collect_trajectories(
        args.env_id, args.n_trajectories, args.horizon, seed=args.seed, progress_bar=not quick
    )
    world_model = TimeInvariantWorldModel(
        data.observation_space,
        data.action_space,
        hidden_size=args.hidden_size,
        n_epochs=args.n_epochs,
        seed=args.seed,
        progress_bar=not quick,
    ).fit(data)
    embedder = LatentBisimEmbedder(
        world_model,
        embedding_dim=args.embedding_dim,
        n_memories=args.n_memories,
        n_steps=args.embedding_steps,
        seed=args.seed,
        progress_bar=not quick,
    ).fit(data)

    # 2. Wrap: the world model sees the raw observations, so VecNormalize goes outside.
    hidden_param_env = HiddenParamVecEnv(
        make_vec_env(args.env_id, n_envs=args.n_envs, seed=args.seed), world_model, embedder
    )
    # only the env's observation is normalised: the features keep their scale (docs/sb3.md)
    venv = VecNormalize(hidden_param_env, norm_obs_keys=["observation"])
    print(f"observation space: {venv.observation_space}")

    # 3. Train PPO on the Dict observations, the features through a small MLP.
    model = PPO(
        "MultiInputPolicy",
        venv,
        n_steps=args.n_steps,
        batch_size=64,
        policy_kwargs={
            "features_extractor_class": HiddenParamFeaturesExtractor,
            "features_extractor_kwargs": {"features_net_arch": [64]},
        },
        seed=args.seed,
        verbose=0,
    ).learn(args.total_timesteps)

    # 4. Save: the policy (SB3's zip), the normalisation (SB3's VecNormalize file) and the
    #    wrapper with its world model and embedder (one safetensors archive, no pickle).
    model.save(out / "ppo.zip")
    venv.save(str(out / "vec_normalize.pkl"))
    hidden_param_env.save(out / "hidden_param_vec_env.safetensors")

    # 5. Evaluate on a fresh env, wrapped the same way from the saved files.
    eval_env = VecNormalize.load(
        str(out / "vec_normalize.pkl"),
        HiddenParamVecEnv.load(
            out / "hidden_param_vec_env.safetensors",
            make_vec_env(args.env_id, n_envs=1, seed=args.seed + 1000),
        ),
    )
    eval_env.training = False
    eval_env.norm_reward = False
    mean, std = evaluate_policy(model, eval_env, n_eval_episodes=args.n_eval_episodes)
    print(f"evaluation: return {mean:.2f} +/- {std:.2f} over {args.n_eval_episodes} episodes")

    # 6. The round trip: PPO.load with no custom_objects gives the same actions and values.
    loaded = PPO.load(out / "ppo.zip", device=model.device)
    obs = eval_env.reset()
    same, max_value_diff, n_obs = True, 0.0, 0
    for _ in range(100):
        action, _ = model.predict(obs, deterministic=True)
        loaded_action, _ = loaded.predict(obs, deterministic=True)
        same &= bool(np.array_equal(action, loaded_action))
        with th.no_grad():
            values = [
                m.policy.predict_values(m.policy.obs_to_tensor(obs)[0]) for m in (model, loaded)
            ]
        max_value_diff = max(max_value_diff, float((values[0] - values[1]).abs().max()))
        n_obs += len(action)
        obs, *_ = eval_env.step(action)
    print(f"model.save -> {out / 'ppo.zip'}; PPO.load(path) without custom_objects")
    print(
        f"PPO.load round trip: same actions: {same} on {n_obs} observations, "
        f"max |value difference| {max_value_diff:.2e}"
    )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a tiny budget (seconds)")
    for field in dataclasses.fields(Args):
        parser.add_argument(
            f"--{field.name.replace('_', '-')}", type=type(field.default), default=None
        )
    parsed = parser.parse_args()
    values = {
        f.name: getattr(parsed, f.name)
        for f in dataclasses.fields(Args)
        if getattr(parsed, f.name) is not None
    }
    main(Args(**{**(QUICK if parsed.quick else {}), **values}))
