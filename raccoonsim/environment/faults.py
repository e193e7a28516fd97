"""Faults injected into the simulated robot (scenario section ``faults``): when each is active.

The kinds (schema in :mod:`raccoonsim.scenario`, docs in ``docs/faults.md``):

- ``sensor_dropout``: the INA219 returns no reading (or a stuck register the firmware rejects)
  between ``start`` and ``start + duration``; the policy retries (``policy.retry_wait_s``,
  ``policy.max_retries``) and never takes a failed reading as a power.
- ``motor_stall``: no move can start in the window; a move in progress stops where it is.
- ``overcast``: the sky's global clear-sky index is forced to ``clear_sky_index`` (all of it
  diffuse) in the window.
- ``wire_perturbation``: gusts of ``gust_s`` every ``gust_period_s`` in the window; the robot
  holds still during a gust (a move pauses and resumes after it).
- ``battery_fade``: the capacity falls linearly from ``start`` to the run's end by
  ``fraction`` (applied at each day's end; the charge the lost capacity held is a loss).
- ``brownout``: the logic rail resets at ``start``: the policy restarts from its initial
  conditions, as the firmware would; a move in progress stops.

Times here are seconds since the run's start, as in the engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..schema.scenario import Scenario

DAY_S = 86400.0
EPS_S = 1e-6  # [s] a time this close to a window's start is in it (the engine's timeouts add round-off)


@dataclass(frozen=True)
class Window:
    t0_s: float
    t1_s: float

    def contains(self, t_s: float) -> bool:
        return self.t0_s - EPS_S <= t_s < self.t1_s - EPS_S


@dataclass
class FaultSchedule:
    """The scenario's faults as time windows."""

    dropouts: list[tuple[Window, str]] = field(default_factory=list)
    stalls: list[Window] = field(default_factory=list)
    overcast: list[tuple[Window, float]] = field(default_factory=list)
    gusts: list[tuple[Window, float, float]] = field(default_factory=list)  # window, period, length
    fades: list[tuple[float, float]] = field(default_factory=list)  # (start, fraction)
    resets: list[float] = field(default_factory=list)
    windows: list[tuple[str, Window]] = field(default_factory=list)  # every windowed fault, by kind
    end_s: float = math.inf

    @classmethod
    def from_scenario(cls, sc: Scenario) -> FaultSchedule:
        out = cls(end_s=sc.simulation.duration_days * DAY_S)
        for f in sc.faults:
            t0 = f.start_day * DAY_S
            w = Window(t0, t0 + f.duration_h * 3600.0) if hasattr(f, "duration_h") else None
            if w is not None:
                out.windows.append((f.kind, w))
            if f.kind == "sensor_dropout":
                out.dropouts.append((w, f.mode))
            elif f.kind == "motor_stall":
                out.stalls.append(w)
            elif f.kind == "overcast":
                out.overcast.append((w, f.clear_sky_index))
            elif f.kind == "wire_perturbation":
                out.gusts.append((w, f.gust_period_s, f.gust_s))
            elif f.kind == "battery_fade":
                out.fades.append((t0, f.fraction))
            elif f.kind == "brownout":
                out.resets.append(t0)
        return out

    def __bool__(self) -> bool:
        return bool(self.dropouts or self.stalls or self.overcast or self.gusts or self.fades or self.resets)

    # -- sensor --
    def sensor_fault(self, t_s: float) -> str | None:
        """``"none"`` or ``"stuck"`` if the sensor has failed at ``t_s``, else None."""
        for w, mode in self.dropouts:
            if w.contains(t_s):
                return mode
        return None

    # -- motor --
    def stalled(self, t_s: float) -> bool:
        return any(w.contains(t_s) for w in self.stalls)

    def next_stall(self, t_s: float) -> float:
        """Start of the next stall window after ``t_s`` (inf if none)."""
        return min((w.t0_s for w in self.stalls if w.t0_s > t_s + EPS_S), default=math.inf)

    # -- gusts --
    def gust_end(self, t_s: float) -> float | None:
        """The end of the gust blowing at ``t_s``, or None."""
        for w, period, length in self.gusts:
            if w.contains(t_s):
                k = math.floor((t_s - w.t0_s + EPS_S) / period)
                g0 = w.t0_s + k * period
                g1 = min(g0 + length, w.t1_s)
                if g0 - EPS_S <= t_s < g1 - EPS_S:
                    return g1
        return None

    def next_gust(self, t_s: float) -> float:
        """Start of the next gust after ``t_s`` (inf if none)."""
        best = math.inf
        for w, period, _ in self.gusts:
            if t_s < w.t0_s - EPS_S:
                best = min(best, w.t0_s)
            elif t_s < w.t1_s:
                g = w.t0_s + (math.floor((t_s - w.t0_s + EPS_S) / period) + 1) * period
                if g < w.t1_s:
                    best = min(best, g)
        return best

    # -- battery --
    def capacity_factor(self, t_s: float) -> float:
        """Fraction of the new capacity left at ``t_s`` after the fades (linear to the run's end)."""
        f = 1.0
        for t0, frac in self.fades:
            span = max(self.end_s - t0, 1e-9)
            f *= 1.0 - frac * min(max((t_s - t0) / span, 0.0), 1.0)
        return f

    # -- sky --
    def overcast_index(self, t_s):
        """Forced clear-sky index at times ``t_s`` (an array; NaN where none is forced)."""
        t = np.asarray(t_s, dtype=float)
        out = np.full(t.shape, np.nan)
        for w, k in self.overcast:
            out = np.where((t >= w.t0_s) & (t < w.t1_s), k, out)
        return out
