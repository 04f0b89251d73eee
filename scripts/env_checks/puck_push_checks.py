"""HP-PuckPush-v0's physics checks under the sticky random policy: how often the pusher hits
the puck, and how each hidden parameter shows in the motion.

``tests/test_puck_push_env.py`` runs them on a few hundred episodes; this file measures the
tables of ``docs/results/environments.md`` (HP-PuckPush-v0; 4000 episodes, 1000 per fixed
value, about half a minute; ``--quick``: 400 and 100, a few seconds) and writes them:

    python scripts/env_checks/puck_push_checks.py --csv-dir docs/results

writes ``env_checks_puck_push.csv`` (columns ``check, measurement, value``),
``env_checks_puck_push_friction.csv`` (the medians at fixed friction) and
``env_checks_puck_push_mass.csv`` (at fixed mass) into ``docs/results``; without
``--csv-dir`` it only prints them.

- **Contacts and slides**: the share of 50-step episodes in which the pusher touches the
  puck (centres at most 1 mm further apart than the radii, after any substep), and the share
  of the steps in which the puck moves, and of those, the free slides (below).
- **Slides**: on a free slide (no pusher contact, both bodies further from the walls than
  the puck can travel in a step, the puck moving at both ends of the step) the puck's speed
  falls by ``(table_friction * g + DRAG / puck_mass * v) * dt`` (to first order in the
  drag's decay per step, at most 0.125): a least-squares line of the episode's free-slide
  decelerations against the mean speed has the friction's deceleration as its intercept and
  ``DRAG / puck_mass`` as its slope, so each slide reads both parameters (``slide_fit``).
- **Contacts** (mass): the env's start makes contacts rare, so they are checked from
  ``contact_starts`` (the puck sliding towards the pusher from a few cm away, as the first
  version of the env started). Over the steps with a pusher-puck contact (away from the walls), the
  contact's impulse on the pusher is ``J = m_p (command - dv_pusher)`` (the drive's command
  is known from the observation and the action), and the puck takes ``J = m (dv_puck +
  losses)``, the losses to friction and drag taken from the slide fit: the least-squares
  ``m`` of the episode's contact steps.
- **Identifiability**: a linear regression of each parameter on these statistics, fitted
  on half of the episodes, R² on the other half (over the episodes where the statistic
  exists), both parameters varying over the default prior.
"""

from __future__ import annotations

import time

import docs_tables  # this folder's shared command line
import numpy as np
import pandas as pd

from gym_hp_envs.puck.physics import (
    DRAG,
    DT,
    GRAVITY,
    PUCK_RADIUS,
    PUSHER_MASS,
    PUSHER_RADIUS,
    TABLE_HALF,
    PuckTables,
)
from gym_hp_envs.puck.push import HPPuckPushVectorEnv
from sb3_hiddenparam.data import DEFAULT_HOLD_PROBABILITY, make_policy

#: How close the centres must come (beyond the sum of the radii) to count as a contact (m).
CONTACT_TOLERANCE = 1e-3
#: The files ``--csv-dir`` writes (the docs' tables).
CSV_NAMES = {
    "checks": "env_checks_puck_push.csv",
    "friction": "env_checks_puck_push_friction.csv",
    "mass": "env_checks_puck_push_mass.csv",
}
#: The fixed values of the tables, and the other parameter's value at each.
FRICTIONS, FRICTION_TABLE_MASS = (0.02, 0.04, 0.06, 0.08, 0.1), 0.5
MASSES, MASS_TABLE_FRICTION = (0.2, 0.4, 0.6, 0.8, 1.0), 0.05


