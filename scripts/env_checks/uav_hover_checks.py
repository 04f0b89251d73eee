"""HP-UAVHover-v0's physics checks: the steady-state offsets of memoryless linear policies by
payload, which the payload's trim fed forward removes (why knowing the payload pays), and the
cold pack that cannot hold a heavy vehicle up (why the default temperature prior has no frost).

``tests/test_uav_hover_env.py`` checks the same with this file's ``hold``; this file measures
the tables of ``docs/results/environments.md`` (HP-UAVHover-v0; a few seconds; ``--quick``:
the grid's corners only) and writes them:

    python scripts/env_checks/uav_hover_checks.py --csv-dir docs/results

writes ``env_checks_uav_hover_linear_policies.csv`` (the offsets by payload) and
``env_checks_uav_hover.csv`` (columns ``check, value``) into ``docs/results``; without
``--csv-dir`` it only prints them.

Every flight starts at rest at the set point on a full pack, heading 0 (so body and world axes
agree), at 15 °C, and is stepped with the env's dynamics (``simulate``) for 30 s; an offset is
the mean absolute error per axis over the last 10 s.

- **Altitude**: a proportional gain ``k_z`` (and 1 per m/s on the vertical velocity) leaves
  ``|collective trim| / k_z``.
- **Horizontal, position and velocity feedback only** (``k_z`` = 10): the gains of a grid
  (``k_x`` 0.25 to 4 per m by ``k_v`` 0.5 to 3 per m/s) with the smallest worst offset at 0
  and 0.5 kg; the attitude loop's lag makes the larger ``k_x`` oscillate (peak to peak over the
  last 10 s above 1 cm, worst payload) whatever ``k_v``.
- **Horizontal, with attitude feedback** (8 per rad on roll and pitch): the offset falls as
  ``|pitch trim| / k_x``.
- **Trimmed**: the same gains with the payload's trim (``trim_actions``) fed forward; and the
  trim alone (no feedback): the largest distance from the set point over the 30 s.
- **Cold and heavy**: at -20 °C with 0.5 kg, from rest at the set point (10 m), the collective
  at its top: the time until the vehicle reaches the ground, at the ends of the start's state
  of charge (0.8 and 1).
"""

from __future__ import annotations

import itertools

import docs_tables  # this folder's shared command line
import numpy as np
import pandas as pd

from gym_hp_envs.uav import vehicle_constants
from gym_hp_envs.uav.dynamics import DT, simulate
from gym_hp_envs.uav.hover import SET_POINT_ALTITUDE, START_SOC, trim_actions

#: The files ``--csv-dir`` writes (the docs' tables).
CSV_NAMES = {
    "linear_policies": "env_checks_uav_hover_linear_policies.csv",
    "checks": "env_checks_uav_hover.csv",
}
PAYLOADS = np.array([0.0, 0.125, 0.25, 0.375, 0.5])
ENDS = [0, 4]  # the payload range's ends (indices into PAYLOADS)
NOMINAL = 2
ALTITUDE_GAINS = (1.0, 3.0, 10.0, 30.0)
GRID_KX = (0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)
GRID_KV = (0.5, 1.0, 1.5, 2.0, 3.0)
#: The altitude gains (per m, per m/s) of the horizontal policies.
KZ, KVZ = 10.0, 1.0
TILT_GAIN, TILT_KX, TILT_KV = 8.0, (2.0, 4.0), 1.0
#: Peak to peak (m) over the last 10 s above which a flight oscillates.
OSCILLATION = 0.01


