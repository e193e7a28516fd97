"""The PID speed loop on the wire: a move simulated in time, and what the power bus draws of it.

The motor, the worm and the load are :mod:`raccoonsim.hardware.motor`'s (equations (1)-(3)).

Dynamics (between PID samples the duty is held, zero-order hold):

    J_eq d(omega)/dt = kt I - tau_L - tau_0,    I = (duty V_rail - ke omega) / R,
    J_eq = J_motor + m r^2 / (N^2 eta)                                                  (4)

The robot's mass is reflected to the motor shaft through the wheels and the worm in the
driving direction: accelerating it through the lossy worm costs 1 / eta more motor torque,
the same convention as tau_L (when the motor brakes, the self-locking worm cannot pass the
robot's momentum back either, so the same J_eq is kept; the robot's kinetic energy,
~1e-4 J, is negligible anyway). (4) is linear in omega:
omega(t) = omega_ss + (omega_0 - omega_ss) exp(-t / tau_m), with tau_m = J_eq R / (kt ke) and
omega_ss = (duty V_rail - R (tau_L + tau_0) / kt) / ke, which the simulation uses as an exact
(exponential) integrator over fixed sub-steps of ``pid_period_s / 10``. omega never goes
negative: at rest, with kt I below the load, the robot stays (self-locking, static friction).

Speed loop: a discrete PID every ``pid_period_s`` on the speed error e in m/min (the paper's
unit: ``pid_kp`` is duty per m/min), with an ideal speed measurement,

    u_k = kp e_k + ki S_k - kd (v_k - v_{k-1}) / T,    S_k = S_{k-1} + e_k T,    duty = clip(u_k, 0, 1)

(derivative on the measurement, no kick at the start); anti-windup by conditional
integration: S is frozen while the output saturates and the error would push it further
(Åström & Murray, *Feedback Systems*, 2008, sec. 10.4). Sampled with a zero-order hold, the
motor is v_(k+1) = alpha v_k + (1 - alpha) K duty_k - const, with alpha = exp(-T / tau_m) and
K = V_rail r / (ke N) (2.571 m/min per unit duty, tau_m = 4.44 ms, alpha = 0.105 with the
defaults); with the PI law the closed loop's characteristic polynomial is
z^2 + z (b kp + b ki T - 1 - alpha) + (alpha - b kp), b = (1 - alpha) K, whose root at z = -1
(a ring at the sampling Nyquist frequency) sets the limit K kp < (1 + alpha) / (1 - alpha)
- K ki T / 2 (kp < 0.465 with the defaults; the default 0.3 rings for ~0.2 s after the start,
see the tests). The move starts from rest with
S = 0; at the target the bridge is switched off and the worm holds (the coast-down,
~v tau_m < 0.1 mm, is neglected). Holding still costs nothing.

Fast path for the power bus: :func:`move_profile` integrates the steady state (3) over the
path's slopes in cells of at most 0.25 m and adds the start-up transient's extra time and
energy, taken from one cached :func:`simulate_move` per (slope rounded to 0.1°, direction).
The steady state assumes the loop holds the cruise speed (integral action); where the
cruise speed needs more than the full rail, the robot goes at the duty-1 speed instead.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .motor import G_M_S2, MotorParams, rail_voltage_v, cruise_speed_m_s, steady_state

CELL_M = 0.25  # [m] longest path cell over which move_profile holds the slope constant
SLOPE_KEY_DEG = 0.1  # [deg] slope rounding of the cached start-up transients
STARTUP_WINDOW_S = 3.0  # [s] first start-up simulation; doubled until the loop has settled
SUBSTEPS = 10  # integration sub-steps per PID period


# ---- dynamics -----------------------------------------------------------------------------
@dataclass(frozen=True)
class MoveTrace:
    """Samples of a simulated move at every integration sub-step, from rest to the target.

    ``position_m`` is the distance travelled from the start (>= 0, whatever the direction);
    ``duty`` is the duty applied from that sample on; ``current_a`` and ``power_w`` (rail
    power, clipped at 0) are the values at the sample; ``energy_j`` is the rail energy since
    the start, integrated exactly per sub-step."""

    t_s: np.ndarray
    position_m: np.ndarray
    speed_m_s: np.ndarray
    duty: np.ndarray
    current_a: np.ndarray
    power_w: np.ndarray
    energy_j: np.ndarray

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    @property
    def total_energy_j(self) -> float:
        return float(self.energy_j[-1])


def simulate_move(distance_m: float, slope_rad: float | Callable[[float], float], direction: float,
                  p: MotorParams, rail_v: float | None = None, max_time_s: float | None = None) -> MoveTrace:
    """Simulate a move of ``distance_m`` (> 0) from rest under the PID speed loop, eq. (4).

    ``slope_rad``: the wire's slope (rising toward B), a constant or a function of the
    distance travelled from the start (evaluated at each sub-step). ``direction``: +1 toward
    B, -1 toward A. The step is ``pid_period_s / SUBSTEPS`` with the exact exponential
    solution of (4) over it (the loop is sequential; only the constants are precomputed).
    Raises ValueError if the robot stalls (duty 1 and still at rest) or exceeds ``max_time_s``
    (default: 10 x the cruise time + 60 s).
    """
    distance_m = float(distance_m)
    if not distance_m > 0.0:
        raise ValueError(f"distance_m must be positive (got {distance_m})")
    d = 1.0 if direction > 0 else -1.0
    v_rail = rail_voltage_v(p, rail_v)
    kt, res, i0 = p.kt_n_m_a, p.resistance_ohm, p.no_load_current_a
    g_ratio = p.wheel_radius_m / p.gear_ratio  # v = omega * g_ratio
    tau0 = kt * i0
    tau_m = p.mechanical_time_constant_s
    period = p.pid_period_s
    h = period / SUBSTEPS
    decay = math.exp(-h / tau_m)
    grow = tau_m * (1.0 - decay)  # integral of exp(-t / tau_m) over a sub-step
    w = p.mass_kg * G_M_S2
    load_scale = p.wheel_radius_m / (p.gear_ratio * p.gear_efficiency)
    mu = p.friction_coefficient

    def load_torque(theta: float) -> float:  # eq. (1)-(2), scalar
        return (mu * w * math.cos(theta) + max(0.0, d * w * math.sin(theta))) * load_scale

    const_slope = not callable(slope_rad)
    tau_const = load_torque(float(slope_rad)) if const_slope else 0.0
    v_ref_min = p.speed_m_s * 60.0
    if max_time_s is None:
        max_time_s = 10.0 * distance_m / p.speed_m_s + 60.0
    kp, ki, kd = p.pid_kp, p.pid_ki, p.pid_kd

    t = x = omega = energy = 0.0
    integ = 0.0
    v_prev_min = 0.0
    ts, xs, vs, ds, cs, ps, es = [], [], [], [], [], [], []
    k = 0
    done = False
    while not done:
        # --- PID sample (speed in m/min)
        v_min = omega * g_ratio * 60.0
        e = v_ref_min - v_min
        deriv = -(v_min - v_prev_min) / period if k > 0 else 0.0
        v_prev_min = v_min
        u_try = kp * e + ki * (integ + e * period) + kd * deriv
        if not ((u_try > 1.0 and e > 0.0) or (u_try < 0.0 and e < 0.0)):
            integ += e * period
        duty = min(1.0, max(0.0, kp * e + ki * integ + kd * deriv))
        dv = duty * v_rail
        # --- plant over the PID period, SUBSTEPS exact sub-steps
        for _ in range(SUBSTEPS):
            tau_l = tau_const if const_slope else load_torque(float(slope_rad(x)))
            omega_ss = (dv - res * (tau_l + tau0) / kt) / kt
            cur = (dv - kt * omega) / res
            ts.append(t); xs.append(x); vs.append(omega * g_ratio); ds.append(duty)
            cs.append(cur); ps.append(max(0.0, dv * cur)); es.append(energy)
            if omega <= 0.0 and omega_ss <= 0.0:  # at rest, the motor cannot overcome the load
                if v_rail * kt / res <= tau_l + tau0:  # not even at duty 1 (stall torque kt V / R)
                    raise ValueError(f"the motor stalls: its stall torque {v_rail * kt / res:.4g} N m at "
                                     f"duty 1 is below the load {tau_l + tau0:.4g} N m at the motor shaft")
                om1, int_om, h_eff = 0.0, 0.0, h
            elif omega_ss >= 0.0 or omega * decay + omega_ss * (1.0 - decay) > 0.0:
                om1 = omega_ss + (omega - omega_ss) * decay
                int_om = omega_ss * h + (omega - omega_ss) * grow
                h_eff = h
            else:  # decelerates to rest within the sub-step and stays there
                t_stop = tau_m * math.log((omega - omega_ss) / (-omega_ss))
                om1 = 0.0
                int_om = omega_ss * t_stop + (omega - omega_ss) * tau_m * (1.0 - math.exp(-t_stop / tau_m))
                h_eff = h
            x1 = x + g_ratio * int_om
            if x1 >= distance_m:  # arrives within this sub-step: find the time (Newton)
                tt = h * (distance_m - x) / (x1 - x)
                for _n in range(8):
                    ex = math.exp(-tt / tau_m)
                    f = x + g_ratio * (omega_ss * tt + (omega - omega_ss) * tau_m * (1.0 - ex)) - distance_m
                    fp = g_ratio * (omega_ss + (omega - omega_ss) * ex)
                    if fp <= 0.0:
                        break
                    tt = min(h, max(0.0, tt - f / fp))
                ex = math.exp(-tt / tau_m)
                om1 = omega_ss + (omega - omega_ss) * ex
                int_om = omega_ss * tt + (omega - omega_ss) * tau_m * (1.0 - ex)
                h_eff, x1, done = tt, distance_m, True
            # rail energy over the sub-step: integral of dv * (dv - ke omega) / R, clipped at 0
            energy += max(0.0, dv * (dv * h_eff - kt * int_om) / res)
            t += h_eff
            x, omega = x1, om1
            if done:
                break
        k += 1
        if t > max_time_s:
            raise ValueError(f"the move of {distance_m} m did not finish within {max_time_s:.0f} s")
    cur = (dv - kt * omega) / res
    ts.append(t); xs.append(x); vs.append(omega * g_ratio); ds.append(duty)
    cs.append(cur); ps.append(max(0.0, dv * cur)); es.append(energy)
    return MoveTrace(*(np.asarray(v, dtype=float) for v in (ts, xs, vs, ds, cs, ps, es)))


# ---- what the power bus needs -------------------------------------------------------------
@dataclass(frozen=True)
class MoveSummary:
    """A move's totals at the motor rail."""

    duration_s: float
    energy_j: float
    mean_power_w: float
    mean_duty: float
    distance_m: float = 0.0


