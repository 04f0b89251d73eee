"""A quadrotor ISR mission with a hidden payload mass or ambient temperature, single and vector."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import Env, spaces
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from gym_hp_envs.battery import BatteryModel, BatteryParams
from gym_hp_envs.checks import check_positive_int
from gym_hp_envs.hidden_params import HiddenParamPrior, NextStepAutoreset

__all__ = [
    "DEFAULT_HIDDEN_PARAM_RANGES",
    "PARAM_NAMES",
    "PHYSICAL_LIMITS",
    "STATE_NAMES",
    "UAV_BATTERY",
    "HPUAVEnv",
    "HPUAVVectorEnv",
]

#: The two parameters; ``hidden=`` picks which one is hidden, the other is observed.
PARAM_NAMES: tuple[str, str] = ("payload_mass", "ambient_temperature")
#: The default priors: continuous uniform ranges (kg, degC), drawn at every reset.
DEFAULT_HIDDEN_PARAM_RANGES: dict[str, tuple[float, float]] = {
    "payload_mass": (0.0, 0.5),
    "ambient_temperature": (-20.0, 20.0),
}
#: Values the model is valid for; priors and reset overrides outside them raise ``ValueError``.
#: They are also the observation bounds of the visible parameter.
PHYSICAL_LIMITS: dict[str, tuple[float, float]] = {
    "payload_mass": (0.0, 2.0),
    "ambient_temperature": (-40.0, 60.0),
}

# ---- vehicle (a 1.5 kg quadrotor with 10-inch rotors and a 4S LiPo pack) ----
DT = 0.1  # s per env step
N_SUBSTEPS = 2  # integration substeps per env step (h = 0.05 s)
GRAVITY = 9.81  # m/s^2
BASE_MASS = 1.5  # kg, without payload
NOMINAL_PAYLOAD = 0.25  # kg: the controller is tuned and trimmed for this payload
BASE_INERTIA = (0.015, 0.015, 0.028)  # kg m^2 about body x, y, z, without payload
PAYLOAD_OFFSET = (0.02, 0.10)  # m: payload point mass 2 cm forward and 10 cm below the centre
ROTOR_DISK_AREA = 4 * math.pi * 0.127**2  # m^2, four 10-inch rotors
FIGURE_OF_MERIT = 0.65  # rotor hover efficiency (ideal induced power / shaft power)
DRIVE_EFFICIENCY = 0.75  # motor and ESC efficiency (shaft power / electrical power)
HOTEL_POWER = 15.0  # W: flight controller, ISR sensor, radio
MAX_THRUST_FULL = 45.0  # N: total thrust at full throttle on a full pack (16.8 V)
LINEAR_DRAG = (0.30, 0.30, 0.40)  # N s/m (rotor drag), world x, y, z
QUADRATIC_DRAG = (0.03, 0.03, 0.05)  # N s^2/m^2 (body drag), world x, y, z
AIR_GAS_CONSTANT = 287.05  # J/(kg K)
SEA_LEVEL_PRESSURE = 101_325.0  # Pa

# ---- inner loop (the flight controller) and action scaling ----
THRUST_RANGE = 0.3  # collective: +-30 % of the nominal hover thrust
MAX_TILT_COMMAND = math.radians(20.0)  # rad, roll and pitch set-points
MAX_YAW_RATE_COMMAND = 1.0  # rad/s
ATTITUDE_KP = 36.0  # 1/s^2: attitude loop natural frequency 6 rad/s
ATTITUDE_KD = 10.8  # 1/s: damping ratio 0.9
YAW_RATE_KP = 4.0  # 1/s
MIN_TILT_COMPENSATION = 0.5  # thrust / cos(tilt) is capped at 2x the vertical command

# ---- mission ----
XY_LIMIT = 100.0  # m from the target centre
Z_LIMIT = 100.0  # m
AREA_RADIUS = 10.0  # m: data are collected within this horizontal distance of the target
DATA_BAND = (5.0, 15.0)  # m: ... and in this altitude band
DATA_REWARD = 1.0
CRASH_PENALTY = 100.0  # crash or out of bounds
BATTERY_PENALTY = 50.0
CRASH_SPEED = 2.0  # m/s: touching the ground faster than this is a crash, slower a landing
CRASH_TILT = 1.0  # rad: a roll or pitch beyond this is a loss of control (crash)
START_DISTANCE = (20.0, 60.0)  # m from the target centre
START_ALTITUDE = (20.0, 35.0)  # m
START_SOC = (0.6, 1.0)

#: The pack: a 4S LiPo whose charge counts as 0.3 Ah (see ``## Battery Model``).
UAV_BATTERY = BatteryModel(BatteryParams(n_cells=4, capacity_ah=0.3))

_FULL_VOLTAGE = float(UAV_BATTERY.open_circuit_voltage(1.0))
_NOMINAL_MASS = BASE_MASS + NOMINAL_PAYLOAD
_HOVER_THRUST = _NOMINAL_MASS * GRAVITY
_LINEAR_DRAG = np.array(LINEAR_DRAG).reshape(3, 1)
_QUADRATIC_DRAG = np.array(QUADRATIC_DRAG).reshape(3, 1)
_DATA_BAND_MID = 0.5 * (DATA_BAND[0] + DATA_BAND[1])
_DATA_BAND_HALF = 0.5 * (DATA_BAND[1] - DATA_BAND[0])
_COMMAND_SCALE = np.array([MAX_TILT_COMMAND, MAX_TILT_COMMAND, MAX_YAW_RATE_COMMAND]).reshape(3, 1)

# rows of the per-vehicle constants (one column per sub-env), see _vehicle_constants
_C_INV_MASS = 0
_C_LIN_DRAG = slice(1, 4)
_C_QUAD_DRAG = slice(4, 7)
_C_K1 = slice(7, 10)
_C_K2 = slice(10, 13)
_C_KA = slice(13, 16)
_C_CMD_GAIN = slice(16, 19)
_C_GYRO = slice(19, 22)
_C_PITCH = 22
_C_RESISTANCE = 23
_C_SOC_PER_COULOMB = 24
_C_POWER = 25
_N_CONSTS = 26

# observation: 13 state variables, then the visible parameter
_STATE_DIM = 13
#: Names of the 13 state variables (observations 0-12).
STATE_NAMES: tuple[str, ...] = (
    "x",
    "y",
    "z",
    "roll",
    "pitch",
    "yaw",
    "vx",
    "vy",
    "vz",
    "roll_rate",
    "pitch_rate",
    "yaw_rate",
    "battery",
)
# start state: uniform in [low, high] per row (position rows filled from the target draw)
_START_LOW = np.array(
    [0, 0, START_ALTITUDE[0], -0.05, -0.05, -math.pi, -0.5, -0.5, -0.5, -0.05, -0.05, -0.05,
     START_SOC[0], -math.pi, START_DISTANCE[0], -2.0, -2.0]
)  # fmt: skip
_START_HIGH = np.array(
    [0, 0, START_ALTITUDE[1], 0.05, 0.05, math.pi, 0.5, 0.5, 0.5, 0.05, 0.05, 0.05,
     START_SOC[1], math.pi, START_DISTANCE[1], 2.0, 2.0]
)  # fmt: skip


def _inertia(payload: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The principal moments of inertia (kg m^2) with a point-mass payload at PAYLOAD_OFFSET."""
    dx, dz = PAYLOAD_OFFSET
    ix = BASE_INERTIA[0] + payload * dz**2
    iy = BASE_INERTIA[1] + payload * (dx**2 + dz**2)
    iz = BASE_INERTIA[2] + payload * dx**2
    return ix, iy, iz


