"""HP-UAV-v0's physics checks: the closed forms on the env's own integrator (hover, terminal
descent, attitude step, battery operating points, endurance, integration error), the charge a
flight uses at each temperature, the cold pack's thrust cap, and each parameter's effect on the
flight under the sticky random policy.

``tests/test_uav_env.py`` checks the dynamics on a few vehicles; this file measures the table
of ``docs/results/environments.md`` (HP-UAV-v0) and writes it (a few seconds; ``--quick``: 200
episodes where the table has 2000, a second or two):

    python scripts/env_checks/uav_checks.py --csv-dir docs/results

writes ``docs/results/env_checks_uav.csv`` (columns ``check, measurement, value``); without
``--csv-dir`` it only prints the table.

- **Closed forms** (one vehicle per case, 15 °C, from a level hover on a full pack, stepped
  with ``simulate``): the vertical acceleration of the first step at action 0 for the nominal
  payload (0) and for 0 and 0.5 kg against ``g (1.75 / m - 1)``; the descent speed of 0.5 kg
  after 30 s at action 0 against the root of the drag balance; a 20° pitch set-point's
  settling (90 % time, overshoot) and the forward speed after 30 s against the drag balance
  with ``g tan 20°``; the pitch at rest (action 0, 5 s) of the untrimmed centre of mass.
- **Battery**: the hover's load, current, terminal voltage and resistive loss at SoC 0.8
  (``thrust_and_current``), and the hover's endurance from a full pack to empty.
- **Integration**: 2 substeps (the env's) against 100 substeps, the same starts and 50
  sticky-random steps (200 vehicles each of 0 and 0.5 kg, 15 °C): the RMS error per state
  variable relative to the RMS difference the payload makes (on the reference).
- **Charge used** over 50 steps (sticky-random episodes, hold probability 0.8, the nominal
  0.25 kg payload; an episode that ends early counts the charge used until then), at -20,
  -10, 20 and 40 °C, with the same seeds (so the same starts and actions); over the default
  priors, its 10th to 90th percentile.
- **The cap**: the share of the steps whose thrust the pack's voltage caps, over the default
  priors (what ``hp-analyze run`` trains on, 5000 episodes) and by octile of the temperature,
  and on those steps how much more thrust the pack sustains than the ceiling at the asked
  thrust (the rule before 2026-12-19, which gave *less* thrust the more the throttle asked;
  printed only).
- **Cold and heavy**: at -20 °C with 0.5 kg, the mean vertical velocity and the share of
  episodes that end early (landing or crash), against the other corners of the priors; the
  share of 50-step episodes that end early over the default priors, random and sticky random.
- **Effects** (2000 episodes, same seeds): payload 0 vs 0.5 kg at 15 °C (mean vertical
  velocity, mean pitch, battery drop, altitude change), and -10 vs 40 °C at 0.25 kg (battery
  drop, and the RMS difference of the vertical velocity, the cap's one way into the flight).
- **Yaw wrap**: the share of the transitions of 500 trajectories collected as ``hp-analyze
  run`` collects them (``collect_trajectories``, 50 steps, sticky) whose yaw crosses ±π.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import docs_tables  # this folder's shared command line
import numpy as np
import pandas as pd

import gym_hp_envs  # noqa: F401  (registers HP-UAV-v0, for collect_trajectories)
from gym_hp_envs.uav.dynamics import (
    _C_POWER,
    _C_RESISTANCE,
    _FULL_VOLTAGE,
    _HOVER_THRUST,
    BASE_MASS,
    DT,
    GRAVITY,
    HOTEL_POWER,
    LINEAR_DRAG,
    MAX_THRUST_FULL,
    MAX_TILT_COMMAND,
    MIN_TILT_COMPENSATION,
    N_SUBSTEPS,
    NOMINAL_PAYLOAD,
    QUADRATIC_DRAG,
    STATE_NAMES,
    THRUST_RANGE,
    UAV_BATTERY,
    simulate,
    thrust_and_current,
    vehicle_constants,
)
from gym_hp_envs.uav.mission import HPUAVVectorEnv
from sb3_hiddenparam import collect_trajectories

VX, VZ, PITCH, SOC = (STATE_NAMES.index(n) for n in ("vx", "vz", "pitch", "battery"))
HOLD = 0.8
#: The file ``--csv-dir`` writes (the docs' table).
CSV_NAMES = {"checks": "env_checks_uav.csv"}
COLUMNS = ["check", "measurement", "value"]
#: The temperature of the closed-form checks (degC).
CHECK_TEMPERATURE = 15.0


def sticky_actions(rng: np.random.Generator, n: int, steps: int, hold: float = HOLD) -> np.ndarray:
    """``(steps, n, 4)`` sticky random actions: uniform, each kept at the next step with
    probability ``hold`` (0: i.i.d. uniform)."""
    actions = rng.uniform(-1, 1, size=(n, 4))
    out = []
    for _ in range(steps):
        fresh = rng.uniform(-1, 1, size=(n, 4))
        actions = np.where(rng.random((n, 1)) < hold, actions, fresh)
        out.append(actions)
    return np.stack(out)


def rollout(
    payload: float | None,
    temperature: float | None,
    n: int,
    steps: int = 50,
    seed: int = 0,
    hold: float = HOLD,
) -> dict[str, np.ndarray]:
    """``n`` sticky-random episodes with the parameters fixed (``None``: drawn from the
    default prior): states ``(steps + 1, 13, n)`` (held after an episode ends), actions,
    parameters, and which steps are still in the episode."""
    envs = HPUAVVectorEnv(num_envs=n, max_episode_steps=1000)
    fixed = {}
    if payload is not None:
        fixed["payload_mass"] = payload
    if temperature is not None:
        fixed["ambient_temperature"] = temperature
    envs.reset(seed=seed, options={"hidden_params": fixed} if fixed else None)
    params = {k: np.array(v, dtype=np.float64) for k, v in envs._params.items()}
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, size=(n, 4))
    states, acts, alive = [envs.state.copy()], [], [np.ones(n, bool)]
    for _ in range(steps):
        fresh = rng.uniform(-1, 1, size=(n, 4))
        actions = np.where(rng.random((n, 1)) < hold, actions, fresh)
        acts.append(actions)
        _, _, terminated, truncated, _ = envs.step(actions)
        done = terminated | truncated
        state = envs.state.copy()
        state[:, ~alive[-1]] = states[-1][:, ~alive[-1]]  # held after the episode's end
        states.append(state)
        alive.append(alive[-1] & ~done)
    envs.close()
    return {
        "states": np.stack(states),
        "actions": np.stack(acts),
        "alive": np.stack(alive),
        **params,
    }


def asked_thrust(cos_tilt: np.ndarray, throttle: np.ndarray) -> np.ndarray:
    """The thrust (N) the throttle asks for, tilt-compensated, before any cap (the operations
    of ``thrust_and_current``, in its order)."""
    asked = throttle * (_HOVER_THRUST * THRUST_RANGE)
    asked += _HOVER_THRUST
    return asked / np.maximum(cos_tilt, MIN_TILT_COMPENSATION)


def ceiling_at(thrust: np.ndarray, soc: np.ndarray, consts: np.ndarray) -> np.ndarray:
    """The most thrust (N) the motors make at the pack's terminal voltage under the load of
    ``thrust`` (the old rule's cap when ``thrust`` is the asked one)."""
    v_oc = UAV_BATTERY.open_circuit_voltage(soc)
    resistance = consts[_C_RESISTANCE]
    load = consts[_C_POWER] * thrust * np.sqrt(thrust) + HOTEL_POWER
    current = UAV_BATTERY.current(load, v_oc, resistance)
    return MAX_THRUST_FULL * ((v_oc - resistance * current) / _FULL_VOLTAGE) ** 2


def cap_figures(run: dict[str, np.ndarray]) -> dict[str, float]:
    """The capped share of the steps and, on those, the sustained thrust against the old
    rule's ceiling at the asked thrust (in hover thrusts)."""
    states, actions, alive = run["states"][:-1], run["actions"], run["alive"][:-1]
    steps = states.shape[0]
    payload = np.tile(run["payload_mass"], steps)
    temperature = np.tile(run["ambient_temperature"], steps)
    state = states.transpose(0, 2, 1).reshape(-1, states.shape[1])
    throttle = actions.reshape(-1, 4)[:, 0]
    consts = vehicle_constants(payload, temperature)
    cos_tilt = np.cos(state[:, 3]) * np.cos(state[:, 4])
    thrust, _, limited = thrust_and_current(cos_tilt, state[:, SOC], consts, throttle)
    mask = alive.reshape(-1)
    capped = limited & mask
    old = ceiling_at(asked_thrust(cos_tilt, throttle), state[:, SOC], consts)
    idle = (1.0 - THRUST_RANGE) * _HOVER_THRUST
    gain = (thrust - old)[capped] / _HOVER_THRUST
    figures = {
        "capped share": capped.sum() / mask.sum(),
        "sustained - old ceiling (hover thrusts), mean": gain.mean() if gain.size else np.nan,
        "old ceiling below idle thrust (share of capped)": np.mean(old[capped] < idle),
    }
    edges = np.quantile(temperature, np.linspace(0, 1, 9))
    octile = np.clip(np.searchsorted(edges, temperature, side="right") - 1, 0, 7)
    for k in range(8):
        sel = (octile == k) & mask
        figures[f"capped share, octile {k + 1} ({edges[k]:.1f} to {edges[k + 1]:.1f} degC)"] = (
            capped[sel].sum() / sel.sum()
        )
    figures["octile edges"] = edges
    above = (octile >= 3) & mask
    figures["capped share, above octile 3"] = capped[above].sum() / above.sum()
    return figures


def charge_used(run: dict[str, np.ndarray]) -> float:
    return float((run["states"][0, SOC] - run["states"][-1, SOC]).mean())


# ------------------------------------------------------------------ the closed-form checks
def level_hover(payloads: Sequence[float], z: float = 50.0, soc: float = 1.0) -> np.ndarray:
    """States ``(13, n)`` of vehicles at rest, level, heading 0, at altitude ``z``."""
    state = np.zeros((13, len(payloads)))
    state[2], state[SOC] = z, soc
    return state


def fly(
    state: np.ndarray,
    payloads: Sequence[float],
    action: Sequence[float],
    steps: int,
    temperature: float = CHECK_TEMPERATURE,
) -> np.ndarray:
    """Hold ``action`` for ``steps`` env steps from ``state`` (changed in place) with the env's
    integrator; the states ``(steps, 13, n)`` after each step."""
    payloads = np.asarray(payloads, dtype=np.float64)
    consts = vehicle_constants(payloads, np.full(payloads.size, temperature))
    actions = np.tile(np.asarray(action, dtype=np.float64), (payloads.size, 1))
    out = []
    for _ in range(steps):
        simulate(state, consts, actions)
        out.append(state.copy())
    return np.stack(out)


def first_step_acceleration(payloads: Sequence[float]) -> np.ndarray:
    """The vertical acceleration (m/s²) over the first step at action 0 from a level hover."""
    return fly(level_hover(payloads), payloads, (0, 0, 0, 0), 1)[0, VZ] / DT


def expected_acceleration(payload: float) -> float:
    """``g (m_nominal / m - 1)``: the collective's thrust at action 0 is the nominal weight."""
    return GRAVITY * ((BASE_MASS + NOMINAL_PAYLOAD) / (BASE_MASS + payload) - 1.0)


def drag_balance(force: float, axis: int) -> float:
    """The speed (m/s) at which the drag along ``axis`` (world x, y, z) balances ``force``."""
    c1, c2 = LINEAR_DRAG[axis], QUADRATIC_DRAG[axis]
    return (-c1 + math.sqrt(c1 * c1 + 4.0 * c2 * force)) / (2.0 * c2)


def terminal_descent(payload: float = 0.5, steps: int = 300) -> tuple[float, float]:
    """The descent speed after ``steps`` at action 0 (from 4 m/s down at 99 m; the dynamics
    have no ground), and the drag balance's root for the excess weight."""
    state = level_hover([payload], z=99.0)
    state[VZ] = -4.0
    speed = -fly(state, [payload], (0, 0, 0, 0), steps)[-1, VZ, 0]
    excess = (BASE_MASS + payload) * GRAVITY - _HOVER_THRUST
    return float(speed), drag_balance(excess, 2)


def pitch_step(steps: int = 300) -> dict[str, float]:
    """A full pitch set-point (20°) from a level hover at the nominal payload: the settled
    pitch, the time to 90 % of it, the overshoot (degrees, s) and the forward speed after
    ``steps`` against the drag balance with ``m g tan 20°`` (tilt-compensated thrust)."""
    states = fly(level_hover([NOMINAL_PAYLOAD]), [NOMINAL_PAYLOAD], (0, 0, 1, 0), steps)
    pitch = np.degrees(states[:, PITCH, 0])
    target = math.degrees(MAX_TILT_COMMAND)
    force = (BASE_MASS + NOMINAL_PAYLOAD) * GRAVITY * math.tan(MAX_TILT_COMMAND)
    return {
        "pitch": float(pitch[-1]),
        "time to 90 %": (int(np.argmax(pitch > 0.9 * target)) + 1) * DT,
        "overshoot": float(pitch.max() - target),
        "speed": float(states[-1, VX, 0]),
        "expected speed": drag_balance(force, 0),
    }


def pitch_at_rest(payloads: Sequence[float], steps: int = 50) -> np.ndarray:
    """The pitch (degrees) after ``steps`` at action 0 from a level hover: the untrimmed
    centre of mass's."""
    return np.degrees(fly(level_hover(payloads), payloads, (0, 0, 0, 0), steps)[-1, PITCH])


def hover_operating_point(temperature: float, soc: float = 0.8) -> dict[str, float]:
    """The nominal vehicle's level hover (action 0): the load (W), the current (A), the
    terminal voltage (V) and the resistive loss in the pack (W)."""
    consts = vehicle_constants(np.array([NOMINAL_PAYLOAD]), np.array([temperature]))
    thrust, current, _ = thrust_and_current(np.ones(1), np.array([soc]), consts, np.zeros(1))
    resistance = consts[_C_RESISTANCE, 0]
    load = consts[_C_POWER, 0] * thrust[0] ** 1.5 + HOTEL_POWER
    voltage = UAV_BATTERY.open_circuit_voltage(soc) - resistance * current[0]
    return {
        "power": float(load),
        "current": float(current[0]),
        "voltage": float(voltage),
        "loss": float(resistance * current[0] ** 2),
    }


def hover_endurance(temperature: float, max_steps: int = 10_000) -> float:
    """Seconds of level hover at action 0 (nominal payload) from a full pack to empty."""
    state = level_hover([NOMINAL_PAYLOAD], z=99.0)
    consts = vehicle_constants(np.array([NOMINAL_PAYLOAD]), np.array([temperature]))
    for step in range(1, max_steps + 1):
        simulate(state, consts, np.zeros((1, 4)))
        if state[SOC, 0] <= 0.0:
            return step * DT
    return math.inf


def integration_error(n: int, steps: int = 50, substeps: int = 100, seed: int = 0):
    """The env's integrator (``N_SUBSTEPS``) against ``substeps`` from the same starts (the
    env's) and sticky-random actions, ``n`` vehicles each of 0 and 0.5 kg at 15 °C.

    :return: ``(error, effect)``: per state variable, the RMS error (both payloads) and the RMS
        difference between the payloads (on the reference); angles wrapped to ``[-pi, pi]``.
    """
    envs = HPUAVVectorEnv(num_envs=n, max_episode_steps=1000)
    envs.reset(seed=seed)
    start = envs.state.copy()
    envs.close()
    actions = sticky_actions(np.random.default_rng(seed), n, steps)

    def trajectory(payload, k):
        consts = vehicle_constants(np.full(n, payload), np.full(n, CHECK_TEMPERATURE), k)
        state, out = start.copy(), [start.copy()]
        for a in actions:
            simulate(state, consts, a, k)
            out.append(state.copy())
        return np.stack(out)

    runs = {(p, k): trajectory(p, k) for p in (0.0, 0.5) for k in (N_SUBSTEPS, substeps)}
    error = np.concatenate([runs[p, N_SUBSTEPS] - runs[p, substeps] for p in (0.0, 0.5)], axis=2)
    effect = runs[0.5, substeps] - runs[0.0, substeps]
    for diff in (error, effect):
        for name in ("roll", "yaw"):
            k = STATE_NAMES.index(name)
            diff[:, k] = (diff[:, k] + np.pi) % (2 * np.pi) - np.pi

    def rms(diff):
        return dict(zip(STATE_NAMES, np.sqrt(np.mean(diff**2, axis=(0, 2))), strict=True))

    return rms(error), rms(effect)


def yaw_crossings(n: int, horizon: int = 50, seed: int = 0) -> float:
    """The share of the transitions whose yaw crosses ±π, in ``n`` trajectories collected as
    ``hp-analyze run`` collects its training data."""
    data = collect_trajectories("HP-UAV-v0", n, horizon, seed=seed, progress_bar=False)
    yaw = data.observations[..., STATE_NAMES.index("yaw")]
    valid = np.arange(horizon)[None, :] < data.lengths[:, None]
    return float((np.abs(np.diff(yaw, axis=1)) > np.pi)[valid].mean())


# ------------------------------------------------------------------ formatting
def percent(x: float, digits: int = 0) -> str:
    """``x`` as a percentage: ``none`` at 0, ``under 1 %`` below 1 %."""
    if x == 0:
        return "none"
    if digits == 0 and x < 0.01:
        return "under 1 %"
    return f"{100 * x:.{digits}f} %"


def joined(values: Sequence[float], spec: str, unit: str = "") -> str:
    return " / ".join(format(v, spec) for v in values) + unit


def measure(quick: bool = False) -> pd.DataFrame:
    """The table (columns ``COLUMNS``), each row printed as it is made; ``quick``: 200 episodes
    where the table has 2000 (500 over the default priors where it has 5000, 20 vehicles for
    the integration error where it has 200, 100 collected trajectories where it has 500)."""
    start = time.perf_counter()
    n, n_prior, n_vehicles, n_collected = (200, 500, 20, 100) if quick else (2000, 5000, 200, 500)
    steps, substeps, check_t = 50, 100, CHECK_TEMPERATURE
    rows = []

    def row(check: str, measurement: str, value: str) -> None:
        rows.append((check, measurement, value))
        print(f"{check} | {measurement} | {value}")

    # the closed forms
    nominal = first_step_acceleration([NOMINAL_PAYLOAD])[0]
    row("hover, nominal payload, level, action 0", "vertical acceleration", f"{nominal:g}")
    ends = (0.0, 0.5)
    measured = first_step_acceleration(ends)
    expected = [expected_acceleration(p) for p in ends]
    row(
        f"hover, {joined(ends, 'g')} kg, action 0",
        f"vertical acceleration (expected g ({BASE_MASS + NOMINAL_PAYLOAD:g}/m - 1) = "
        f"{joined(expected, '+.3f')})",
        joined(measured, "+.3f", " m/s²"),
    )
    descent_payload = 0.5
    speed, root = terminal_descent(descent_payload)
    row(
        f"terminal descent, {descent_payload:g} kg, action 0",
        f"speed (the root of the drag balance: {root:.4f} m/s)",
        f"{speed:.4f} m/s",
    )
    step = pitch_step()
    tilt = math.degrees(MAX_TILT_COMMAND)
    row(
        f"forward flight, {tilt:.0f}° pitch set-point",
        "settled pitch (90 % in; overshoot)",
        f"{step['pitch']:.3f}° ({step['time to 90 %']:.1f} s; {step['overshoot']:.2f}°)",
    )
    row(
        f"forward flight, {tilt:.0f}° pitch set-point",
        f"settled speed (drag balance with g tan {tilt:.0f}°: {step['expected speed']:.4f})",
        f"{step['speed']:.4f} m/s",
    )

    # the battery
    soc = 0.8
    for temperature in (25.0, -10.0):
        point = hover_operating_point(temperature, soc)
        row(
            f"battery at {temperature:.0f} °C, SoC {soc:g}",
            "hover power, current, terminal voltage, resistive loss",
            f"{point['power']:.0f} W, {point['current']:.1f} A, {point['voltage']:.1f} V, "
            f"{point['loss']:.0f} W",
        )

    # the integration
    error, effect = integration_error(n_vehicles, steps, substeps)
    ratio = {name: error[name] / effect[name] for name in STATE_NAMES}
    flight = ("x", "y", "z", "vx", "vy", "vz", "pitch")
    worst = max(flight, key=ratio.get)
    position = max(("x", "y", "z"), key=error.get)
    velocity = max(("vx", "vy", "vz"), key=error.get)
    row(
        f"integration ({N_SUBSTEPS} substeps) against a {substeps}-substep reference, "
        f"{steps} sticky-random steps",
        "RMS error relative to the payload's effect: positions, velocities, pitch",
        f"at most {percent(ratio[worst], 1)} (in {worst}; the largest: "
        f"{100 * error[position]:.1f} cm in {position}, "
        f"{100 * error[velocity]:.1f} cm/s in {velocity}, "
        f"{math.degrees(error['pitch']):.2f}° in pitch)",
    )
    row(
        "the same",
        "relative to the payload's (inertia-only) effect on the roll and the body rates",
        ", ".join(
            f"{name.replace('_', ' ')} {percent(ratio[name])}"
            for name in ("roll", "roll_rate", "pitch_rate", "yaw_rate")
        ),
    )
    endurance = [hover_endurance(t) for t in (25.0, -10.0)]
    row(
        "hover endurance from full",
        "at 25 °C / -10 °C",
        " / ".join(f"{seconds:.0f} s" for seconds in endurance),
    )

    # the charge used and the cap, over the default priors
    prior = rollout(None, None, n_prior, steps, seed=1)
    used = prior["states"][0, SOC] - prior["states"][-1, SOC]
    low, high = np.percentile(used, [10, 90])
    row(
        f"a {steps}-step random episode",
        "share of the charge used (10th to 90th percentile, default priors)",
        f"{100 * low:.0f}-{100 * high:.0f} %",
    )
    charge_temperatures = (20.0, 40.0, -10.0, -20.0)
    charged = {t: rollout(NOMINAL_PAYLOAD, t, n, steps) for t in charge_temperatures}
    row(
        f"{steps} sticky-random steps with {NOMINAL_PAYLOAD:g} kg",
        "charge used at " + " / ".join(f"{t:.0f} °C" for t in charge_temperatures),
        joined([charge_used(charged[t]) for t in charge_temperatures], ".3f"),
    )
    cap = cap_figures(prior)
    for name in (
        "sustained - old ceiling (hover thrusts), mean",
        "old ceiling below idle thrust (share of capped)",
    ):
        print(f"  (the cap, printed only) {name}: {cap[name]:.3f}")
    octiles = [v for k, v in cap.items() if k.startswith("capped share, octile")]
    edges = cap["octile edges"]
    row(
        "the thrust cap, over the default priors",
        f"steps capped: all / coldest octile ({edges[0]:.0f} to {edges[1]:.0f} °C) / the next / "
        f"{edges[2]:.0f} to {edges[3]:.0f} °C / above {edges[3]:.1f} °C",
        " / ".join(
            [percent(cap["capped share"], 1)]
            + [percent(v) for v in octiles[:3]]
            + [percent(cap["capped share, above octile 3"])]
        ),
    )

    # cold and heavy
    corners = {(p, t): rollout(p, t, n, steps) for p in ends for t in (-20.0, 20.0)}
    velocity_alive = {
        key: run["states"][1:, VZ][run["alive"][1:]].mean() for key, run in corners.items()
    }
    ended = {key: 1 - run["alive"][-1].mean() for key, run in corners.items()}
    for p, t in corners:
        print(
            f"  (corner) {p:g} kg, {t:+.0f} °C: vertical velocity {velocity_alive[p, t]:+.2f} "
            f"m/s, ended early {percent(ended[p, t], 1)}"
        )
    row(
        "-20 °C against 20 °C with 0.5 kg",
        "mean vertical velocity",
        f"{velocity_alive[0.5, -20.0]:.2f} m/s against {velocity_alive[0.5, 20.0]:.2f} m/s",
    )
    row(
        f"{steps}-step sticky-random episodes with 0.5 kg",
        "ending early (landing or crash), at -20 °C / 20 °C",
        f"{percent(ended[0.5, -20.0], 1)} / {percent(ended[0.5, 20.0], 1)}",
    )

    # the effects
    light, heavy = rollout(0.0, check_t, n, steps), rollout(0.5, check_t, n, steps)
    vz = [run["states"][1:, VZ] for run in (light, heavy)]
    row(
        f"effects, {n} episodes of {steps} steps, {check_t:.0f} °C, 0 vs 0.5 kg",
        "mean vertical velocity (std over the steps)",
        f"{vz[0].mean():+.2f} vs {vz[1].mean():+.2f} m/s ({vz[0].std():.2f} vs {vz[1].std():.2f})",
    )
    pitch = [math.degrees(run["states"][1:, PITCH].mean()) for run in (light, heavy)]
    row("the same", "mean pitch", f"{pitch[0]:+.1f}° vs {pitch[1]:+.1f}°")
    drops = [f"{charge_used(run):.3f}" for run in (light, heavy)]
    row(
        "the same",
        "battery drop",
        f"{drops[0]} (the same)" if drops[0] == drops[1] else f"{drops[0]} vs {drops[1]}",
    )
    cold, warm = charged[-10.0], charged[40.0]
    row(
        f"effects, {NOMINAL_PAYLOAD:g} kg, -10 vs 40 °C",
        "battery drop",
        f"{charge_used(cold):.3f} vs {charge_used(warm):.3f} "
        f"({charge_used(cold) / charge_used(warm):.1f}x)",
    )
    rms = np.sqrt(np.mean((cold["states"][:, VZ] - warm["states"][:, VZ]) ** 2))
    row("the same", "vertical velocity difference, RMS (the thrust cap)", f"{rms:.3f} m/s")
    random = rollout(None, None, n_prior, steps, seed=1, hold=0.0)
    row(
        "random (or sticky random) set-point flight, default priors",
        f"{steps}-step episodes with a crash, a landing or an empty battery: "
        "random / sticky random",
        " / ".join(f"{100 * (1 - run['alive'][-1].mean()):.2f} %" for run in (random, prior)),
    )
    rest = pitch_at_rest(ends)
    row(
        "at rest, untrimmed centre of mass",
        "pitch, no payload to 0.5 kg",
        f"{rest[0]:+.1f}° to {rest[1]:+.1f}°",
    )
    z = STATE_NAMES.index("z")
    drift = [(run["states"][-1, z] - run["states"][0, z]).mean() for run in (light, heavy)]
    row(
        f"a sticky random policy, {steps} steps at the ends of the payload range",
        "altitude drift (mean change), 0 / 0.5 kg",
        " / ".join(f"{d:+.1f} m" for d in drift),
    )

    # the yaw wrap
    row(
        f"{n_collected} trajectories collected as the report collects them",
        "transitions in which the yaw crosses ±π",
        percent(yaw_crossings(n_collected, steps), 1),
    )
    row(
        "run time",
        "scripts/env_checks/uav_checks.py",
        f"{time.perf_counter() - start:.0f} s",
    )
    return pd.DataFrame(rows, columns=COLUMNS)


#: The command line: ``--csv-dir DIR`` and ``--quick`` (``docs_tables.command``).
main = docs_tables.command(
    __doc__,
    CSV_NAMES,
    lambda quick: {"checks": measure(quick)},
    "200 episodes where the table has 2000 (seconds)",
)


if __name__ == "__main__":
    raise SystemExit(main())