@dataclass(frozen=True)
class _Startup:
    position_m: np.ndarray
    t_s: np.ndarray
    energy_j: np.ndarray
    duty_time_s: np.ndarray  # integral of duty dt since the start
    window_m: float
    extra_t_s: float  # t(window) - window / v_ss
    extra_e_j: float  # E(window) - P_ss * window / v_ss
    extra_duty_s: float  # integral of duty - duty_ss * window / v_ss


@lru_cache(maxsize=4096)
def _startup(slope_key_deg: float, direction: float, p: MotorParams, rail_v: float) -> _Startup:
    """One start-up from rest at a constant slope, long enough for the loop to settle."""
    theta = math.radians(slope_key_deg)
    v_ss = float(cruise_speed_m_s(theta, direction, p, rail_v))
    if v_ss <= 0.0:
        raise ValueError(f"the motor cannot move the robot where the wire's slope is {slope_key_deg:.1f} deg")
    duty_ss, _, p_ss = (float(x) for x in steady_state(theta, direction, p, rail_v))
    window_s = STARTUP_WINDOW_S
    while True:
        tr = simulate_move(v_ss * window_s, theta, direction, p, rail_v)
        tail = tr.t_s > tr.t_s[-1] - 0.25 * window_s  # the last quarter of the window
        if np.all(np.abs(tr.speed_m_s[tail] - v_ss) <= 1e-3 * v_ss):
            break
        window_s *= 2.0
        if window_s > 120.0:
            raise ValueError(f"the speed loop does not settle at {v_ss * 60:.3g} m/min within 2 min "
                             f"(slope {slope_key_deg} deg): check the PID gains (integral action is needed)")
    dt = np.diff(tr.t_s)
    duty_time = np.concatenate([[0.0], np.cumsum(tr.duty[:-1] * dt)])
    win = float(tr.position_m[-1])
    return _Startup(tr.position_m, tr.t_s, tr.energy_j, duty_time, win, float(tr.t_s[-1]) - win / v_ss,
                    float(tr.energy_j[-1]) - p_ss * win / v_ss, float(duty_time[-1]) - duty_ss * win / v_ss)


