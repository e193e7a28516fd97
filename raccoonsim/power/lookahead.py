"""The look-ahead integrator: the rest of the day's rows at once while the robot holds still.

From a row boundary to the day's last row but one, the requested battery powers do not depend
on the battery: the light where the robot sits, the tracker, the shunt, the charger and a
constant logic load. :func:`raccoonsim.hardware.stretch.run_stretch` solves the rows together
(vectorised) and stops before the first one where a limit binds or a discharge fails (and,
while browned out, before the row that would restart the robot); those rows are left to the
step-by-step path, so results equal row-by-row stepping to round-off. The rows are held and
committed as the clock passes them (:meth:`LookAhead.advance`); a move starting earlier drops
the rest (:meth:`LookAhead.stop`). The day's last row is never taken ahead, so a day is closed
by the step-by-step path.
"""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from ..hardware.stretch import probe, run_stretch
from .stepwise import EPS_S



@dataclass
class _Rows:
    """Grid rows [k0, k0 + n) integrated ahead of the clock."""

    k0: int
    n: int
    done: int  # rows already committed
    res: object  # the StretchResult
    available: np.ndarray
    panel: np.ndarray
    shunt: np.ndarray
    logic_w: float


class LookAhead:
    """Rows integrated ahead of the clock while the robot holds still, not yet committed."""

    #: fewest rows worth a stretch
    MIN_ROWS = 8

    def __init__(self, bus):
        """``bus``: the :class:`raccoonsim.power.bus.PowerBus` whose state this integrates."""
        self.bus = bus
        self._rows: _Rows | None = None
        self.rows_integrated = 0  # grid rows integrated by stretches (for the benchmarks)

    @property
    def active(self) -> bool:
        """Rows are held ahead of the clock."""
        return self._rows is not None

    def start(self) -> bool:
        """Integrate the rest of the day's rows ahead, if a stretch can take them; True if it did."""
        b = self.bus
        step = b.step_s
        t0 = b.t_s
        k0 = int((t0 + EPS_S) // step)
        if abs(t0 - k0 * step) > EPS_S:
            return False  # mid-row: the scalar path finishes the row first
        spd = b.recorder.steps_per_day
        day_last = (k0 // spd + 1) * spd - 1
        k_end = min(day_last, b.n_total - 1)
        n = k_end - k0
        if n < self.MIN_ROWS:
            return False
        day = b.recorder.day_field_at(k0)
        row0 = k0 - day.day * spd
        j, w = b.wire_field.weights(b.position_m)
        pv = day.pv_mpp_w
        logic_w = b.logic_w + b.payload_w if b.alive else 0.0
        draw = b.loads.draw_w(logic_w, 0.0)
        floor = b.buck.min_input_v if b.alive else 0.0
        # the first row alone first (one scalar step): a stretch not smooth from its start
        # (a pack at SOC 0, a CC/CV phase) is not worth the day's arrays
        charge0 = b.chain(float(b.wire_field.rows_at(pv, row0, j, w)))[3]
        power0 = charge0 - draw
        r0 = b.stepwise.step(b.bstate, power0, step, b.battery_params, floor)
        if probe(b.bstate, power0, step, b.battery_params, floor, r0):
            b.smooth = False  # a limit binds right away: step by step until it no longer does
            return False
        rows = np.arange(row0, row0 + n)
        available = b.wire_field.rows_at(pv, rows, j, w)
        panel, v_panel, shunt, charge = b.chain(available)
        res = run_stretch(b.bstate, charge - draw, step, b.battery_params, v_floor=floor)
        keep = res.k_stop
        if not b.alive and keep > 0:
            up = np.flatnonzero(res.soc[:keep] >= b.battery_params.restart_soc)
            if up.size:
                keep = int(up[0])  # the restarting row is the scalar path's
        if keep == 0:
            b.smooth = False  # a limit binds right away: step by step until it no longer does
            return False
        self._rows = _Rows(k0, keep, 0, res, available, panel, shunt, logic_w)
        return True

    def advance(self, t_s: float) -> None:
        """Commit the rows ahead that end by ``t_s``: ledger, extremes, rows, state."""
        a = self._rows
        b = self.bus
        step = b.step_s
        upto = min(a.n, int((t_s + EPS_S) // step) - a.k0)
        if upto <= a.done:
            return
        sl = slice(a.done, upto)
        res = a.res
        n = upto - a.done
        b.ledger.book(float(a.available[sl].sum()) * step, float(a.panel[sl].sum()) * step,
                      float(a.shunt[sl].sum()) * step, float(b.chain.charger_loss_w(a.panel[sl], a.shunt[sl]).sum()) * step,
                      a.logic_w * step * n, b.payload_w * step * n if a.logic_w > 0 else 0.0, 0.0,
                      b.loads.converter_loss_w(a.logic_w, 0.0) * step * n, float(res.loss_j[sl].sum()))
        if not b.alive:
            b.brownout_s += step * n
        v_low = np.minimum(res.voltage_v[sl], res.voltage_end_v[sl])
        b.min_soc = min(b.min_soc, float(res.soc[sl].min()))
        b.min_voltage_v = min(b.min_voltage_v, float(v_low.min()))
        recorder = b.recorder
        # the rows, as the scalar path writes them (its row sums, e = P step, over the step);
        # the first continues the recorder's row in progress (its motor terms: none after a
        # row's close), the others start from fresh sums
        r = recorder.row
        e_motor = np.zeros(n)
        e_duty = np.zeros(n)
        e_motor[0], e_duty[0] = r.e_motor, r.e_duty
        k = np.arange(a.k0 + a.done, a.k0 + upto)
        b.t_s = (a.k0 + upto) * step
        recorder.write_rows(k, k * step, b.position_at(b.t_s), (a.available[sl] * step) / step,
                            (a.panel[sl] * step) / step, np.full(n, (a.logic_w * step) / step), e_motor / step,
                            e_duty / step, (res.power_w[sl] * step) / step, v_low, res.soc[sl], b.state_label,
                            b.alive)
        recorder.row = type(r)()
        b.bstate = res.state if upto == res.k_stop else res.step_result(upto - 1).state
        b.soc = b.bstate.soc
        self.rows_integrated += n
        a.done = upto
        if a.done == a.n:
            self._rows = None

    def stop(self) -> None:
        """Forget the rows ahead not yet committed, and integrate step by step up to the clock."""
        if self._rows is None:
            return
        self._rows = None
        self.bus.stepwise.advance(self.bus.clock_s, ahead=False)  # never ahead here: a move is about to start
