"""HP-Pusher-v0's physics check under random actions: how often the arm moves the ball, and
how fast the joints and the ball move, by torque strength.

``tests/test_pusher_env.py`` checks the same on 20 episodes per strength; this file measures
the table of ``docs/results/environments.md`` (HP-Pusher-v0; 1000 episodes per strength, about
10 s; ``--quick``: 50, seconds) and writes it:

    python scripts/env_checks/pusher_checks.py --csv-dir docs/results

writes ``docs/results/env_checks_pusher.csv`` (columns ``strength, ball moved, mean abs. joint
velocity, max abs. joint velocity, max ball speed``); without ``--csv-dir`` it only prints it.

For each strength of the default prior, the same episodes (``reset(seed=0)`` with the strength
fixed, so the same starts) run the same random actions (uniform in ``[-1, 1]^2``, new at every
step) with the vector env's ``rollout_open_loop`` for 100 steps:

- **Ball moved**: the share of the episodes in which the ball ends more than 1 mm from its
  start after 30 steps (in brackets: after 100 steps).
- **Joint velocities** (shoulder, elbow; rad/s): the mean and the largest absolute value over
  the 30-step episodes (the observations at steps 0 to 30); **max ball speed** (m/s) likewise.
- Physics errors (``terminated`` of ``rollout_open_loop``) are counted and printed.
"""

from __future__ import annotations

import time

import docs_tables  # this folder's shared command line
import numpy as np
import pandas as pd

from gym_hp_envs.pusher import HPPusherVectorEnv
from gym_hp_envs.pusher.pusher import DEFAULT_HIDDEN_PARAM_VALUES

#: The file ``--csv-dir`` writes (the docs' table).
CSV_NAMES = {"checks": "env_checks_pusher.csv"}
COLUMNS = [
    "strength",
    "ball moved",
    "mean abs. joint velocity",
    "max abs. joint velocity",
    "max ball speed",
]
STRENGTHS = DEFAULT_HIDDEN_PARAM_VALUES["torque_strength"]
#: Steps of the episodes the joint and ball speeds are measured on, and of the long ones.
SHORT, LONG = 30, 100
#: How far (m) the ball must end from its start to count as moved.
MOVED = 1e-3


def random_rollouts(strength: float, n: int, steps: int = LONG, seed: int = 0) -> dict:
    """``n`` episodes with the torque strength fixed, from ``reset(seed=seed)``, under uniform
    random actions (seeded with ``seed``: the same for every strength): the observations
    ``(n, steps + 1, 12)`` and the physics errors ``(n, steps)``."""
    envs = HPPusherVectorEnv(num_envs=n, max_episode_steps=steps)
    envs.reset(seed=seed, options={"hidden_params": {"torque_strength": strength}})
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(n, steps, 2))
    observations, terminated, _ = envs.rollout_open_loop(actions)
    envs.close()
    return {"observations": observations, "terminated": terminated}


def figures(run: dict, short: int = SHORT) -> dict[str, np.ndarray | float]:
    """The table's figures of one strength's rollouts."""
    obs = run["observations"].astype(np.float64)
    start = obs[:, 0, 6:8]
    moved = [np.linalg.norm(obs[:, t, 6:8] - start, axis=1) > MOVED for t in (short, -1)]
    joints = np.abs(obs[:, : short + 1, 4:6])
    ball_speed = np.linalg.norm(obs[:, : short + 1, 8:10], axis=2)
    return {
        "moved short": float(moved[0].mean()),
        "moved long": float(moved[1].mean()),
        "joint mean": joints.mean(axis=(0, 1)),
        "joint max": joints.max(axis=(0, 1)),
        "ball max": float(ball_speed.max()),
        "physics errors": int(run["terminated"].any(axis=1).sum()),
    }


def measure(n: int = 1000) -> pd.DataFrame:
    """The table: one row per strength."""
    start = time.perf_counter()
    rows = []
    for strength in STRENGTHS:
        f = figures(random_rollouts(strength, n))
        rows.append(
            (
                f"{strength}",
                f"{100 * f['moved short']:.0f} % ({100 * f['moved long']:.0f} %)",
                ", ".join(f"{v:.2f}" for v in f["joint mean"]),
                ", ".join(f"{v:.1f}" for v in f["joint max"]),
                f"{f['ball max']:.2f} m/s",
            )
        )
        print(" | ".join(rows[-1]), f"| physics errors in {f['physics errors']} episodes")
    print(f"({n} episodes per strength, {time.perf_counter() - start:.0f} s)")
    return pd.DataFrame(rows, columns=COLUMNS)


#: The command line: ``--csv-dir DIR`` and ``--quick`` (``docs_tables.command``).
main = docs_tables.command(
    __doc__,
    CSV_NAMES,
    lambda quick: {"checks": measure(50 if quick else 1000)},
    "50 episodes per strength (seconds)",
)


if __name__ == "__main__":
    raise SystemExit(main())