def move_profile(x0_m: float, x1_m: float, geometry, p: MotorParams, rail_v: float | None = None) -> MoveSummary:
    """Duration and rail energy of the move from ``x0_m`` to ``x1_m`` (arc length from A).

    Steady state over cells of at most ``CELL_M`` (slope at each cell's middle, from
    ``geometry.slope_at``):  T = sum(dl / v_c),  E = sum(P_c dl / v_c), plus the start-up
    transient at the starting slope: a cached simulation from rest over a settling window
    W gives extra time t(W) - W / v_ss and extra energy E(W) - P_ss W / v_ss. A move shorter
    than W is read off that simulation directly (t, E at its distance).

    Parameters
    ----------
    x0_m, x1_m : float
        Where the move starts and ends [m].
    geometry : raccoonsim.hardware.wire.WireGeometry
        The wire (anything with ``slope_at(s)``).
    p : MotorParams
        The drive.
    rail_v : float, optional
        The H-bridge's supply [V] (default ``p.rail_v``).

    Returns
    -------
    MoveSummary
        Duration [s], rail energy [J], mean rail power E / T [W], mean duty, distance [m].
    """
    v_rail = rail_voltage_v(p, rail_v)
    dist = abs(float(x1_m) - float(x0_m))
    if dist < 1e-12:
        return MoveSummary(0.0, 0.0, 0.0, 0.0, 0.0)
    d = 1.0 if x1_m > x0_m else -1.0
    theta0 = float(geometry.slope_at(float(x0_m)))
    key = round(math.degrees(theta0) / SLOPE_KEY_DEG) * SLOPE_KEY_DEG
    su = _startup(round(key, 6), d, p, v_rail)
    if dist <= su.window_m:
        dur = float(np.interp(dist, su.position_m, su.t_s))
        e = float(np.interp(dist, su.position_m, su.energy_j))
        dt_duty = float(np.interp(dist, su.position_m, su.duty_time_s))
    else:
        n = max(1, math.ceil(dist / CELL_M - 1e-9))
        dl = dist / n
        s_mid = float(x0_m) + d * dl * (np.arange(n) + 0.5)
        theta = geometry.slope_at(s_mid)
        duty, _, power = steady_state(theta, d, p, v_rail)
        speed = cruise_speed_m_s(theta, d, p, v_rail)
        if np.any(speed <= 0.0):
            bad = float(np.degrees(np.asarray(theta).flat[int(np.argmin(speed))]))
            raise ValueError(f"the motor cannot move the robot where the wire's slope is {bad:.1f} deg")
        t_cell = dl / speed
        dur = float(np.sum(t_cell)) + su.extra_t_s
        e = float(np.sum(power * t_cell)) + su.extra_e_j
        dt_duty = float(np.sum(duty * t_cell)) + su.extra_duty_s
    return MoveSummary(dur, e, e / dur, dt_duty / dur, dist)


