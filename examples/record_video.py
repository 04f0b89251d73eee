"""Record a video of each HP-* environment with SB3's ``VecVideoRecorder``.

The envs are made with SB3's ``make_vec_env`` and its defaults (which pass
``render_mode="rgb_array"``), stepped with random actions and recorded to MP4 by
``VecVideoRecorder`` (which needs moviepy: ``pip install -e ".[video]"``). On a machine
without a display this works as is: pygame draws offscreen and ``import gym_hp_envs`` sets
``MUJOCO_GL=egl`` for MuJoCo when it is unset.

    python examples/record_video.py                      # every env, 200 steps, into videos/
    python examples/record_video.py --env HP-UAV-v0 --steps 400
    python examples/record_video.py --quick --out /tmp/videos   # 10 steps per env
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecVideoRecorder

from gym_hp_envs import ENV_IDS  # registers the HP-* ids


def record(env_id: str, out: Path, steps: int, seed: int = 0) -> Path:
    """Record ``steps`` random-action steps of ``env_id`` from ``reset`` into an MP4 file.

    :param env_id: a registered env id.
    :param out: the folder of the video.
    :param steps: the video's length in steps (it has ``steps + 1`` frames).
    :param seed: the seed of the env and of the actions.
    :return: the path of the video.
    """
    venv = make_vec_env(env_id, n_envs=1, seed=seed)
    recorder = VecVideoRecorder(
        venv,
        str(out),
        record_video_trigger=lambda step: step == 0,
        video_length=steps,
        name_prefix=env_id,
    )
    recorder.reset()
    space = venv.action_space
    space.seed(seed)
    for _ in range(steps):
        recorder.step(np.array([space.sample()]))
    path = Path(recorder.video_path)
    recorder.close()
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", action="append", help="env id (repeatable; default: all)")
    parser.add_argument("--steps", type=int, default=200, help="steps per video (default 200)")
    parser.add_argument("--out", type=Path, default=Path("videos"), help="output folder")
    parser.add_argument("--quick", action="store_true", help="10 steps per video")
    args = parser.parse_args(argv)
    steps = 10 if args.quick else args.steps
    for env_id in args.env or ENV_IDS:
        gym.spec(env_id)  # a clear error for an unknown id
        path = record(env_id, args.out, steps)
        print(f"{env_id}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