def sticky_rollouts(n, steps, seed, options=None, **kwargs):
    """``n`` episodes of ``steps`` steps under ``sb3_hiddenparam``'s sticky random policy.

    :return: observations float64 ``(steps + 1, n, 10)``, actions ``(steps, n, 2)``,
        pusher-puck contacts bool ``(steps, n)`` and the hidden parameters (by name, ``(n,)``).
    """
    envs = HPPuckPushVectorEnv(num_envs=n, max_episode_steps=steps + 1, **kwargs)
    obs, info = envs.reset(seed=seed, options=options)
    tables = envs.tables
    touching = np.zeros(n, dtype=bool)

    def after_substep():
        state = tables.state()
        gap = np.hypot(state[:, 0] - state[:, 4], state[:, 1] - state[:, 5])
        touching[:] |= gap <= PUSHER_RADIUS + PUCK_RADIUS + CONTACT_TOLERANCE

    step = tables.step
    tables.step = lambda actions: step(actions, after_substep)  # this instance only
    policy = make_policy(
        "sticky", envs.single_action_space, hold_probability=DEFAULT_HOLD_PROBABILITY
    )
    rng = np.random.default_rng(seed + 1)
    observations, actions, contacts = [obs], [], []
    previous = None
    for _ in range(steps):
        previous = policy(obs, rng, previous)
        touching[:] = False
        obs, *_ = envs.step(previous)
        observations.append(obs)
        actions.append(np.asarray(previous, dtype=np.float64))
        contacts.append(touching.copy())
    params = {name: values.copy() for name, values in info["hidden_params"].items()}
    return np.stack(observations).astype(np.float64), np.stack(actions), np.stack(contacts), params


def contact_starts(n, seed):
    """``n`` start observations ``(n, 10)`` that begin with a collision: the puck uniform in
    ``[-0.3, 0.3]^2`` m sliding towards the resting pusher (0.3 to 1 m/s, heading within
    0.3 rad of the line of centres), the gap between them 0.5 to 5 cm; the goal at the origin.
    For ``reset(options={"initial_state": ...})``."""
    rng = np.random.default_rng(seed)
    puck = rng.uniform(-0.3, 0.3, size=(n, 2))
    side = rng.uniform(-np.pi, np.pi, size=n)
    distance = PUSHER_RADIUS + PUCK_RADIUS + rng.uniform(0.005, 0.05, size=n)
    heading = side + rng.uniform(-0.3, 0.3, size=n)
    speed = rng.uniform(0.3, 1.0, size=n)
    obs = np.zeros((n, 10), dtype=np.float32)
    obs[:, 0] = puck[:, 0] + distance * np.cos(side)
    obs[:, 1] = puck[:, 1] + distance * np.sin(side)
    obs[:, 4:6] = puck
    obs[:, 6] = speed * np.cos(heading)
    obs[:, 7] = speed * np.sin(heading)
    return obs


def moving_steps(obs, contacts):
    """The share of the steps in which the puck moves, and of those the free slides."""
    speed = np.hypot(obs[..., 6], obs[..., 7])
    away = _away_from_walls(obs)
    moving = speed[:-1] > 0
    free = moving & ~contacts & away[:-1] & away[1:]
    return float(moving.mean()), float(free.sum() / max(moving.sum(), 1))


def _away_from_walls(obs, margin=0.02):
    """Whether both bodies are further from the walls than they can travel in a step,
    ``(steps + 1, n)``."""
    speed = np.maximum(np.hypot(obs[..., 2], obs[..., 3]), np.hypot(obs[..., 6], obs[..., 7]))
    limit = TABLE_HALF - max(PUCK_RADIUS, PUSHER_RADIUS) - margin - speed * DT
    return (np.abs(obs[..., 0:2]).max(axis=-1) < limit) & (
        np.abs(obs[..., 4:6]).max(axis=-1) < limit
    )


def slide_fit(obs, contacts):
    """Each episode's free-slide line ``deceleration = a + c * speed``: ``(a / g, DRAG / c)``,
    the friction coefficient and the puck mass it gives (NaN without two free-slide steps
    whose speeds differ by 0.05 m/s), each ``(n,)``."""
    speed = np.hypot(obs[..., 6], obs[..., 7])
    away = _away_from_walls(obs)
    free = ~contacts & away[:-1] & away[1:] & (speed[:-1] > 0) & (speed[1:] > 0)
    decel = (speed[:-1] - speed[1:]) / DT
    mean = (speed[:-1] + speed[1:]) / 2
    friction, mass = np.full(obs.shape[1], np.nan), np.full(obs.shape[1], np.nan)
    for i in range(obs.shape[1]):
        v, d = mean[free[:, i], i], decel[free[:, i], i]
        if len(v) < 2 or v.max() - v.min() < 0.05:
            continue
        slope, intercept = np.polyfit(v, d, 1)
        friction[i] = intercept / GRAVITY
        mass[i] = DRAG / slope if slope > 0 else np.nan
    return friction, mass


