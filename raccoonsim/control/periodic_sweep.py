"""``periodic_sweep``: a policy beyond the paper.

Wakes, measures P0; at night (P0 <= ``power_threshold_w``) it sleeps and wakes again after
``check_period_s``. In the light it sweeps: one move to the nearer end of the wire, then
steps of at most ``sweep_step_m`` to the far end, each a move, a wait of ``wait_s`` (the
MPPT) and a reading; it parks at the position of the highest reading it took (P0 included,
the first of equal ones) and stays there ``sweep_period_s`` before waking again. The
readings of a sweep are minutes apart (a 30 m wire takes ~45 min at 1 m/min), so the
best point is the best of readings taken at different times, not the best point now.

"""

from __future__ import annotations

import math

import numpy as np

from ..schema.scenario import Policy as PolicyParams
from .protocol import PolicyBase, PolicyGen, State, Wait


class PeriodicSweep(PolicyBase):
    """Sweep the whole wire every ``sweep_period_s``, park at the best reading; see the module docstring."""

    def __init__(self, params: PolicyParams, length_m: float, start_m: float):
        super().__init__(params, length_m, start_m)
        self.sweeps = 0

    def _reading_at(self, target_m: float):
        """Move to ``target_m``, wait ``wait_s`` and read; returns the reading [W]."""
        yield from self._move(target_m)
        yield Wait(self.p.wait_s)
        p = yield from self._measure()
        return p

    def sweep(self, p0_w: float):
        """Read along the whole wire from its nearer end every ``sweep_step_m`` and park at the best reading."""
        self.state = State.SWEEP
        self.sweeps += 1
        L = self.length_m
        readings = [(self.position_m, p0_w)]
        self._record("sweep_start", p0_w)
        near = 0.0 if self.position_m <= L / 2.0 else L
        far = L - near
        if abs(self.position_m - near) > 1e-9:
            readings.append((near, (yield from self._reading_at(near))))
        n = max(1, math.ceil(L / self.p.sweep_step_m - 1e-9))
        for target in np.linspace(near, far, n + 1)[1:]:
            p = yield from self._reading_at(float(target))
            readings.append((self.position_m, p))
            self._record("sweep_reading", p)
        x_best, g_best = max(readings, key=lambda r: r[1])  # max keeps the first of equal readings
        self.g_best_w, self.x_best_m = g_best, x_best
        self.state = State.RETURN
        if abs(self.position_m - x_best) > 1e-9:
            yield from self._move(x_best)
        self._record("parked", math.nan)
        self.state = State.HOLD

    def run(self) -> PolicyGen:
        """Sleep while the reading is at or below ``power_threshold_w``; else sweep, then park ``sweep_period_s``."""
        while True:
            p0 = yield from self._measure()
            if p0 <= self.p.power_threshold_w:
                self.state = State.SLEEP
                self._record("sleep", p0)
                yield Wait(self.p.check_period_s)
                continue
            yield from self.sweep(p0)
            yield Wait(self.p.sweep_period_s)
