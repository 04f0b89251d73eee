"""Save one ``rgb_array`` frame of each environment's renderer as a PNG in ``docs/_static/``.

Every env registered by ``gym_hp_envs`` is made with ``render_mode="rgb_array"``, reset with a
fixed seed and stepped with a fixed policy (a sticky random one; for HP-UAV-v0 a simple
waypoint controller, so that the picture shows a flight into the collection zone), then
rendered once: ``docs/_static/render_<env id>.png``. Headless machines need no display
(pygame draws offscreen; MuJoCo uses ``MUJOCO_GL=egl``, set by ``import gym_hp_envs``).

    python scripts/render_frames.py [--out docs/_static]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from matplotlib import image

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)

#: (env id, steps before the frame, seed)
FRAMES = [
    ("HP-MountainCar-v0", 60, 1),
    ("HP-Pusher-v0", 25, 2),
    ("HP-PuckPush-v0", 3, 1),
    ("HP-PuckTow-v0", 20, 1),
    ("HP-UAV-v0", 180, 4),
    ("HP-UAVHover-v0", 150, 4),
]


def sticky_actions(space: gym.Space, steps: int, seed: int) -> list:
    """Random actions, each kept with probability 0.8."""
    space.seed(seed)
    rng = np.random.default_rng(seed)
    actions, action = [], space.sample()
    for _ in range(steps):
        if rng.random() > 0.8:
            action = space.sample()
        actions.append(action)
    return actions


def fly_to_target(obs: np.ndarray) -> np.ndarray:
    """A waypoint controller for HP-UAV-v0: to the target centre at 10 m altitude."""
    x, y, z, _, _, yaw, vx, vy, vz = obs[:9]
    ax, ay = -0.08 * x - 0.5 * vx, -0.08 * y - 0.5 * vy  # wanted horizontal acceleration
    forward = ax * math.cos(yaw) + ay * math.sin(yaw)
    left = -ax * math.sin(yaw) + ay * math.cos(yaw)
    tilt = 9.81 * math.tan(math.radians(20.0))
    thrust = 0.3 * (10.0 - z) - 0.8 * vz
    return np.clip([thrust, -left / tilt, forward / tilt, 0.3], -1.0, 1.0).astype(np.float32)


def render_frame(env_id: str, steps: int, seed: int) -> np.ndarray:
    """The ``rgb_array`` frame of ``env_id`` after ``steps`` steps from ``reset(seed=seed)``."""
    env = gym.make(env_id, render_mode="rgb_array")
    obs, _ = env.reset(seed=seed)
    for action in sticky_actions(env.action_space, steps, seed):
        if env_id.startswith("HP-UAV"):
            action = fly_to_target(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    frame = env.render()
    env.close()
    return np.asarray(frame)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    root = Path(__file__).resolve().parents[1]
    parser.add_argument("--out", type=Path, default=root / "docs" / "_static")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for env_id, steps, seed in FRAMES:
        frame = render_frame(env_id, steps, seed)
        path = args.out / f"render_{env_id}.png"
        image.imsave(path, frame)
        print(f"{path}: {frame.shape[1]} x {frame.shape[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