def contact_mass(obs, actions, contacts, friction, drag_rate):
    """Each episode's least-squares puck mass from its contact steps (kg, NaN without one).

    :param friction: the friction coefficient of each episode, ``(n,)`` (e.g. estimated).
    :param drag_rate: the drag's decay rate ``DRAG / puck_mass`` of each episode (1/s).
    """
    vp, vq = obs[..., 2:4], obs[..., 6:8]
    command = np.stack(
        [PuckTables.velocity_command(a, v) for a, v in zip(actions, vp[:-1], strict=True)]
    )
    impulse = PUSHER_MASS * (command - np.diff(vp, axis=0))  # on the puck, per kg of pusher
    mean = vq[1:] + vq[:-1]
    heading = mean / np.maximum(np.linalg.norm(mean, axis=-1, keepdims=True), 1e-12)
    sliding = (np.hypot(vq[1:, :, 0], vq[1:, :, 1]) > 0)[..., None]
    dv = np.diff(vq, axis=0) + np.where(
        sliding, friction[None, :, None] * GRAVITY * DT * heading, 0
    )
    dv += drag_rate[None, :, None] * DT * mean / 2
    away = _away_from_walls(obs)
    use = contacts & away[:-1] & away[1:]
    num = np.where(use, np.einsum("tnk,tnk->tn", impulse, dv), 0.0).sum(axis=0)
    den = np.where(use, np.einsum("tnk,tnk->tn", dv, dv), 0.0).sum(axis=0)
    return np.where(den > 0.05**2, num / np.maximum(den, 1e-12), np.nan)


def heldout_r2(x, y):
    """R² of a linear regression of ``y`` on ``x`` (``(n,)`` or ``(n, k)``), fitted on the
    first half of the rows where ``x`` is finite, on the second half; and that share."""
    x = x.reshape(len(y), -1)
    ok = np.isfinite(x).all(axis=1)
    x, y = np.column_stack([np.ones(ok.sum()), x[ok]]), y[ok]
    half = len(y) // 2
    beta = np.linalg.lstsq(x[:half], y[:half], rcond=None)[0]
    residual = y[half:] - x[half:] @ beta
    return float(1 - residual.var() / y[half:].var()), float(ok.mean())


def statistics(obs, actions, contacts):
    """``(friction, slide mass, contact mass)`` of each episode: the slide fit's two, and the
    contact mass with the losses from the slide fit (the prior's middle where it has none)."""
    friction, slide_mass = slide_fit(obs, contacts)
    mu = np.nan_to_num(friction, nan=0.06)
    rate = DRAG / np.nan_to_num(slide_mass, nan=0.6)
    return friction, slide_mass, contact_mass(obs, actions, contacts, mu, rate)


def fixed_value_statistics(n, steps, params):
    """``statistics`` of ``n`` episodes with the parameters fixed: the slide fit's from the
    env's start, the contact mass from ``contact_starts``."""
    friction, slide_mass, _ = statistics(
        *sticky_rollouts(n, steps, 1, {"hidden_params": params})[:3]
    )
    options = {"hidden_params": params, "initial_state": contact_starts(n, 4)}
    mass = statistics(*sticky_rollouts(n, steps, 4, options)[:3])[2]
    return friction, slide_mass, mass


def percent(x, digits=1):
    return f"{100 * x:.{digits}f} %"


