"""HP-PuckTow-v0's physics check under the sticky random policy: how each hidden parameter
shows in the towed puck's motion.

``tests/test_puck_tow_env.py`` runs it on a few hundred episodes; this file measures the
table of ``docs/results/environments.md`` (HP-PuckTow-v0; 4000 episodes of 50 steps, 1000 per
fixed value and of 100 steps, under half a minute; ``--quick``: 400 and 100, a few seconds)
and writes it:

    python scripts/env_checks/puck_tow_checks.py --csv-dir docs/results

writes ``docs/results/env_checks_puck_tow.csv`` (columns ``check, measurement, value``);
without ``--csv-dir`` it only prints it.

- **Pulls** (``tow_fit``): away from the walls and the pusher, a step changes the puck's
  velocity by ``((F - DRAG v) / puck_mass - table_friction * g * v / |v|) dt``, with ``F``
  the tether's force (known from the two positions and the stiffness) and ``v`` the puck's
  velocity (both taken as the means of the step's two ends: to first order in the step). That
  is linear in ``(1 / puck_mass, table_friction)``: the least-squares pair over an episode's
  free steps (both velocity components) reads both parameters, the mass from the pull and the
  drag (along the tether), the friction from the constant deceleration (along the velocity).
- **Identifiability**: as in ``puck_push_checks.py``, the held-out R² of a linear regression
  of each parameter on these statistics, both varying over HP-PuckTow-v0's default prior.
- **Moving**: the share of the steps in which the puck moves, per quarter of a 100-step
  episode.
"""

from __future__ import annotations

import time

import docs_tables  # this folder's shared command line
import numpy as np
import pandas as pd
from puck_push_checks import _away_from_walls, heldout_r2, sticky_rollouts

from gym_hp_envs.puck.physics import DRAG, DT, GRAVITY, TETHER_STIFFNESS, PuckTables
from gym_hp_envs.puck.tow import TOW_HIDDEN_PARAM_RANGES

#: The file ``--csv-dir`` writes (the docs' table).
CSV_NAMES = {"checks": "env_checks_puck_tow.csv"}
#: The fixed values: every friction with every mass (kg).
FIXED_FRICTIONS, FIXED_MASSES = (0.05, 0.15, 0.25), (0.2, 0.6, 1.0)

#: HP-PuckTow-v0's defaults, for ``sticky_rollouts`` (which builds HPPuckPushVectorEnv).
TOW_KWARGS = {
    "tether_stiffness": TETHER_STIFFNESS,
    "hidden_param_range": dict(TOW_HIDDEN_PARAM_RANGES),
}


def tow_fit(obs, contacts, stiffness=TETHER_STIFFNESS):
    """Each episode's least-squares ``(1 / puck_mass, table_friction)`` from its free steps
    (no pusher contact, away from the walls, the puck moving at both ends): the friction and
    the mass it gives (NaN with fewer than 3 such steps), each ``(n,)``."""
    tables = PuckTables(1, stiffness)
    n = obs.shape[1]
    force = np.stack([tables.tether_force(o[:, 0:2], o[:, 4:6]) for o in obs])  # (steps + 1, n, 2)
    mean_force = (force[1:] + force[:-1]) / 2
    v = obs[..., 6:8]
    mean_v = (v[1:] + v[:-1]) / 2
    speed = np.linalg.norm(v, axis=-1)
    heading = mean_v / np.maximum(np.linalg.norm(mean_v, axis=-1, keepdims=True), 1e-12)
    acceleration = np.diff(v, axis=0) / DT
    away = _away_from_walls(obs)
    free = ~contacts & away[:-1] & away[1:] & (speed[:-1] > 0) & (speed[1:] > 0)
    pull = mean_force - DRAG * mean_v  # times 1 / puck_mass
    brake = -GRAVITY * heading  # times table_friction
    friction, mass = np.full(n, np.nan), np.full(n, np.nan)
    for i in range(n):
        use = free[:, i]
        if use.sum() < 3:
            continue
        x = np.column_stack([pull[use, i].ravel(), brake[use, i].ravel()])
        inverse_mass, mu = np.linalg.lstsq(x, acceleration[use, i].ravel(), rcond=None)[0]
        friction[i] = mu
        mass[i] = 1.0 / inverse_mass if inverse_mass > 0 else np.nan
    return friction, mass


def moving_by_quarter(obs):
    """The share of the steps in which the puck moves, per quarter of the episode (4,)."""
    moving = np.hypot(obs[1:, :, 6], obs[1:, :, 7]) > 0
    return [float(part.mean()) for part in np.array_split(moving, 4, axis=0)]