def move_rail_power(x0_m: float, x1_m: float, geometry, p: MotorParams) -> tuple[float, float]:
    """A move's duration and mean power at the motor rail, from :func:`move_profile`.

    Parameters
    ----------
    x0_m, x1_m : float
        Where the move starts and ends (arc length from A) [m].
    geometry : raccoonsim.hardware.wire.WireGeometry
        The wire (anything with ``slope_at(s)``).
    p : MotorParams
        The drive.

    Returns
    -------
    tuple of float
        (duration [s], mean rail power P = E / T [W]); (0, 0) for no move.
    """
    ms = move_profile(x0_m, x1_m, geometry, p)
    return float(ms.duration_s), float(ms.mean_power_w)


def move_rail_cost(x0_m: float, x1_m: float, geometry, p: MotorParams) -> tuple[float, float]:
    """A move's duration and energy at the motor rail, E = P T with P and T of :func:`move_rail_power`.

    This is the motor term of ``raccoonsim compare``'s net energy, hence what the oracle and
    shade_map plan a move with.

    Parameters
    ----------
    x0_m, x1_m : float
        Where the move starts and ends (arc length from A) [m].
    geometry : raccoonsim.hardware.wire.WireGeometry
        The wire (anything with ``slope_at(s)``).
    p : MotorParams
        The drive.

    Returns
    -------
    tuple of float
        (duration [s], rail energy [J]).
    """
    dur, w = move_rail_power(x0_m, x1_m, geometry, p)
    return dur, w * dur
