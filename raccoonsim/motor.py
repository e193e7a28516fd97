"""The drive on the wire: force, mechanical and electrical power of a move.

The paper's drive (section "Mechanical Features"): support pulleys carry the weight, so the
central worm-gear drive sees only forces along the wire; friction acts mostly in the
pulleys; the 28:1 worm gear is non-reversible (self-locking), so the robot holds its place
on a slope with the motor off, and descending does not let gravity drive the motor: the
paper's descent duty cycle resembles the flat mobility test. Speed is held at 1 m/min by a
PID loop, up and down.

Force along the wire for a move of direction sign d (+1 toward B) on a wire of slope theta
(rising from A to B):

    F = mu * m * g * cos(theta) + max(0, d * m * g * sin(theta))

(climbing lifts the weight; descending, the self-locking worm absorbs gravity's pull, so the
motor only overcomes friction; textbook worm-drive behaviour, e.g. Shigley's *Mechanical
Engineering Design*, ch. 13).

    P_mech = F * v,   P_shaft = P_mech / eta_gear,   P_elec = P_shaft / eta_motor + P_no_load

at the motor rail (the boost converter's output); holding still costs nothing. The gear
ratio and wheel radius fix the motor's shaft speed and torque:
    omega_motor = v / r_wheel * N,   tau_motor = F * r_wheel / (N * eta_gear).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scenario import Robot

G_M_S2 = 9.80665


@dataclass(frozen=True)
class MotorParams:
    mass_kg: float
    speed_m_s: float
    friction_coefficient: float
    gear_ratio: float
    gear_efficiency: float
    wheel_radius_m: float
    motor_efficiency: float
    motor_no_load_w: float
    slope_rad: float

    @classmethod
    def from_scenario(cls, r: Robot, slope_rad: float) -> "MotorParams":
        return cls(r.mass_kg, r.speed_m_s, r.friction_coefficient, r.gear_ratio, r.gear_efficiency,
                   r.wheel_radius_m, r.motor_efficiency, r.motor_no_load_w, slope_rad)


def drive_force_n(direction, p: MotorParams):
    """Force the drive must supply along the wire; ``direction`` +1 toward B, -1 toward A."""
    w = p.mass_kg * G_M_S2
    d = np.sign(np.asarray(direction, dtype=float))
    return p.friction_coefficient * w * np.cos(p.slope_rad) + np.maximum(0.0, d * w * np.sin(p.slope_rad))


def motor_electrical_power_w(direction, p: MotorParams):
    """Electrical power at the motor rail while moving at cruise speed."""
    f = drive_force_n(direction, p)
    return f * p.speed_m_s / (p.gear_efficiency * p.motor_efficiency) + p.motor_no_load_w


def motor_shaft_speed_rad_s(p: MotorParams) -> float:
    return p.speed_m_s / p.wheel_radius_m * p.gear_ratio


def motor_torque_n_m(direction, p: MotorParams):
    return drive_force_n(direction, p) * p.wheel_radius_m / (p.gear_ratio * p.gear_efficiency)


def move_duration_s(distance_m, p: MotorParams):
    return np.abs(np.asarray(distance_m, dtype=float)) / p.speed_m_s
