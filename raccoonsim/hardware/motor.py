"""The drive on the wire: a DC gearmotor, a self-locking worm gear and a PID speed loop.

The paper's drive (RaccoonBot, section "Mechanical Features" and "Experimental Results"):
support pulleys carry the weight, so the central worm-gear drive sees only forces along the
wire, and friction acts mostly in the pulleys; the 28:1 worm gear (one worm, two crowns) is
non-reversible (self-locking): the robot holds its place on a slope with the motor off, and
gravity never drives the motor, so descending "closely resembles the mobility test" (level
travel). The speed is held at 1 m/min by a PID loop on the motor's duty cycle, up and down a
slope, and 1 m/min is "less than 50 % of its maximum available speed"; the robot climbs a 40°
slope. The H-bridge runs from the 12 V boost rail.

Load. For a move of direction d (+1 toward B, -1 toward A) where the wire's slope is theta
(positive rising toward B), the force the drive supplies along the wire is

    F = mu m g cos(theta) + max(0, d m g sin(theta))                                   (1)

(pulley friction plus, only when climbing, the weight's component; descending, the
self-locking worm absorbs gravity's pull and the motor overcomes friction only; worm-drive
self-locking: Shigley's *Mechanical Engineering Design*, 10th ed., ch. 13, a worm with lead
angle below the friction angle cannot be back-driven). Through the wheels (radius r) and the
worm (ratio N, forward efficiency eta), the motor shaft sees

    tau_L = F r / (N eta),       omega = v N / r.                                       (2)

Motor (permanent-magnet DC, Hughes & Drury, *Electric Motors and Drives*, 4th ed., ch. 3;
SI units so the torque constant equals the back-EMF constant, kt = ke, referred to the shaft
that drives the worm, i.e. a gearmotor's output):

    tau_0 = kt I0                       (no-load friction torque, from the no-load current I0)
    I     = (tau_L + tau_0) / kt        (steady state)
    V_m   = I R + ke omega,   duty = V_m / V_rail   (clamped to [0, 1])
    P     = V_rail * duty * I = V_m I                                                   (3)

P is the electrical power drawn from the motor rail by an ideal H-bridge (lossless switches,
PWM fast against the winding's L / R so the current is its average; the bridge draws the
motor current only during the on-time). Winding inductance is neglected in the dynamics too:
the electrical time constant L / R (well under 1 ms for a small gearmotor) is far below the
mechanical one. Current that would flow back (I < 0 while braking) is not recovered: the
boost converter cannot take it back, so the rail power is clipped at zero.

The dynamics of the speed loop and the moves the power bus draws: :mod:`raccoonsim.hardware.speed_loop`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..schema.scenario import Robot

G_M_S2 = 9.80665


@dataclass(frozen=True)
class MotorParams:
    """Drive parameters (SI units; PID gains in the paper's m/min). Hashable, for caching."""

    mass_kg: float
    speed_m_s: float
    friction_coefficient: float
    gear_ratio: float
    gear_efficiency: float
    wheel_radius_m: float
    kt_n_m_a: float
    resistance_ohm: float
    no_load_current_a: float
    inertia_kg_m2: float
    pid_kp: float
    pid_ki: float
    pid_kd: float
    pid_period_s: float
    rail_v: float = 12.0

    @classmethod
    def from_scenario(cls, r: Robot, *, rail_v: float = 12.0) -> MotorParams:
        """From the scenario's robot; ``rail_v`` is the H-bridge supply (``converters.boost_output_v``)."""
        return cls(r.mass_kg, r.speed_m_s, r.friction_coefficient, r.gear_ratio, r.gear_efficiency,
                   r.wheel_radius_m, r.motor_torque_constant_n_m_a, r.motor_resistance_ohm,
                   r.motor_no_load_current_a, r.motor_inertia_kg_m2, r.pid_kp, r.pid_ki, r.pid_kd,
                   r.pid_period_s, float(rail_v))

    @property
    def equivalent_inertia_kg_m2(self) -> float:
        """J_eq = J_motor + m r^2 / (N^2 eta), eq. (4)."""
        return self.inertia_kg_m2 + self.mass_kg * self.wheel_radius_m ** 2 / (
            self.gear_ratio ** 2 * self.gear_efficiency)

    @property
    def mechanical_time_constant_s(self) -> float:
        """tau_m = J_eq R / (kt ke)."""
        return self.equivalent_inertia_kg_m2 * self.resistance_ohm / self.kt_n_m_a ** 2


def rail_voltage_v(p: MotorParams, rail_v: float | None) -> float:
    return p.rail_v if rail_v is None else float(rail_v)


# ---- steady state -------------------------------------------------------------------------
def drive_force_n(slope_rad, direction, p: MotorParams):
    """Force along the wire, eq. (1); ``direction`` +1 toward B, -1 toward A (arrays broadcast)."""
    w = p.mass_kg * G_M_S2
    th = np.asarray(slope_rad, dtype=float)
    d = np.sign(np.asarray(direction, dtype=float))
    return p.friction_coefficient * w * np.cos(th) + np.maximum(0.0, d * w * np.sin(th))


def motor_torque_n_m(slope_rad, direction, p: MotorParams):
    """Load torque at the motor shaft, tau_L = F r / (N eta), eq. (2)."""
    return drive_force_n(slope_rad, direction, p) * p.wheel_radius_m / (p.gear_ratio * p.gear_efficiency)


def motor_shaft_speed_rad_s(p: MotorParams, speed_m_s=None):
    """omega = v N / r at ``speed_m_s`` (default: the cruise speed)."""
    v = p.speed_m_s if speed_m_s is None else np.asarray(speed_m_s, dtype=float)
    return v * p.gear_ratio / p.wheel_radius_m


def motor_current_a(slope_rad, direction, p: MotorParams):
    """Steady current I = (tau_L + tau_0) / kt = tau_L / kt + I0 (independent of speed)."""
    return motor_torque_n_m(slope_rad, direction, p) / p.kt_n_m_a + p.no_load_current_a


def max_speed_m_s(slope_rad, direction, p: MotorParams, rail_v: float | None = None):
    """Steady speed at duty 1: omega = (V_rail - I R) / ke, v = omega r / N (0 if stalled)."""
    i = motor_current_a(slope_rad, direction, p)
    omega = np.maximum(0.0, (rail_voltage_v(p, rail_v) - i * p.resistance_ohm) / p.kt_n_m_a)
    return omega * p.wheel_radius_m / p.gear_ratio


def cruise_speed_m_s(slope_rad, direction, p: MotorParams, rail_v: float | None = None):
    """The speed the loop holds: the set speed, or the duty-1 speed where that is lower."""
    return np.minimum(p.speed_m_s, max_speed_m_s(slope_rad, direction, p, rail_v))


def steady_state(slope_rad, direction, p: MotorParams, rail_v: float | None = None):
    """The drive at cruise, eq. (3): I = tau_L / kt + I0, V_m = I R + ke omega, duty = V_m / V_rail.

    Where the set speed needs more than the full rail, the state at duty 1 (the robot at
    :func:`max_speed_m_s`).

    Parameters
    ----------
    slope_rad : float or array
        The wire's slope, rising toward B [rad].
    direction : float or array
        +1 toward B, -1 toward A (arrays broadcast).
    p : MotorParams
        The drive.
    rail_v : float, optional
        The H-bridge's supply [V] (default ``p.rail_v``).

    Returns
    -------
    tuple
        (duty [-], current [A], rail power V_rail duty I [W]).
    """
    v_rail = rail_voltage_v(p, rail_v)
    i = motor_current_a(slope_rad, direction, p)
    omega = motor_shaft_speed_rad_s(p, cruise_speed_m_s(slope_rad, direction, p, rail_v))
    v_m = i * p.resistance_ohm + p.kt_n_m_a * omega
    duty = np.clip(v_m / v_rail, 0.0, 1.0)
    return duty, i, v_rail * duty * i


def motor_electrical_power_w(slope_rad, direction, p: MotorParams, rail_v: float | None = None):
    """Rail power at cruise, V_m I (the third item of :func:`steady_state`)."""
    return steady_state(slope_rad, direction, p, rail_v)[2]


def energy_per_m_j(slope_rad, direction, p: MotorParams, rail_v: float | None = None):
    """Steady rail energy per metre travelled, P / v [J/m]."""
    return steady_state(slope_rad, direction, p, rail_v)[2] / cruise_speed_m_s(slope_rad, direction, p, rail_v)


def move_duration_s(distance_m, p: MotorParams):
    """|distance| / the set speed [s]: the cruise time, without the start-up transient or a
    slope-limited speed (:func:`move_profile` has both)."""
    return np.abs(np.asarray(distance_m, dtype=float)) / p.speed_m_s