def fly(payloads, gains, trimmed, steps=300, temperature=15.0):
    """Fly a linear position-hold policy from rest at the set point (heading 0, so body and
    world axes agree) for every payload; the errors ``x, y, z - set point`` after each step.

    :param gains: ``(kz, kvz, kx, kvx)`` or ``(kz, kvz, kx, kvx, k_tilt)``: action units per
        m, per m/s and per rad of roll and pitch (attitude feedback, 0 if not given).
    :param trimmed: add the payload's trim (collective, pitch) to the actions: the oracle.
    :return: ``(steps, 3, len(payloads))`` in m.
    """
    payloads = np.asarray(payloads, dtype=np.float64)
    n = len(payloads)
    consts = vehicle_constants(payloads, np.full(n, temperature))
    state = np.zeros((13, n))
    state[2], state[12] = SET_POINT_ALTITUDE, 1.0
    trim = np.array([trim_actions(p) for p in payloads]) if trimmed else np.zeros((n, 2))
    kz, kvz, kx, kvx, k_tilt = (*gains, 0.0)[:5]
    errors = []
    for _ in range(steps):
        a = np.zeros((n, 4))
        a[:, 0] = trim[:, 0] + kz * (SET_POINT_ALTITUDE - state[2]) - kvz * state[8]
        a[:, 1] = kx * state[1] + kvx * state[7] - k_tilt * state[3]  # roll right-down: -y
        a[:, 2] = trim[:, 1] - kx * state[0] - kvx * state[6] - k_tilt * state[4]  # nose-down: +x
        simulate(state, consts, np.clip(a, -1.0, 1.0))
        errors.append(state[:3] - np.array([[0.0], [0.0], [SET_POINT_ALTITUDE]]))
    return np.stack(errors)


def hold(payloads, gains, trimmed, steps=300):
    """The mean |error| per axis over the last 100 steps of :func:`fly`: ``(3, len(payloads))``,
    mean |x|, |y|, |z - set point| in m."""
    return np.abs(fly(payloads, gains, trimmed, steps)[-100:]).mean(axis=0)


def grid(kx_values=GRID_KX, kv_values=GRID_KV):
    """For each ``(kx, kv)``, position and velocity feedback only (untrimmed, at the payload
    range's ends): the worst mean |x| and the worst peak to peak of x over the last 10 s."""
    out = {}
    for kx, kv in itertools.product(kx_values, kv_values):
        x = fly(PAYLOADS[ENDS], (KZ, KVZ, kx, kv), trimmed=False)[-100:, 0]
        out[kx, kv] = float(np.abs(x).mean(axis=0).max()), float(np.ptp(x, axis=0).max())
    return out


def best_gains(scores):
    """The grid's gains with the smallest worst offset."""
    return min(scores, key=lambda k: scores[k][0])


def oscillating_gains(scores):
    """``(the smallest kx that oscillates with every kv, the largest that settles with some)``
    (``None`` where there is none)."""
    settles = {
        kx: any(s[1] <= OSCILLATION for (k, _), s in scores.items() if k == kx) for kx, _ in scores
    }
    oscillating = [kx for kx, ok in settles.items() if not ok]
    steady = [kx for kx, ok in settles.items() if ok]
    return (min(oscillating) if oscillating else None), (max(steady) if steady else None)


def time_to_ground(payload=0.5, temperature=-20.0, soc=1.0, max_steps=2000):
    """Seconds from rest at the set point, the collective at its top, until ``z <= 0``."""
    consts = vehicle_constants(np.array([payload]), np.array([temperature]))
    state = np.zeros((13, 1))
    state[2], state[12] = SET_POINT_ALTITUDE, soc
    for step in range(1, max_steps + 1):
        simulate(state, consts, np.array([[1.0, 0.0, 0.0, 0.0]]))
        if state[2, 0] <= 0.0:
            return step * DT
    return np.inf


def metres(values, digits=3):
    """Offsets (m) joined by " / ": ``0`` where all are below 1e-9 m, ``< 1 mm`` below 1 mm."""
    values = np.atleast_1d(values)
    if values.max() < 1e-9:
        return "0"
    if values.max() < 1e-3:
        return "< 1 mm"
    return " / ".join(f"{v:.{digits}f}" for v in values) + " m"