def measure(n=4000, steps=50, n_fixed=1000):
    """The three tables: ``{"checks": ..., "friction": ..., "mass": ...}`` (DataFrames)."""
    start = time.perf_counter()
    obs, actions, contacts, params = sticky_rollouts(n, steps, 0)
    hit = contacts.any(axis=0)
    print(f"{n} episodes of {steps} steps, sticky random policy, default prior")
    rows = []

    def row(check, measurement, value):
        rows.append((check, measurement, value))
        print(f"  {check} | {measurement} | {value}")

    within = [t for t in (5, 10, 25, steps) if t <= steps]
    row(
        "contacts",
        "episodes in which the pusher touches the puck within "
        + " / ".join(str(t) for t in within)
        + " steps",
        " / ".join(percent(contacts[:t].any(axis=0).mean()) for t in within),
    )
    per_episode = contacts.sum(axis=0)
    row(
        "contacts",
        "contact steps per episode (in the episodes with one)",
        f"{per_episode.mean():.2f} ({per_episode[hit].mean():.2f})",
    )
    moving, free = moving_steps(obs, contacts)
    row("slides", "steps in which the puck moves", percent(moving))
    row("slides", "of those, free slides", percent(free))
    friction, slide_mass, _ = statistics(obs, actions, contacts)
    c_obs, c_actions, c_contacts, c_params = sticky_rollouts(
        n, steps, 3, {"initial_state": contact_starts(n, 3)}
    )
    row(
        "contacts from contact_starts",
        "episodes with a contact",
        percent(c_contacts.any(axis=0).mean()),
    )
    mass = statistics(c_obs, c_actions, c_contacts)[2]
    r2 = {}
    for label, stat, truth in (
        ("friction", friction, params),
        ("slide mass", slide_mass, params),
        ("contact mass", mass, c_params),
    ):
        for name in ("table_friction", "puck_mass"):
            r2[name, label] = heldout_r2(stat, truth[name])
            print(
                f"  R² of {name} from the {label}: {r2[name, label][0]:.3f} "
                f"({r2[name, label][1]:.0%} of the episodes)"
            )
    row(
        "contacts from contact_starts",
        "episodes in which the contact mass exists",
        percent(r2["puck_mass", "contact mass"][1], 0),
    )
    row(
        "identifiability (held-out R²)",
        "table_friction from the line's friction / from its mass",
        f"{r2['table_friction', 'friction'][0]:.3f} / {r2['table_friction', 'slide mass'][0]:.3f}",
    )
    row(
        "identifiability (held-out R²)",
        "puck_mass from the line's mass / the contact mass / the line's friction",
        " / ".join(
            f"{r2['puck_mass', label][0]:.3f}"
            for label in ("slide mass", "contact mass", "friction")
        ),
    )

    medians = {}
    for table, values, other in (
        ("friction", FRICTIONS, {"puck_mass": FRICTION_TABLE_MASS}),
        ("mass", MASSES, {"table_friction": MASS_TABLE_FRICTION}),
    ):
        name = "table_friction" if table == "friction" else "puck_mass"
        print(f"\n{name} at {other} ({n_fixed} episodes each): medians of the statistics")
        for value in values:
            f, sm, cm = fixed_value_statistics(n_fixed, steps, {name: value, **other})
            medians[table, value] = np.nanmedian(f), np.nanmedian(sm), np.nanmedian(cm)
            print(
                f"  {value:4}: friction {medians[table, value][0]:.4f}, slide mass "
                f"{medians[table, value][1]:.3f} kg, contact mass {medians[table, value][2]:.3f} kg"
            )
    friction_table = pd.DataFrame(
        [
            ["median friction from the line"]
            + [f"{medians['friction', v][0]:.4f}" for v in FRICTIONS],
            ["median mass from the line (kg)"]
            + [f"{medians['friction', v][1]:.3f}" for v in FRICTIONS],
        ],
        columns=[f"table_friction (mass {FRICTION_TABLE_MASS} kg)", *map(str, FRICTIONS)],
    )
    mass_table = pd.DataFrame(
        [
            ["median mass from the line (kg)"] + [f"{medians['mass', v][1]:.3f}" for v in MASSES],
            ["median contact mass (kg)"] + [f"{medians['mass', v][2]:.3f}" for v in MASSES],
            ["median friction from the line"] + [f"{medians['mass', v][0]:.4f}" for v in MASSES],
        ],
        columns=[f"puck_mass (kg; friction {MASS_TABLE_FRICTION})", *map(str, MASSES)],
    )
    row(
        "run time",
        f"{n} episodes of {steps} steps, twice, and {n_fixed} per fixed value (the whole script)",
        f"{time.perf_counter() - start:.0f} s",
    )
    checks = pd.DataFrame(rows, columns=["check", "measurement", "value"])
    return {"checks": checks, "friction": friction_table, "mass": mass_table}


#: The command line: ``--csv-dir DIR`` and ``--quick`` (``docs_tables.command``).
main = docs_tables.command(
    __doc__,
    CSV_NAMES,
    lambda quick: measure(400, 50, 100) if quick else measure(),
    "400 episodes, 100 per fixed value (seconds)",
)


if __name__ == "__main__":
    raise SystemExit(main())