def _air_density(temperature: Any) -> np.ndarray:
    """Air density (kg/m^3) at sea-level pressure and ``temperature`` (degC), ideal gas."""
    return SEA_LEVEL_PRESSURE / (AIR_GAS_CONSTANT * (np.asarray(temperature) + 273.15))


def _vehicle_constants(
    payload: np.ndarray, temperature: np.ndarray, n_substeps: int = N_SUBSTEPS
) -> np.ndarray:
    """The per-vehicle constants, shape ``(_N_CONSTS, k)``, for payloads (kg) and temperatures.

    Everything that depends only on the episode's parameters is computed here, once per
    episode, so that the step does only the state-dependent work.
    """
    payload = np.asarray(payload, dtype=np.float64).reshape(-1)
    temperature = np.asarray(temperature, dtype=np.float64).reshape(-1)
    h = DT / n_substeps
    consts = np.empty((_N_CONSTS, payload.size), dtype=np.float64)
    mass = BASE_MASS + payload
    inv_mass = 1.0 / mass
    ix, iy, iz = _inertia(payload)
    inertia = np.stack([ix, iy, iz])
    nominal = np.array(_inertia(np.float64(NOMINAL_PAYLOAD))).reshape(3, 1)
    consts[_C_INV_MASS] = inv_mass
    consts[_C_LIN_DRAG] = h * _LINEAR_DRAG * inv_mass
    consts[_C_QUAD_DRAG] = h * _QUADRATIC_DRAG * inv_mass
    # The inner loop commands angular accelerations assuming the nominal inertia, so the true
    # response is scaled by gain = nominal / true inertia:
    #   d(omega)/dt = gain * (Kp * (cmd - angle) - Kd * omega) + gyroscopic + disturbance
    # (yaw: gain * Kr * (rate_cmd - omega)). Its linear part is integrated with the trapezoidal
    # rule (A-stable, second order), solved in closed form:
    #   omega' = K1 * omega + K2 * (u + d) - KA * angle,  u = cmd_gain * cmd.
    gain = nominal / inertia
    stiffness = gain * np.array([ATTITUDE_KP, ATTITUDE_KP, 0.0]).reshape(3, 1)
    damping = gain * np.array([ATTITUDE_KD, ATTITUDE_KD, YAW_RATE_KP]).reshape(3, 1)
    c = h * (stiffness * (h / 4) + damping / 2)
    consts[_C_K1] = (1.0 - c) / (1.0 + c)
    consts[_C_K2] = h / (1.0 + c)
    consts[_C_KA] = consts[_C_K2] * stiffness
    consts[_C_CMD_GAIN] = gain * np.array([ATTITUDE_KP, ATTITUDE_KP, YAW_RATE_KP]).reshape(3, 1)
    consts[_C_GYRO] = np.stack([(iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz])
    # The thrust acts at the geometric centre; the centre of mass is payload * dx / mass ahead
    # of it, and the controller is trimmed for the nominal payload's offset: the remaining
    # pitch torque is (offset - trimmed offset) * thrust (nose down for a heavier payload).
    dx = PAYLOAD_OFFSET[0]
    consts[_C_PITCH] = (payload * dx * inv_mass - NOMINAL_PAYLOAD * dx / _NOMINAL_MASS) / iy
    consts[_C_RESISTANCE] = UAV_BATTERY.internal_resistance(temperature)
    consts[_C_SOC_PER_COULOMB] = DT / (3600.0 * UAV_BATTERY.capacity(temperature))
    # momentum theory: ideal induced power T^1.5 / sqrt(2 rho A), over the efficiencies
    consts[_C_POWER] = 1.0 / (
        np.sqrt(2.0 * _air_density(temperature) * ROTOR_DISK_AREA)
        * FIGURE_OF_MERIT
        * DRIVE_EFFICIENCY
    )
    return consts


def _sample_starts(rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Draw ``k`` start states (shape ``(13, k)``) and target centres (world x, y; ``(2, k)``)."""
    u = rng.uniform(_START_LOW, _START_HIGH, size=(k, _START_LOW.size)).T
    state = np.ascontiguousarray(u[:_STATE_DIM])
    bearing, distance, launch_x, launch_y = u[_STATE_DIM:]
    target = np.stack([distance * np.cos(bearing), distance * np.sin(bearing)])
    # positions are in the mission frame, centred on the target
    state[0] = launch_x - target[0]
    state[1] = launch_y - target[1]
    return state, target


def _simulate(
    state: np.ndarray, consts: np.ndarray, actions: np.ndarray, n_substeps: int = N_SUBSTEPS
) -> tuple[np.ndarray, np.ndarray]:
    """Advance every vehicle by one env step, in place: the ONE dynamics of both envs.

    Elementwise NumPy on arrays of shape ``(n,)`` / ``(3, n)``, with no loop over vehicles, so
    every vehicle's result is the same whatever the batch size (bit for bit).

    :param state: float64 ``(13, n)``, changed in place.
    :param consts: float64 ``(_N_CONSTS, n)`` from :func:`_vehicle_constants` (same
        ``n_substeps``).
    :param actions: float64 ``(n, 4)`` in ``[-1, 1]``.
    :param n_substeps: integration substeps per env step.
    :return: ``(reward, terminated)``, shapes ``(n,)``.
    """
    h = DT / max(n_substeps, 1)
    pos = state[0:3]
    att = state[3:6]
    vel = state[6:9]
    rates = state[9:12]
    soc = state[12]
    cmd = actions.T[1:] * _COMMAND_SCALE  # roll, pitch set-points (rad), yaw-rate set-point

    sin = np.sin(att)
    cos = np.cos(att)
    sr, sp, sy = sin
    cr, cp, cy = cos

    # ---- thrust and battery (held over the env step) ----
    cos_tilt = np.maximum(cr * cp, MIN_TILT_COMPENSATION)
    thrust = actions[:, 0] * (_HOVER_THRUST * THRUST_RANGE)
    thrust += _HOVER_THRUST
    thrust /= cos_tilt
    resistance = consts[_C_RESISTANCE]
    power_coef = consts[_C_POWER]
    v_oc = UAV_BATTERY.open_circuit_voltage(soc)
    current = UAV_BATTERY.current(
        power_coef * thrust * np.sqrt(thrust) + HOTEL_POWER, v_oc, resistance
    )
    # the terminal voltage under that load caps what the motors can make (thrust ~ voltage^2)
    v_ratio = v_oc - resistance * current
    v_ratio *= 1.0 / _FULL_VOLTAGE
    ceiling = v_ratio * v_ratio
    ceiling *= MAX_THRUST_FULL
    limited = thrust > ceiling
    if limited.any():  # rare: a cold or empty pack; elementwise, so batch-independent
        np.minimum(thrust, ceiling, out=thrust)
        current = UAV_BATTERY.current(
            power_coef * thrust * np.sqrt(thrust) + HOTEL_POWER, v_oc, resistance
        )
    current *= consts[_C_SOC_PER_COULOMB]
    soc -= current
    np.maximum(soc, 0.0, out=soc)
    h_thrust_per_mass = thrust * consts[_C_INV_MASS]
    h_thrust_per_mass *= h
    # angular-acceleration input held over the step: commands and the payload's pitch torque
    u = consts[_C_CMD_GAIN] * cmd
    u[1] += consts[_C_PITCH] * thrust

    lin_drag = consts[_C_LIN_DRAG]
    quad_drag = consts[_C_QUAD_DRAG]
    k1 = consts[_C_K1]
    k2 = consts[_C_K2]
    ka = consts[_C_KA]
    gyro = consts[_C_GYRO]
    g0, g1, g2 = gyro
    dv = np.empty_like(vel)
    dv0, dv1, dv2 = dv
    drag = np.empty_like(vel)
    new_rates = np.empty_like(rates)
    n0, n1, n2 = new_rates
    tmp = np.empty_like(vel)
    t0, t1, t2 = tmp
    h_gravity = h * GRAVITY

    for i in range(n_substeps):
        if i:
            np.sin(att, out=sin)
            np.cos(att, out=cos)
        # -- translation (world frame, z up): thrust along body z, gravity, drag; Euler --
        np.multiply(sp, cr, out=t0)
        np.multiply(cy, t0, out=dv0)
        np.multiply(sy, sr, out=t1)
        dv0 += t1
        np.multiply(sy, t0, out=dv1)
        np.multiply(cy, sr, out=t1)
        dv1 -= t1
        np.multiply(cp, cr, out=dv2)
        dv *= h_thrust_per_mass
        np.abs(vel, out=drag)
        drag *= quad_drag
        drag += lin_drag
        drag *= vel
        dv -= drag
        dv2 -= h_gravity
        vel += dv
        np.multiply(vel, h, out=tmp)
        pos += tmp
        # -- rotation (body rates): controller + inertia (trapezoidal), gyroscopic (explicit) --
        p, q, r = rates
        np.multiply(q, r, out=n0)
        n0 *= g0
        np.multiply(p, r, out=n1)
        n1 *= g1
        np.multiply(p, q, out=n2)
        n2 *= g2
        new_rates += u
        new_rates *= k2
        np.multiply(ka, att, out=tmp)
        new_rates -= tmp
        np.multiply(k1, rates, out=tmp)
        new_rates += tmp
        # -- attitude (ZYX Euler angles) with the mean body rate over the substep --
        rates += new_rates
        rates *= 0.5
        p, q, r = rates
        w, scratch, _ = drag  # free again: scratch rows
        np.multiply(q, sr, out=w)
        np.multiply(r, cr, out=scratch)
        w += scratch  # q sin(roll) + r cos(roll)
        np.divide(sp, cp, out=t0)
        t0 *= w
        t0 += p  # d(roll)/dt
        np.multiply(q, cr, out=t1)
        np.multiply(r, sr, out=scratch)
        t1 -= scratch  # d(pitch)/dt
        np.divide(w, cp, out=t2)  # d(yaw)/dt
        tmp *= h
        att += tmp
        rates[...] = new_rates

    # wrap the yaw to [-pi, pi] (elementwise: a yaw inside is unchanged, whatever the batch)
    yaw = att[2]
    if (np.abs(yaw) > math.pi).any():
        yaw -= (2.0 * math.pi) * np.round(yaw * (0.5 / math.pi))

    # ---- mission ----
    x, y, z = pos
    grounded = z <= 0.0
    failed = vel[2] < -CRASH_SPEED
    failed &= grounded  # crash
    failed |= np.abs(att[0]) > CRASH_TILT  # loss of control
    failed |= np.abs(att[1]) > CRASH_TILT
    failed |= np.abs(x) > XY_LIMIT  # out of bounds
    failed |= np.abs(y) > XY_LIMIT
    failed |= z > Z_LIMIT
    empty = soc <= 0.0
    in_area = x * x
    in_area += y * y
    collecting = in_area <= AREA_RADIUS**2
    collecting &= np.abs(z - _DATA_BAND_MID) <= _DATA_BAND_HALF
    reward = collecting * DATA_REWARD
    reward -= np.where(failed, CRASH_PENALTY, empty * BATTERY_PENALTY)
    terminated = failed | empty
    terminated |= grounded
    return reward, terminated


def _observation_bounds(visible: str) -> tuple[np.ndarray, np.ndarray]:
    """The observation Box bounds (float32): 13 state variables and the visible parameter."""
    inf = np.inf
    lo, hi = PHYSICAL_LIMITS[visible]
    low = [-XY_LIMIT, -XY_LIMIT, 0.0, -math.pi, -math.pi / 2, -math.pi]
    low += [-inf] * 6 + [0.0, lo]
    high = [XY_LIMIT, XY_LIMIT, Z_LIMIT, math.pi, math.pi / 2, math.pi]
    high += [inf] * 6 + [1.0, hi]
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


_POSITION_LOW = np.array([-XY_LIMIT, -XY_LIMIT, 0.0], dtype=np.float32)
_POSITION_HIGH = np.array([XY_LIMIT, XY_LIMIT, Z_LIMIT], dtype=np.float32)


def _observation(state: np.ndarray, visible: np.ndarray, clip: bool) -> np.ndarray:
    """The float32 observations, shape ``(n, 14)``.

    Only a terminal state (out of bounds, on the ground) leaves the observation Box: ``clip``
    (set when some episode terminated) clips the position to it.
    """
    obs = np.empty((state.shape[1], _STATE_DIM + 1), dtype=np.float32)
    obs[:, :_STATE_DIM] = state.T
    obs[:, _STATE_DIM] = visible
    if clip:
        position = obs[:, :3]
        np.maximum(position, _POSITION_LOW, out=position)
        np.minimum(position, _POSITION_HIGH, out=position)
    return obs


def _check_hidden(hidden: Any) -> tuple[str, str]:
    """Return ``(hidden, visible)`` parameter names or raise a ``ValueError``."""
    if not isinstance(hidden, str) or hidden not in PARAM_NAMES:
        raise ValueError(f"hidden must be one of {list(PARAM_NAMES)}, got {hidden!r}")
    return hidden, PARAM_NAMES[1 - PARAM_NAMES.index(hidden)]


def _check_limits(name: str, field: str, low: float, high: float) -> None:
    """Raise a ``ValueError`` if ``[low, high]`` leaves the physical limits of ``name``."""
    lo, hi = PHYSICAL_LIMITS[name]
    if low < lo or high > hi:
        unit = "kg" if name == "payload_mass" else "degC"
        raise ValueError(
            f"{field} must lie within the model's limits [{lo}, {hi}] {unit} for {name!r}, "
            f"got values in [{low}, {high}]"
        )


def _build_priors(
    hidden: Any,
    hidden_param_values: Any,
    hidden_param_range: Any,
) -> tuple[str, str, HiddenParamPrior, HiddenParamPrior, HiddenParamPrior]:
    """Validate the constructor kwargs.

    :return: ``(hidden_name, visible_name, full prior, hidden prior, visible prior)``; the full
        prior holds both parameters (draw order: payload mass, then temperature).
    """
    hidden_name, visible_name = _check_hidden(hidden)
    values = {} if hidden_param_values is None else hidden_param_values
    ranges = {} if hidden_param_range is None else hidden_param_range
    if isinstance(values, Mapping) and isinstance(ranges, Mapping):
        # the defaults are ranges, which HiddenParamPrior.from_kwargs cannot take as defaults
        defaults = {
            name: bounds
            for name, bounds in DEFAULT_HIDDEN_PARAM_RANGES.items()
            if name not in values and name not in ranges
        }
        ranges = {**defaults, **ranges}
    placeholder = {name: [bounds[0]] for name, bounds in DEFAULT_HIDDEN_PARAM_RANGES.items()}
    full = HiddenParamPrior.from_kwargs(placeholder, values, ranges)
    for name in PARAM_NAMES:
        kind = "hidden_param_values" if full.kind(name) == "discrete" else "hidden_param_range"
        _check_limits(name, f"{kind}[{name!r}]", *full.bounds(name))
    spec = full.to_dict()
    hidden_prior = HiddenParamPrior.from_dict({hidden_name: spec[hidden_name]})
    visible_prior = HiddenParamPrior.from_dict({visible_name: spec[visible_name]})
    return hidden_name, visible_name, full, hidden_prior, visible_prior


class _UAVSetup:
    """What both UAV envs set up from the same kwargs (the parameters and the spaces)."""

    hidden_param_name: str
    visible_param_name: str
    param_prior: HiddenParamPrior
    hidden_param_prior: HiddenParamPrior
    visible_param_prior: HiddenParamPrior
    render_mode: str | None
    _obs_low: np.ndarray
    _obs_high: np.ndarray

    def _configure(
        self,
        render_mode: Any,
        hidden: Any,
        hidden_param_values: Any,
        hidden_param_range: Any,
    ) -> tuple[spaces.Box, spaces.Box]:
        """Validate the shared kwargs and set the attributes above.

        :return: the single-env observation and action spaces
        """
        _check_render_mode(render_mode)
        (
            self.hidden_param_name,
            self.visible_param_name,
            self.param_prior,
            self.hidden_param_prior,
            self.visible_param_prior,
        ) = _build_priors(hidden, hidden_param_values, hidden_param_range)
        self.render_mode = render_mode
        self._obs_low, self._obs_high = _observation_bounds(self.visible_param_name)
        observation_space = spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)
        return observation_space, spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)


def _check_override_limits(override: Mapping[str, Any]) -> None:
    """Raise a ``ValueError`` if a reset override leaves the physical limits."""
    for name, value in override.items():
        array = np.asarray(value)
        _check_limits(
            name, f"options['hidden_params'][{name!r}]", float(array.min()), float(array.max())
        )


def _check_render_mode(render_mode: Any) -> None:
    """Raise a ``ValueError`` unless ``render_mode`` is ``None`` (the env does not render)."""
    if render_mode is not None:
        raise ValueError(
            f"HP-UAV-v0 has no rendering: render_mode must be None, got {render_mode!r}"
        )


class HPUAVEnv(_UAVSetup, Env):
    """
    ## Description

    A quadrotor on an ISR (intelligence, surveillance, reconnaissance) mission, after the UAV
    ISR environment of Conlon et al. (2022) used in Reale & Russell's hidden-parameter paper:
    fly from the launch point to a target area and collect data there without crashing or
    emptying the battery. The vehicle is a 1.5 kg quadrotor with four 10-inch rotors, a 4S LiPo
    pack and a payload (an ISR sensor pod). Two parameters are fixed during an episode and drawn
    anew at every reset: the **payload mass** and the **ambient temperature**. `hidden=` picks
    the one that is *hidden*; the other is *visible* as the 14th observation variable, as in the
    paper. The payload acts through the vertical dynamics and the attitude, the temperature
    through the battery.

    *Dynamics.* A 6-DOF rigid body; world frame x, y horizontal and z up, body frame x forward,
    y left, z up, attitude as ZYX Euler angles (roll, pitch, yaw):

    *m dv/dt = R(roll, pitch, yaw) (0, 0, T) - m g e<sub>z</sub> - (k<sub>1</sub> +
    k<sub>2</sub> |v|) v*  (gravity, rotor drag k<sub>1</sub>, body drag k<sub>2</sub>)

    *I dω/dt = τ + τ<sub>payload</sub> - ω × I ω*  (body rates ω, diagonal inertia I)

    and the Euler-angle kinematics. An inner loop (the flight controller) turns the action into
    the torque τ: a PD attitude controller for roll and pitch (6 rad/s, damping 0.9), a P
    yaw-rate controller, designed for the nominal vehicle (payload 0.25 kg), without integrator.
    The payload is a point mass 2 cm forward of and 10 cm below the centre: it adds mass and
    inertia and shifts the centre of mass forward, so the thrust makes a pitch torque
    τ<sub>payload</sub> (the controller is trimmed for the nominal payload's offset). One step is
    0.1 s, integrated in 2 substeps of 0.05 s: semi-implicit Euler for the translation, the
    trapezoidal rule (A-stable) for the stiff linear part of the controlled rotation, explicit
    gyroscopic terms. Against a 100-substep reference, the RMS error over 50 sticky-random steps
    is at most 1.5 % of the payload's effect on the positions, velocities and pitch (5 cm in
    x, 1.2 cm/s in vz, 0.1° in pitch) and about 10 % of its (small, inertia-only) effect on the
    roll and the body rates.

    *Why vectorized NumPy.* The analysis collects thousands of trajectories and RL needs
    millions of steps, and a Python loop over vehicles (or a per-vehicle ODE solver) would spend
    its time in the interpreter. Every vehicle is a column of float64 arrays of shape `(n,)` /
    `(3, n)`, and one env step is about 150 elementwise NumPy calls whatever `n`, so the cost per
    vehicle falls as `1 / n`: about 1.4 M env-steps/s at 1024 sub-envs in
    `HPUAVVectorEnv` (2 M at 4096) on a loaded 2-core VM, against about 4 k steps/s for this
    single env. Both run the same batched function (this env is a batch of one), so they give
    bit-identical trajectories.

    ## Action Space

    The action is a `Box(-1, 1, (4,), float32)` of set-points for the inner loop (like PX4's
    Stabilized mode or an angle mode); values outside `[-1, 1]` are clipped:

    | Num | Action                                 | Min | Max | Scaling                     |
    |-----|----------------------------------------|-----|-----|-----------------------------|
    | 0   | collective thrust (vertical component) | -1  | 1   | (1 + 0.3 a) × 17.17 N       |
    | 1   | roll set-point (positive: right down)  | -1  | 1   | a × 20°                     |
    | 2   | pitch set-point (positive: nose down)  | -1  | 1   | a × 20°                     |
    | 3   | yaw-rate set-point                     | -1  | 1   | a × 1 rad/s                 |

    17.17 N is the hover thrust of the nominal vehicle (1.75 kg); the thrust is divided by
    cos(roll) cos(pitch) (at most 2x) so that action 0 sets the vertical component.

    Why not four rotor commands: a quadrotor is open-loop unstable, and random rotor commands
    flip it within a second, so random trajectories would be tumbles into the ground. Why not
    an altitude or velocity hold: it would cancel the payload's effect. With these set-points a
    random (or sticky random) policy keeps the vehicle upright and flying for the 30-50 steps
    the analysis uses (crashes, landings or an empty battery in under 1 % of 50-step episodes),
    and the payload shows directly: the vertical acceleration at a given collective is
    *T / m - g*, from +1.6 m/s² (no payload) to -1.2 m/s² (0.5 kg) at action 0, the untrimmed
    centre-of-mass offset tilts the vehicle (pitch -4.5° to +3.3° at rest) and the inertia
    changes the attitude response. The collective and attitude set-points are also a common,
    well-conditioned action space for learning.

    ## Observation Space

    The observation is a `float32` `ndarray` with shape `(14,)`: 13 state variables and the
    visible parameter. Positions are in the mission frame, centred on the target area.

    | Num | Observation                             | Min   | Max  | Unit        |
    |-----|-----------------------------------------|-------|------|-------------|
    | 0   | position x (from the target centre)     | -100  | 100  | m           |
    | 1   | position y (from the target centre)     | -100  | 100  | m           |
    | 2   | position z (altitude)                   | 0     | 100  | m           |
    | 3   | roll                                    | -π    | π    | rad         |
    | 4   | pitch                                   | -π/2  | π/2  | rad         |
    | 5   | yaw                                     | -π    | π    | rad         |
    | 6   | velocity x                              | -Inf  | Inf  | m/s         |
    | 7   | velocity y                              | -Inf  | Inf  | m/s         |
    | 8   | velocity z                              | -Inf  | Inf  | m/s         |
    | 9   | roll rate (body x)                      | -Inf  | Inf  | rad/s       |
    | 10  | pitch rate (body y)                     | -Inf  | Inf  | rad/s       |
    | 11  | yaw rate (body z)                       | -Inf  | Inf  | rad/s       |
    | 12  | battery state of charge                 | 0     | 1    | fraction    |
    | 13  | ambient temperature (visible parameter) | -40   | 60   | degC        |

    With `hidden="ambient_temperature"`, observation 13 is the payload mass, in kg, with the
    bounds 0 and 2.

    The position bounds are those of the flight area (leaving it ends the episode, and the last
    observation is clipped to them); roll and pitch never reach their bounds (beyond 1 rad is a
    crash); the bounds of the visible parameter are its physical limits.

    ## Rewards

    - +1 for every step in the collection zone (data collected): within 10 m horizontally of
      the target centre and at 5-15 m altitude.
    - -100 on a crash or on leaving the flight area, -50 on an empty battery (added to the
      step's reward).

    ## Starting State

    The target centre is drawn 20-60 m (uniform) from the launch point in a uniform direction
    (its world coordinates are the attribute `target`); the vehicle starts within 2 m of the
    launch point at 20-35 m altitude, with roll and pitch in [-0.05, 0.05] rad, yaw in
    [-π, π], velocities in [-0.5, 0.5] m/s, body rates in [-0.05, 0.05] rad/s and a state of
    charge in [0.6, 1.0], all uniform.

    ## Episode End

    1. Termination, crash (-100): touching the ground (z <= 0) faster than 2 m/s, or a roll or
       pitch beyond 1 rad (loss of control).
    2. Termination, out of bounds (-100): |x| or |y| above 100 m, or z above 100 m.
    3. Termination, empty battery (-50): the state of charge reaches 0.
    4. Termination, landing (no penalty): touching the ground at 2 m/s or slower.
    5. Truncation: the episode reaches 400 steps (40 s; the `TimeLimit` added by
       `gymnasium.make`).

    ## Hidden Parameters

    | Name                  | Default prior      | Limits       | Acts through               |
    |-----------------------|--------------------|--------------|----------------------------|
    | `payload_mass`        | U[0, 0.5] kg       | [0, 2] kg    | mass, inertia, centre of   |
    |                       |                    |              | mass                       |
    | `ambient_temperature` | U[-20, 20] °C      | [-40, 60] °C | battery resistance and     |
    |                       |                    |              | capacity, air density      |

    - `hidden="payload_mass"` (default) or `hidden="ambient_temperature"` picks the hidden one;
      the other is observation 13. `info["hidden_params"]` is `{hidden: float}` on reset and at
      every step (only the hidden one); both are the attributes `hidden_params` and
      `visible_params`.
    - Both are drawn at every `reset()` from `self.np_random` (payload first), before the
      target and the start. `hidden_param_values={name: [...]}` sets a discrete set and
      `hidden_param_range={name: (low, high)}` a uniform range, for either name (the visible
      one's distribution is set the same way). Priors must lie within the limits.
    - `reset(options={"hidden_params": {...}})` fixes either or both for one episode (any value
      within the limits, inside the prior or not).
    - `hidden_param_prior` is the prior of the hidden parameter only; `visible_param_prior`
      that of the visible one.
    - Ranges: 0-0.5 kg is a typical sensor payload for a 1.5 kg quadrotor, keeps the thrust
      margin above 2 and keeps a random policy's altitude drift (about 10 m in 50 steps at the
      ends of the range) inside the flight area. -20 to 20 °C is where the temperature
      matters: above about 20 °C the pack's resistance and capacity change little and the
      thinner warm air costs about as much rotor power as the lower resistance saves, so the
      charge used is nearly the same from 20 to 40 °C (0.074 vs 0.071 over 50 sticky-random
      steps, against 0.119 at -10 °C and 0.126 at -20 °C), so a flight tells those
      temperatures apart only by a difference of a few percent in the charge used, and a prior
      over them mostly measures that. Below
      about -12 °C the voltage sag also caps the thrust (see the battery model): at -20 °C
      with 0.5 kg the vehicle sinks (mean vertical velocity -4.2 m/s) and 14 % of 50-step
      sticky-random episodes end early (landing or crash), against under 1 % elsewhere.
    - Measured with a random policy (2000 episodes of 50 steps, same seeds): with 0 vs 0.5 kg
      the mean vertical velocity is +2.4 vs -2.1 m/s (std 1.2 vs 1.1) and the mean pitch -4.2°
      vs +3.1° (std 4.6°), while the battery drop is the same (0.075); at -10 vs 40 °C the
      battery drops 0.115 vs 0.069 (1.7x), while the vertical velocity differs by 0.008 m/s
      RMS (the thrust ceiling, see below).

    ## Battery Model

    `gym_hp_envs.battery.BatteryModel`: an internal-resistance (Rint) equivalent-circuit model
    of the 4S pack, *P = V<sub>oc</sub>(SoC) I - R(T) I²*, with an Arrhenius internal
    resistance *R(T) = R<sub>25</sub> exp(E<sub>a</sub>/R<sub>gas</sub> (1/T - 1/T<sub>25</sub>))*
    (R<sub>25</sub> = 30 mΩ, E<sub>a</sub> = 28 kJ/mol: 135 mΩ at -10 °C, 17.5 mΩ at 40 °C), a
    usable capacity that drops in the cold (65 % at -10 °C, 102 % at 40 °C) and coulomb
    counting, *dSoC/dt = -I / (3600 Q(T))*. References: X. Hu, S. Li, H. Peng, "A comparative
    study of equivalent circuit models for Li-ion batteries", J. Power Sources 198 (2012)
    359-367; G. L. Plett, *Battery Management Systems, Vol. I: Battery Modeling*, Artech
    House, 2015.

    The load is the rotors' electrical power from momentum theory (J. G. Leishman,
    *Principles of Helicopter Aerodynamics*, 2nd ed., 2006), *P = T<sup>1.5</sup> /
    sqrt(2 ρ A) / (FM η) + 15 W* (figure of merit 0.65, drive efficiency 0.75, 15 W for the
    avionics and sensor), with the air density ρ(T) of the ideal gas at sea level (denser cold
    air needs about 8 % less power at -10 °C than at 40 °C). The thrust follows the command
    (the ESC compensates the voltage) up to a ceiling of 45 N × (V/16.8 V)² at the terminal
    voltage V: only a cold pack under a high thrust command reaches it, the one, mild, way the
    temperature acts on the flight. The pack's charge is scaled to 0.3 Ah (a real 5 Ah pack
    would fly 20 minutes) so that a 50-step trajectory uses a visible part of it: hover
    endurance from full is 74 s at 25 °C, 46 s at -10 °C, and a 50-step random episode uses
    about 7-12 % of the charge.

    ## Physics Checks

    Made with the env's own integrator (one vehicle, 15 °C):
    - Hover: at the nominal payload, level, action 0 gives zero vertical acceleration;
      with 0 / 0.5 kg it gives +1.624 / -1.220 m/s² (expected g (1.75/m - 1) = +1.635 / -1.226).
    - Terminal descent with 0.5 kg at action 0: 4.0654 m/s (the root of the drag balance,
      4.0654 m/s).
    - Forward flight at a 20° pitch set-point: the pitch settles at 20.000° (90 % in 0.6 s,
      overshoot 0.03°) and the speed at 10.2736 m/s (drag balance with g tan 20°: 10.2736).
    - Battery at 25 °C and SoC 0.8: hover power 226 W, 14.6 A, terminal voltage 15.4 V,
      6 W resistive loss; at -10 °C: 213 W, 15.4 A, 13.8 V, 32 W loss.

    ## Arguments

    - `render_mode`: must be `None` (no rendering).
    - `hidden`: `"payload_mass"` (default) or `"ambient_temperature"`; anything else raises a
      `ValueError`.
    - `hidden_param_values`: discrete value sets that replace the default priors, by name.
    - `hidden_param_range`: continuous `(low, high)` ranges that replace the default priors.

    ```python
    >>> import gymnasium as gym
    >>> import gym_hp_envs
    >>> env = gym.make("HP-UAV-v0", hidden="ambient_temperature")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, sorted(info["hidden_params"])
    ((14,), ['ambient_temperature'])
    >>> options = {"hidden_params": {"ambient_temperature": -5.0, "payload_mass": 0.3}}
    >>> obs, info = env.reset(options=options)
    >>> info["hidden_params"], float(obs[13])
    ({'ambient_temperature': -5.0}, 0.30000001192092896)

    ```

    ## Version History

    * v0: Initial version.
    """

    metadata = {"render_modes": [], "render_fps": round(1 / DT)}  # noqa: RUF012

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        hidden: str = "payload_mass",
        hidden_param_values: Mapping[str, Sequence[float]] | None = None,
        hidden_param_range: Mapping[str, tuple[float, float]] | None = None,
    ) -> None:
        self.observation_space, self.action_space = self._configure(
            render_mode, hidden, hidden_param_values, hidden_param_range
        )
        self.hidden_params: dict[str, float] = {}
        self.visible_params: dict[str, float] = {}
        self._state: np.ndarray | None = None  # (13, 1)
        self._target = np.zeros((2, 1))
        self._consts = np.zeros((_N_CONSTS, 1))
        self._visible = np.zeros(1)

    @property
    def state(self) -> np.ndarray | None:
        """The float64 state, shape ``(13,)`` (a view: writing it changes the env), or ``None``."""
        return None if self._state is None else self._state[:, 0]

    @state.setter
    def state(self, value: Any) -> None:
        array = np.asarray(value, dtype=np.float64)
        if array.shape != (_STATE_DIM,):
            raise ValueError(f"state must have shape ({_STATE_DIM},), got {array.shape}")
        self._state = array.reshape(_STATE_DIM, 1).copy()

    @property
    def target(self) -> np.ndarray:
        """The target centre in the world frame (x, y), m; the launch point is the origin."""
        return self._target[:, 0]

    def _info(self) -> dict[str, Any]:
        return {"hidden_params": dict(self.hidden_params)}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise ResetNeeded("Cannot call step() before reset(); call env.reset() first.")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,):
            raise ValueError(
                f"action must have shape (4,) (thrust, roll, pitch, yaw rate), got shape {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        a = np.clip(a, -1.0, 1.0).reshape(1, 4)
        reward, terminated = _simulate(self._state, self._consts, a)
        obs = _observation(self._state, self._visible, bool(terminated[0]))
        # truncated=False: the time limit is the TimeLimit wrapper added by gymnasium.make
        return obs[0], float(reward[0]), bool(terminated[0]), False, self._info()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the vehicle, drawing both parameters, a target and a start from ``np_random``.

        :param seed: the seed of ``np_random``, as in ``gymnasium.Env.reset``.
        :param options: ``{"hidden_params": {name: value}}`` fixes the payload mass and/or the
            ambient temperature (either name, hidden or visible) for this episode.
        :return: the observation and ``{"hidden_params": {hidden_name: value}}``.
        """
        super().reset(seed=seed)
        params = self.param_prior.draw(self.np_random, options, check=_check_override_limits)
        state, target = _sample_starts(self.np_random, 1)
        self.hidden_params = {self.hidden_param_name: params[self.hidden_param_name]}
        self.visible_params = {self.visible_param_name: params[self.visible_param_name]}
        self._consts = _vehicle_constants(
            np.array([params["payload_mass"]]), np.array([params["ambient_temperature"]])
        )
        self._visible = np.array([params[self.visible_param_name]])
        self._state, self._target = state, target
        obs = _observation(self._state, self._visible, False)
        return obs[0], self._info()


class HPUAVVectorEnv(_UAVSetup, NextStepAutoreset, VectorEnv):
    """A native NumPy vector version of :class:`HPUAVEnv`.

    Every sub-env has its own payload mass and ambient temperature, drawn from the vector env's
    ``np_random`` at ``reset()`` and again at each sub-env's autoreset
    (``AutoresetMode.NEXT_STEP``: the step after an episode ends resets that sub-env, ignores
    its action and returns reward 0). ``info["hidden_params"]`` is ``{hidden_name: float64
    array of shape (num_envs,)}`` on reset and at every step; ``reset(options={"hidden_params":
    {name: v}})`` with ``v`` a scalar or an array of shape ``(num_envs,)`` fixes the values for
    the episodes that this reset starts. The state is ``state``, a float64 array of shape
    ``(13, num_envs)``, and the target centres are ``target``, shape ``(2, num_envs)``. All
    sub-envs are stepped by the same batched function as :class:`HPUAVEnv` (which is a batch of
    one), so a sub-env and the single env give bit-identical trajectories.

    :param num_envs: the number of sub-environments.
    :param max_episode_steps: episodes are truncated after this many steps.
    :param render_mode: must be ``None`` (no rendering).
    :param hidden: ``"payload_mass"`` (default) or ``"ambient_temperature"``.
    :param hidden_param_values: discrete value sets that replace the default priors, by name.
    :param hidden_param_range: continuous ``(low, high)`` ranges that replace the default priors.
    """

    metadata = {  # noqa: RUF012  (Gymnasium's convention: a plain class-level dict)
        "render_modes": [],
        "render_fps": round(1 / DT),
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = 400,
        render_mode: str | None = None,
        *,
        hidden: str = "payload_mass",
        hidden_param_values: Mapping[str, Sequence[float]] | None = None,
        hidden_param_range: Mapping[str, tuple[float, float]] | None = None,
    ) -> None:
        self.num_envs = check_positive_int("num_envs", num_envs)
        self.max_episode_steps = check_positive_int("max_episode_steps", max_episode_steps)
        self.single_observation_space, self.single_action_space = self._configure(
            render_mode, hidden, hidden_param_values, hidden_param_range
        )
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

        n = self.num_envs
        self.state: np.ndarray | None = None
        self.target = np.zeros((2, n))
        self.hidden_params: dict[str, np.ndarray] = {}
        self.visible_params: dict[str, np.ndarray] = {}
        self._params: dict[str, np.ndarray] = {}
        self._consts = np.zeros((_N_CONSTS, n))
        self._begin_episodes()
        self._action_shape = (n, 4)

    def _check_actions(self, actions: Any) -> np.ndarray:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self._action_shape:
            raise ValueError(
                f"actions must have shape {self._action_shape} (one (thrust, roll, pitch, yaw "
                f"rate) row per sub-env), got shape {a.shape}"
            )
        if a.min() >= -1.0 and a.max() <= 1.0:  # the usual case (False for NaN)
            return a
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite numbers, got NaN or inf")
        return np.clip(a, -1.0, 1.0)

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self.state is None:
            raise ResetNeeded("Cannot call step() before reset(); call envs.reset() first.")
        a = self._check_actions(actions)
        reward, terminated = _simulate(self.state, self._consts, a)
        truncated = self._end_step(reward, terminated)
        obs = self._observation(bool(terminated.any()))
        return obs, reward, terminated, truncated, self._info()

    def _set_params(self, idx: np.ndarray | slice, params: Mapping[str, np.ndarray]) -> None:
        for name in PARAM_NAMES:
            self._params[name][idx] = params[name]
        self._consts[:, idx] = _vehicle_constants(
            params["payload_mass"], params["ambient_temperature"]
        )

    def _start_episodes(self, idx: np.ndarray, params: dict[str, np.ndarray]) -> None:
        """Start new episodes in the sub-envs ``idx`` (autoreset), with the parameters drawn."""
        self._set_params(idx, params)
        state, target = _sample_starts(self.np_random, idx.size)
        assert self.state is not None
        self.state[:, idx] = state
        self.target[:, idx] = target

    def _observation(self, clip: bool) -> np.ndarray:
        assert self.state is not None
        return _observation(self.state, self._params[self.visible_param_name], clip)

    def _info(self) -> dict[str, Any]:
        return {
            "hidden_params": {
                self.hidden_param_name: self.hidden_params[self.hidden_param_name].copy()
            }
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env, drawing parameters, targets and starts from ``np_random``.

        :param seed: the seed of ``np_random``.
        :param options: ``{"hidden_params": {name: v}}``, ``v`` a scalar or an array of shape
            ``(num_envs,)``, fixes the payload mass and/or the ambient temperature for these
            episodes (later autoresets draw from the priors again).
        :return: the observations, shape ``(num_envs, 14)``, and ``{"hidden_params": {...}}``.
        """
        super().reset(seed=seed)
        n = self.num_envs
        params = self.param_prior.draw_batch(
            self.np_random, n, options, check=_check_override_limits
        )
        self._params = {name: np.empty(n) for name in PARAM_NAMES}
        self._set_params(slice(None), params)
        # views: autoresets update them in place
        self.hidden_params = {self.hidden_param_name: self._params[self.hidden_param_name]}
        self.visible_params = {self.visible_param_name: self._params[self.visible_param_name]}
        self.state, self.target = _sample_starts(self.np_random, n)
        self._begin_episodes()
        return self._observation(False), self._info()
