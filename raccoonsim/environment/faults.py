"""Faults injected into the simulated robot (scenario section ``faults``): when each is active.

The kinds (schema in :mod:`raccoonsim.schema.faults`, docs in ``docs/faults.md``):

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
    """A fault's time window [t0_s, t1_s) [s after the run's start]."""

    t0_s: float
    t1_s: float

    def contains(self, t_s: float) -> bool:
        """Whether ``t_s`` [s] is in the window (within ``EPS_S`` of its edges, as the engine's timeouts land)."""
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
        """The windows of the scenario's ``faults`` entries."""
        out = cls(end_s=sc.simulation.duration_days * DAY_S)
        for fault in sc.faults:
            t0 = fault.start_day * DAY_S
            window = Window(t0, t0 + fault.duration_h * 3600.0) if hasattr(fault, "duration_h") else None
            if window is not None:
                out.windows.append((fault.kind, window))
            if fault.kind == "sensor_dropout":
                out.dropouts.append((window, fault.mode))
            elif fault.kind == "motor_stall":
                out.stalls.append(window)
            elif fault.kind == "overcast":
                out.overcast.append((window, fault.clear_sky_index))
            elif fault.kind == "wire_perturbation":
                out.gusts.append((window, fault.gust_period_s, fault.gust_s))
            elif fault.kind == "battery_fade":
                out.fades.append((t0, fault.fraction))
            elif fault.kind == "brownout":
                out.resets.append(t0)
        return out

    def __bool__(self) -> bool:
        return bool(self.dropouts or self.stalls or self.overcast or self.gusts or self.fades or self.resets)

    # -- sensor --
    def sensor_fault(self, t_s: float) -> str | None:
        """``"none"`` or ``"stuck"`` if the sensor has failed at ``t_s``, else None."""
        for window, mode in self.dropouts:
            if window.contains(t_s):
                return mode
        return None

    # -- motor --
    def stalled(self, t_s: float) -> bool:
        """Whether the motor is stalled at ``t_s``."""
        return any(window.contains(t_s) for window in self.stalls)

    def next_stall(self, t_s: float) -> float:
        """Start of the next stall window after ``t_s`` (inf if none)."""
        return min((window.t0_s for window in self.stalls if window.t0_s > t_s + EPS_S), default=math.inf)

    # -- gusts --
    def gust_end(self, t_s: float) -> float | None:
        """The end of the gust blowing at ``t_s``, or None.

        Gust k of a window starts at t0 + k period and lasts ``gust_s`` (cut at the window's end).
        """
        for window, period, length in self.gusts:
            if window.contains(t_s):
                k = math.floor((t_s - window.t0_s + EPS_S) / period)
                gust_start = window.t0_s + k * period
                gust_stop = min(gust_start + length, window.t1_s)
                if gust_start - EPS_S <= t_s < gust_stop - EPS_S:
                    return gust_stop
        return None

    def next_gust(self, t_s: float) -> float:
        """Start of the next gust after ``t_s`` (inf if none)."""
        best = math.inf
        for window, period, _ in self.gusts:
            if t_s < window.t0_s - EPS_S:
                best = min(best, window.t0_s)
            elif t_s < window.t1_s:
                gust_start = window.t0_s + (math.floor((t_s - window.t0_s + EPS_S) / period) + 1) * period
                if gust_start < window.t1_s:
                    best = min(best, gust_start)
        return best

    # -- battery --
    def capacity_factor(self, t_s: float) -> float:
        """Fraction of the new capacity left at ``t_s`` after the fades (linear to the run's end):
        the product over fades of 1 - fraction * clip((t - t0) / (t_end - t0), 0, 1)."""
        factor = 1.0
        for t0, fraction in self.fades:
            span = max(self.end_s - t0, 1e-9)
            factor *= 1.0 - fraction * min(max((t_s - t0) / span, 0.0), 1.0)
        return factor

    # -- sky --
    def overcast_index(self, t_s):
        """Forced clear-sky index at times ``t_s`` (an array; NaN where none is forced)."""
        t = np.asarray(t_s, dtype=float)
        out = np.full(t.shape, np.nan)
        for window, index in self.overcast:
            out = np.where((t >= window.t0_s) & (t < window.t1_s), index, out)
        return out