def gain(value):
    return f"{value:g}"


def measure(quick=False):
    """The two tables: ``{"linear_policies": ..., "checks": ...}`` (DataFrames)."""
    header = ["memoryless linear policy"] + [
        f"payload {gain(p)}" if i == 0 else gain(p) for i, p in enumerate(PAYLOADS)
    ]
    header[-1] += " kg"
    rows = []
    altitude = np.stack(
        [hold(PAYLOADS, (kz, 1.0, 0.0, 0.0), trimmed=False)[2] for kz in ALTITUDE_GAINS]
    )
    rows.append(
        [f"altitude error, gain k_z = {' / '.join(map(gain, ALTITUDE_GAINS))} per m"]
        + [metres(altitude[:, i]) for i in range(len(PAYLOADS))]
    )
    scores = (
        grid((min(GRID_KX), 1.0, 1.5, max(GRID_KX)), (min(GRID_KV), 1.0, max(GRID_KV)))
        if quick
        else grid()
    )
    kx, kv = best_gains(scores)
    untrimmed = hold(PAYLOADS, (KZ, KVZ, kx, kv), trimmed=False)[0]
    rows.append(
        [
            "horizontal error, position and velocity feedback only, best gains of a grid "
            f"(k_x = {gain(kx)} per m, k_v = {gain(kv)} per m/s)"
        ]
        + [metres(v) for v in untrimmed]
    )
    tilt = np.stack(
        [hold(PAYLOADS, (KZ, KVZ, k, TILT_KV, TILT_GAIN), trimmed=False)[0] for k in TILT_KX]
    )
    rows.append(
        [
            f"horizontal error, with attitude feedback ({gain(TILT_GAIN)} per rad), "
            f"k_x = {' / '.join(map(gain, TILT_KX))} per m"
        ]
        + [metres(tilt[:, i]) for i in range(len(PAYLOADS))]
    )
    trimmed = np.stack(
        [hold(PAYLOADS, (KZ, KVZ, kx, kv), trimmed=True)]
        + [hold(PAYLOADS, (KZ, KVZ, k, TILT_KV, TILT_GAIN), trimmed=True) for k in TILT_KX]
    )  # (policies, axes, payloads)
    rows.append(
        ["either, the same gains with the payload's trim fed forward"]
        + [metres(trimmed[:, :, i].max()) for i in range(len(PAYLOADS))]
    )
    policies = pd.DataFrame(rows, columns=header)

    trim_alone = np.linalg.norm(fly(PAYLOADS, (0.0, 0.0, 0.0, 0.0), trimmed=True), axis=1).max()
    first, settled = oscillating_gains(scores)
    times = [time_to_ground(soc=soc) for soc in START_SOC]
    checks = pd.DataFrame(
        [
            (
                "the payload's trim alone, every payload: distance from the set point over 30 s",
                f"at most {trim_alone:.0e} m",
            ),
            (
                "position and velocity feedback only: horizontal gains that oscillate (the "
                "attitude loop's lag)",
                f"{gain(first)} per m and above, with every k_v of the grid "
                f"({gain(settled)} per m settles)",
            ),
            (
                "-20 °C with 0.5 kg from 10 m, the collective at its top: time to reach the "
                f"ground, state of charge {' / '.join(map(gain, START_SOC))}",
                " / ".join(f"{t:.1f} s" for t in times),
            ),
        ],
        columns=["check", "value"],
    )
    print(policies.to_string(index=False), checks.to_string(index=False), sep="\n\n")
    return {"linear_policies": policies, "checks": checks}


#: The command line: ``--csv-dir DIR`` and ``--quick`` (``docs_tables.command``).
main = docs_tables.command(
    __doc__,
    CSV_NAMES,
    lambda quick: measure(quick),
    "a coarser grid of horizontal gains (seconds)",
)


if __name__ == "__main__":
    raise SystemExit(main())