def percent(x, digits=0):
    return f"{100 * x:.{digits}f} %"


def measure(n=4000, steps=50, n_fixed=1000, long_steps=100):
    """The table: one row per check, ``check, measurement, value``."""
    start = time.perf_counter()
    rows = []

    def row(check, measurement, value):
        rows.append((check, measurement, value))
        print(f"  {check} | {measurement} | {value}")

    obs, _, contacts, params = sticky_rollouts(n, steps, 0, **TOW_KWARGS)
    print(f"HP-PuckTow-v0: {n} episodes of {steps} steps, sticky random policy, default prior")
    row(
        "contacts",
        "episodes in which the pusher touches the puck",
        percent(contacts.any(axis=0).mean()),
    )
    friction, mass = tow_fit(obs, contacts)
    row(
        "pulls", "episodes with at least three free steps", percent(np.isfinite(friction).mean(), 1)
    )
    long_obs = sticky_rollouts(n_fixed, long_steps, 5, **TOW_KWARGS)[0]
    row(
        "moving",
        f"steps in which the puck moves, per quarter of a {long_steps}-step episode "
        f"({n_fixed} episodes)",
        ", ".join(percent(share) for share in moving_by_quarter(long_obs)),
    )
    r2 = {}
    for label, stat in (("friction", friction), ("mass", mass)):
        for name in ("table_friction", "puck_mass"):
            r2[label, name], share = heldout_r2(stat, params[name])
            print(
                f"  R² of {name} from the fit's {label}: {r2[label, name]:.3f} "
                f"({share:.0%} of the episodes)"
            )
    both = np.column_stack([friction, mass])
    for name in ("table_friction", "puck_mass"):
        print(f"  R² of {name} from both: {heldout_r2(both, params[name])[0]:.3f}")
    row(
        "identifiability (held-out R²)",
        "the fit's friction: the true friction / the mass",
        f"{r2['friction', 'table_friction']:.3f} / {r2['friction', 'puck_mass']:.3f}",
    )
    row(
        "identifiability (held-out R²)",
        "the fit's mass: the true mass / the friction",
        f"{r2['mass', 'puck_mass']:.3f} / {r2['mass', 'table_friction']:.3f}",
    )
    print(f"\nmedians of the fit at fixed values ({n_fixed} episodes each)")
    medians = {}
    for mu in FIXED_FRICTIONS:
        for m in FIXED_MASSES:
            o, _, c, _ = sticky_rollouts(
                n_fixed,
                steps,
                1,
                {"hidden_params": {"puck_mass": m, "table_friction": mu}},
                **TOW_KWARGS,
            )
            f, mm = tow_fit(o, c)
            medians[mu, m] = float(np.nanmedian(f)), float(np.nanmedian(mm))
            print(
                f"  friction {mu:.2f}, mass {m:.1f} kg: friction {medians[mu, m][0]:.4f}, "
                f"mass {medians[mu, m][1]:.3f} kg"
            )
    worst = max(max(abs(f / mu - 1), abs(mm / m - 1)) for (mu, m), (f, mm) in medians.items())
    row(
        f"fixed values (friction {', '.join(map(str, FIXED_FRICTIONS))} by mass "
        f"{', '.join(map(str, FIXED_MASSES))} kg; {n_fixed} episodes each)",
        "medians of the fit against the truth",
        f"within {np.ceil(1000 * worst) / 10:.1f} %",
    )
    for mu, m in (
        (max(FIXED_FRICTIONS), min(FIXED_MASSES)),
        (min(FIXED_FRICTIONS), max(FIXED_MASSES)),
    ):
        row(
            "fixed values",
            f"friction {mu} and {m} kg: median friction and mass",
            f"{medians[mu, m][0]:.4f} and {medians[mu, m][1]:.3f} kg",
        )
    row(
        "run time",
        f"{n} episodes of {steps} steps, and {n_fixed} per fixed value and of {long_steps} steps "
        "(the whole script)",
        f"{time.perf_counter() - start:.0f} s",
    )
    return pd.DataFrame(rows, columns=["check", "measurement", "value"])


#: The command line: ``--csv-dir DIR`` and ``--quick`` (``docs_tables.command``).
main = docs_tables.command(
    __doc__,
    CSV_NAMES,
    lambda quick: {"checks": measure(400, 50, 100) if quick else measure()},
    "400 episodes, 100 per fixed value (seconds)",
)


if __name__ == "__main__":
    raise SystemExit(main())
