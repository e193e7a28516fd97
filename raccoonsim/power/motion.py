"""The robot's motion on the wire, as the power bus integrates it.

A move runs at the cruise speed the speed PID holds; its duration, mean power at the motor
rail and mean H-bridge duty come from :func:`raccoonsim.hardware.speed_loop.move_profile` over the
wire's slopes (start-up included). The bus draws the move's mean power throughout it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..hardware import motor as mot
from ..hardware import speed_loop
from ..hardware.wire import WireGeometry


@dataclass
class Motion:
    """A move in progress: from ``x0_m`` at ``t0_s`` to ``x1_m`` at ``t1_s``."""

    t0_s: float
    x0_m: float
    velocity_m_s: float  # signed
    t1_s: float
    motor_w: float  # mean power at the motor rail [W]
    x1_m: float  # the target, returned exactly on arrival (no round-off past the wire's end)
    duty: float = 0.0  # mean H-bridge duty cycle over the move

    @classmethod
    def start(cls, t_s: float, x0_m: float, x1_m: float, profile: speed_loop.MoveSummary) -> Motion:
        """The move from ``x0_m`` to ``x1_m`` starting at ``t_s`` with the motor's ``profile``."""
        dur = float(profile.duration_s)
        return cls(t_s, x0_m, math.copysign(abs(x1_m - x0_m) / dur, x1_m - x0_m), t_s + dur,
                   float(profile.mean_power_w), float(x1_m), float(profile.mean_duty))

    def position_at(self, t_s: float) -> float:
        """Where the robot is at ``t_s`` [m] (held at the start before it, at the target after it)."""
        if t_s >= self.t1_s:
            return self.x1_m
        return self.x0_m + self.velocity_m_s * (max(t_s, self.t0_s) - self.t0_s)


class MoveProfiles:
    """:func:`raccoonsim.hardware.speed_loop.move_profile`, memoised: a search revisits the same points.

    On a straight wire (no curvature: the slope is the same number everywhere) a move's profile
    depends only on its length and direction (``move_profile`` reads the wire only through its
    slope), so moves are keyed by those; on a sagging wire by their end points.
    """

    MAX_ENTRIES = 65536

    def __init__(self, wire: WireGeometry):
        self.wire = wire
        self.straight = wire.curvature_1_m == 0.0
        self._profiles: dict[tuple, speed_loop.MoveSummary] = {}

    def profile(self, x0_m: float, x1_m: float, motor: mot.MotorParams) -> speed_loop.MoveSummary:
        key = (abs(x1_m - x0_m), x1_m > x0_m, id(motor)) if self.straight else (x0_m, x1_m, id(motor))
        ms = self._profiles.get(key)
        if ms is None:
            if len(self._profiles) > self.MAX_ENTRIES:
                self._profiles.clear()
            ms = self._profiles[key] = speed_loop.move_profile(x0_m, x1_m, self.wire, motor)
        return ms
