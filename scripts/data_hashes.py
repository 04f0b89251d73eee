"""Record (or compare) SHA-256 hashes of the data every env gives for fixed seeds.

Used to show that a refactor of ``gym_hp_envs`` or ``collect_trajectories`` changes no bit of
the data: run it before the change with ``--out before.json``, after it with
``--compare before.json``. It covers ``collect_trajectories`` (both policies, the ``step`` and
the batched-rollout paths, and the pipeline's paper-scale collection), single-env episodes
through termination and truncation, and vector-env runs across autoresets.

    python scripts/data_hashes.py --out hashes.json
    python scripts/data_hashes.py --compare hashes.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys

import gymnasium as gym
import numpy as np

import gym_hp_envs  # noqa: F401
from sb3_hiddenparam import collect_trajectories
from sb3_hiddenparam.pipeline import default_config

#: (label, env id, env kwargs)
CONFIGS = [
    ("mountain_car", "HP-MountainCar-v0", {}),
    (
        "mountain_car_range",
        "HP-MountainCar-v0",
        {"hidden_param_range": {"gravity_scale": (0.3, 1.5)}},
    ),
    ("pusher", "HP-Pusher-v0", {}),
    ("uav_payload", "HP-UAV-v0", {}),
    ("uav_temperature", "HP-UAV-v0", {"hidden": "ambient_temperature"}),
]


def _sha(*arrays: np.ndarray) -> str:
    sha = hashlib.sha256()
    for array in arrays:
        array = np.ascontiguousarray(array)
        sha.update(f"{array.dtype.str}{array.shape}".encode())
        sha.update(array.tobytes())
    return sha.hexdigest()[:16]


def _dataset_hash(data) -> str:
    hidden = data.hidden_params.to_numpy(dtype=np.float64)
    return _sha(data.observations, data.actions, hidden, data.lengths)


def _single_env_hash(env_id: str, kwargs: dict, seed: int, steps: int = 600) -> str:
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(seed)
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    out = [obs, np.array([v for _, v in sorted(info["hidden_params"].items())])]
    for _ in range(steps):
        action = env.action_space.sample()
        obs, reward, terminated, truncated, info = env.step(action)
        out += [obs, np.array([reward, terminated, truncated], dtype=np.float64)]
        out.append(np.array(list(info["hidden_params"].values()), dtype=np.float64))
        if terminated or truncated:
            obs, info = env.reset(options={"hidden_params": {}} if rng.random() < 0.5 else None)
            out.append(obs)
            out.append(np.array(list(info["hidden_params"].values()), dtype=np.float64))
    env.close()
    return _sha(*[np.asarray(x, dtype=np.float64) for x in out])


def _vector_env_hash(env_id: str, kwargs: dict, seed: int, steps: int = 450) -> str:
    envs = gym.make_vec(env_id, num_envs=8, **kwargs)
    envs.action_space.seed(seed)
    obs, info = envs.reset(seed=seed)
    out = [obs] + [
        np.asarray(v, dtype=np.float64) for k, v in sorted(info["hidden_params"].items())
    ]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        out += [obs, reward, terminated, truncated]
        out += [np.asarray(v, dtype=np.float64) for k, v in sorted(info["hidden_params"].items())]
    # a reset with an override, then more steps
    name = sorted(info["hidden_params"])[0]
    value = float(np.asarray(info["hidden_params"][name])[0])
    obs, info = envs.reset(options={"hidden_params": {name: value}})
    out.append(obs)
    for _ in range(50):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        out += [obs, reward, terminated, truncated]
    envs.close()
    return _sha(*[np.asarray(x, dtype=np.float64) for x in out])


def compute(seeds: list[int]) -> dict[str, str]:
    hashes: dict[str, str] = {}
    for label, env_id, kwargs in CONFIGS:
        for seed in seeds:
            for policy in ("random", "sticky"):
                data = collect_trajectories(
                    env_id,
                    300,
                    50,
                    policy=policy,
                    seed=seed,
                    env_kwargs=kwargs,
                    progress_bar=False,
                )
                hashes[f"{label}/collect/{policy}/seed{seed}"] = _dataset_hash(data)
            if env_id == "HP-Pusher-v0":
                data = collect_trajectories(
                    env_id,
                    64,
                    30,
                    policy="sticky",
                    seed=seed,
                    use_rollout=False,
                    progress_bar=False,
                )
                hashes[f"{label}/collect/sticky-step/seed{seed}"] = _dataset_hash(data)
            hashes[f"{label}/single/seed{seed}"] = _single_env_hash(env_id, kwargs, seed)
            hashes[f"{label}/vector/seed{seed}"] = _vector_env_hash(env_id, kwargs, seed)
        # the pipeline's own collection at the paper's scale, seed 0
        config = default_config(env_id, env_kwargs=kwargs)
        data = collect_trajectories(
            env_id,
            config.n_train,
            config.horizon,
            policy=config.policy,
            hold_probability=config.hold_probability,
            seed=0,
            env_kwargs=kwargs,
            progress_bar=False,
        )
        hashes[f"{label}/pipeline/seed0"] = _dataset_hash(data)
        print(label, "done", file=sys.stderr)
    return hashes


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="write the hashes to this JSON file")
    parser.add_argument("--compare", help="compare with the hashes in this JSON file")
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 (default 3)")
    args = parser.parse_args()
    hashes = compute(list(range(args.seeds)))
    if args.out:
        with open(args.out, "w") as file:
            json.dump(hashes, file, indent=1, sort_keys=True)
    if args.compare:
        with open(args.compare) as file:
            expected = json.load(file)
        differ = [k for k in expected if hashes.get(k) != expected[k]]
        missing = [k for k in expected if k not in hashes]
        print(f"{len(expected) - len(differ)} of {len(expected)} hashes identical")
        for key in differ:
            print(f"  DIFFERS: {key}: {expected[key]} -> {hashes.get(key)}")
        return 1 if differ or missing else 0
    print(f"{len(hashes)} hashes computed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
