"""The power bus: energy flows between decisions, integrated lazily on the environment grid.

No SimPy here (the engine owns time and calls :meth:`PowerBus.advance`). ``advance(t)`` walks
the grid intervals up to ``t``, splitting an interval where a move ends. Per piece: available
MPP power where the robot is (the day's field, interpolated in position), MPPT tracking and
charger efficiency, loads through their converters, and one battery step (a Python step per
grid interval, never per second). A charge the pack refuses (CC/CV/full) curtails the harvest;
a discharge it cannot meet (v_min, SOC 0) is a brownout that sheds every load until SOC is back
above ``battery.restart_soc``. Sign convention (see battery.py): positive battery power charges.

Energy accounting (whole run): harvested = consumed + charger loss + converter losses +
battery loss + delta stored. Each term is accumulated on its own in :class:`Ledger`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import pyarrow as pa

from ..hardware import battery as bat
from ..hardware import converters as conv
from ..hardware import motor as mot
from ..hardware import mppt as mppt_mod
from ..hardware import sensors
from ..control.protocol import Decision, State
from ..hardware.stretch import probe, run_path, run_stretch
from ..environment.field import DayField, PowerField
from .columns import TIMESERIES_COLUMNS
from ..schema.scenario import Scenario
from ..hardware.wire import WireGeometry

EPS_S = 1e-6  # [s] event-time round-off; simulated times stay below 3.2e8 s (ulp 6e-8 s)


@dataclass
class Ledger:
    """Energy totals over the run, in joules."""

    available_j: float = 0.0
    harvested_j: float = 0.0
    sensor_loss_j: float = 0.0
    charger_loss_j: float = 0.0
    logic_j: float = 0.0
    motor_j: float = 0.0
    converter_loss_j: float = 0.0
    battery_loss_j: float = 0.0
    curtailed_j: float = 0.0
    payload_j: float = 0.0  # the mission's payload and radio (part of logic_j: the same rail)


@dataclass
class _Motion:
    t0_s: float
    x0_m: float
    velocity_m_s: float  # signed
    t1_s: float
    motor_w: float
    x1_m: float  # the target, returned exactly on arrival (no round-off past the wire's end)
    duty: float = 0.0  # mean H-bridge duty cycle over the move


@dataclass
class _Ahead:
    """Grid rows [k0, k0 + n) integrated ahead of the clock while the robot holds still."""

    k0: int
    n: int
    done: int  # rows already committed
    res: object  # the StretchResult
    available: np.ndarray
    panel: np.ndarray
    shunt: np.ndarray
    logic_out: float


@dataclass
class _Row:
    """Accumulators for the grid interval being integrated."""

    e_pv: float = 0.0
    e_harv: float = 0.0
    e_load: float = 0.0
    e_motor: float = 0.0
    e_duty: float = 0.0
    e_batt: float = 0.0
    v_min: float = math.inf


class PowerBus:
    #: Longest integration piece [s]; None: a whole grid row. The reference path of the tests
    #: (small fixed steps) sets it, to check that the grid-row integration changes nothing.
    max_piece_s: float | None = None
    #: Deferred integration while the pack provably cannot refuse a load (see ``_fast_*``);
    #: False: every interval is integrated when the clock reaches it (the tests' reference).
    deferred: bool = True
    #: [V] headroom kept above the converters' input floors by the deferred integration's bound
    DEFER_MARGIN_V = 0.05
    #: lowest SOC the deferred integration's bound lets the pack reach (the voltage bound
    #: below usually sets a higher one; this keeps the SOC clear of 0, where self-discharge
    #: is clamped and the stretches stop)
    DEFER_MIN_SOC = 0.005

    def __init__(self, sc: Scenario, pfield: PowerField, on_day: Callable[[int, dict, list], None],
                 sensor_rng: np.random.Generator | None = None, wire: WireGeometry | None = None,
                 faults=None):
        self.faults = faults if faults else None  # a raccoonsim.faults.FaultSchedule, or None
        self.field = pfield
        self.on_day = on_day
        self.step_s = sc.simulation.step_s
        self.spd = pfield.steps_per_day
        self.end_s = pfield.end_s
        self.n_total = pfield.total_steps
        self.bp = bat.BatteryParams.from_scenario(sc.battery)
        self.mp = mppt_mod.MpptParams.from_scenario(sc.mppt, sc.panel)
        # the tracker's settled power and the panel's MPP voltage for the last available power
        # asked (pure functions of it: over half the readings repeat the one before, the same
        # row and position or the dark)
        self._tracked_last = (math.nan, 0.0)
        self._vmp_last = (math.nan, 0.0)
        self.sensor = sensors.Ina219.from_scenario(sc.sensor, sensor_rng if sensor_rng is not None
                                                   else np.random.default_rng(0))
        self.boost, self.buck = conv.from_scenario(sc.converters, sc.battery)
        self.logic_w = sc.loads.logic_w
        self.payload_w = 0.0  # the mission's payload or radio now, at the logic rail
        self.wire = wire if wire is not None else WireGeometry.from_wire(sc.wire)
        self.bstate = bat.BatteryState.initial(self.bp, sc.battery.initial_soc)
        self.bstate0 = self.bstate
        self.soc = sc.battery.initial_soc
        self.soc0 = self.soc
        self._draws: dict[tuple[float, float], tuple[float, float]] = {}
        self._moves: dict[tuple, mot.MoveSummary] = {}
        self._straight = self.wire.curvature_1_m == 0.0  # a straight wire: the same slope everywhere
        pos = pfield.positions_m
        self._dx = float(pos[-1] - pos[0]) / (pos.size - 1) if pos.size > 1 else 1.0
        if pos.size < 2 or pos[0] != 0.0 or np.abs(np.diff(pos) - self._dx).max() > 1e-9 * max(self._dx, 1.0):
            raise ValueError("internal: the field's positions must be evenly spaced from 0")
        self._smooth = True  # the last scalar step met no limit: a stretch ahead is worth trying
        self._ahead: _Ahead | None = None  # rows integrated ahead of the clock, not yet committed
        self._clock = 0.0  # the latest time advance() was asked for
        self.stretch_rows = 0  # grid rows integrated by stretches (for the benchmarks)
        self.motor_stops = 0  # moves cut short because the battery fell below the boost's input floor
        self.alive = True
        self.t_s = 0.0
        self.position_m = sc.robot.start_m
        self.motion: _Motion | None = None
        self._fast = False
        self._state_label = State.STARTUP.value
        self.ledger = Ledger()
        self.min_soc = self.soc
        self.min_voltage_v = float(bat.terminal_voltage_v(self.bstate, 0.0, self.bp))
        self.brownouts = 0
        self.boots = 0  # restarts after a brownout; the controller reboots its policy on a change
        self.brownout_s = 0.0
        self.distance_m = 0.0
        self.moving_s = 0.0
        self.events: list[dict[str, Any]] = []
        self.settle_from_w = 0.0
        self.settle_t_s = -math.inf
        self._day: DayField | None = None
        self.first_day: DayField | None = None
        self._cols: dict[str, np.ndarray] = {}
        self._row = _Row()
        # deferred integration (see _fast_enter): what the clock passed, not yet integrated
        self._fast_t0 = 0.0  # integrated up to here
        self._fast_x0 = self.position_m  # position held at _fast_t0 (no move then)
        self._fast_moves: list[_Motion] = []  # moves overlapping [_fast_t0, t_s]
        self._fast_labels: list[tuple[float, str]] = []  # state label changes (time, label)
        self._fast_payloads: list[tuple[float, float]] = []  # payload changes (time, W)
        self._fast_payload0 = 0.0
        self._fast_label0 = self.state_label
        self._fast_e_j = 0.0  # worst-case battery-side energy drawn since _fast_t0 (no sun)
        self._fast_soc_room = 0.0  # SOC the pack may lose before a refused load is possible
        self._fast_q_j = 1.0  # [A s * V] charge-to-energy factor of the bound
        self._fast_sd_per_s = 0.0  # self-discharge [SOC/s] in the bound
        self._fast_p_cap = self._draw_w(self.logic_w, 0.0)  # largest draw the bound allows
        self._fast_retry_s = -math.inf
        self.deferred_rows = 0  # grid rows integrated deferred (for the benchmarks)

    @property
    def state_label(self) -> str:
        return self._state_label

    @state_label.setter
    def state_label(self, label: str) -> None:
        if self._fast and label != self._state_label:
            self._fast_labels.append((self.t_s, label))
        self._state_label = label

    # ---- the day's field and columns ------------------------------------------------
    def _load_day(self, day: int) -> None:
        self._day = self.field.day(day)
        if day == 0:
            self.first_day = self._day  # kept for the overview figure
        n = self._day.n_steps
        dtypes = {pa.float64(): np.float64, pa.string(): object, pa.bool_(): bool}
        self._cols = {name: (np.empty(n, dtype=object) if dtypes[t] is object else np.zeros(n, dtype=dtypes[t]))
                      for name, t in TIMESERIES_COLUMNS}

    def day_field_at(self, t_s: float) -> DayField:
        """The day's field (:class:`raccoonsim.environment.field.DayField`) holding time ``t_s``
        (loaded if the bus has not reached that day yet): what the oracle's World reads."""
        self._row_field(min(int(t_s // self.step_s), self.n_total - 1))
        return self._day

    def _row_field(self, k: int) -> np.ndarray:
        day = k // self.spd
        if self._day is None or self._day.day != day:
            if self._day is not None and (day != self._day.day + 1 or self._cols["state"][-1] is None):
                raise RuntimeError(f"internal: day {day} requested before day {self._day.day} was written")
            self._load_day(day)
        return self._day.pv_mpp_w[k - day * self.spd]

    def _finish_row(self, k: int) -> None:
        day = self._day
        j = k - day.day * self.spd
        r, dt, c = self._row, self.step_s, self._cols
        c["t_s"][j] = k * dt
        c["position_m"][j] = self.position_at(self.t_s)
        c["pv_power_w"][j] = r.e_pv / dt
        c["harvested_power_w"][j] = r.e_harv / dt
        c["load_power_w"][j] = r.e_load / dt
        c["motor_power_w"][j] = r.e_motor / dt
        c["motor_duty"][j] = r.e_duty / dt
        c["battery_power_w"][j] = r.e_batt / dt
        c["battery_voltage_v"][j] = r.v_min  # every row gets at least one piece
        c["soc"][j] = self.soc
        c["state"][j] = self.state_label
        c["alive"][j] = self.alive
        self._row = _Row()
        if j == day.n_steps - 1:
            c["time"] = day.times
            events, self.events = self.events, []
            self.on_day(day.day, c, events)

    # ---- motion -------------------------------------------------------------------------
    def position_at(self, t_s: float) -> float:
        m = self.motion
        if m is None:
            return self.position_m
        if t_s >= m.t1_s:
            return m.x1_m
        return m.x0_m + m.velocity_m_s * (max(t_s, m.t0_s) - m.t0_s)

    def start_motion(self, target_m: float, motor: mot.MotorParams) -> float:
        """Begin a move now; returns its duration (0 if already there or dead).

        The speed PID holds the cruise speed; the move's duration, energy and mean duty come
        from :func:`raccoonsim.motor.move_profile` over the wire's slopes (start-up included),
        and the bus draws the move's mean power at the motor rail throughout it.
        """
        dx = target_m - self.position_m
        if abs(dx) < 1e-12 or not self.alive:
            return 0.0
        self._drop_ahead()
        x0, x1 = self.position_m, float(target_m)
        # a search revisits the same points: the same moves recur. On a straight wire (no
        # curvature: the slope is the same number everywhere) a move's profile depends only on
        # its length and direction (motor.move_profile reads the wire only through its slope)
        key = (abs(x1 - x0), x1 > x0, id(motor)) if self._straight else (x0, x1, id(motor))
        ms = self._moves.get(key)
        if ms is None:
            if len(self._moves) > 65536:
                self._moves.clear()
            ms = self._moves[key] = mot.move_profile(self.position_m, float(target_m), self.wire, motor)
        dur = float(ms.duration_s)
        self.settle_from_w = self.true_panel_w(self.t_s)  # where the tracker is now, settled or not
        self.motion = _Motion(self.t_s, self.position_m, math.copysign(abs(dx) / dur, dx), self.t_s + dur,
                              float(ms.mean_power_w), float(target_m), float(ms.mean_duty))
        if self._fast:
            self._fast_moves.append(self.motion)
        return dur

    def _stop_motion(self, t_s: float) -> None:
        m = self.motion
        if m is None:
            return
        x = self.position_at(t_s)
        if t_s < m.t1_s:  # cut short: the move (also as recorded for a deferred flush) ends here
            m.t1_s, m.x1_m = t_s, x
        self.distance_m += abs(x - m.x0_m)
        self.moving_s += min(t_s, m.t1_s) - m.t0_s
        self.position_m = x
        self.motion = None
        self.settle_t_s = t_s

    def set_payload(self, power_w: float) -> None:
        """The mission's payload or radio draws ``power_w`` at the logic rail from now on."""
        if power_w == self.payload_w:
            return
        if self._fast:
            self._fast_payloads.append((self.t_s, float(power_w)))
        else:
            self._drop_ahead()
        self.payload_w = float(power_w)

    def stop_motion(self, t_s: float) -> float:
        """Stop the move in progress at ``t_s`` where the robot is (a stall, a gust, a reset)."""
        if self.motion is not None:
            self.advance(t_s)
            self._stop_motion(t_s)
        return self.position_m

    def fade_capacity(self, factor: float, t_s: float) -> None:
        """Set the pack's capacity to ``factor`` of its new capacity (a ``battery_fade`` fault),
        keeping the SOC as a fraction: the charge the lost capacity held is a battery loss."""
        q = self.bp.capacity_ah * factor
        st = self.bstate
        if q >= st.capacity_ah - 1e-15:
            return
        if self._fast:
            self._fast_flush()
            self._fast = False
            self._fast_retry_s = -math.inf
        self._drop_ahead()
        faded = dataclasses.replace(st, capacity_ah=q)
        self.ledger.battery_loss_j += bat.stored_energy_j(st, self.bp) - bat.stored_energy_j(faded, self.bp)
        self.bstate = faded
        self.events.append(event_row(t_s, "battery_fade", self))

    def finish_motion(self) -> float:
        m = self.motion
        if m is not None:
            self.advance(m.t1_s)
            self._stop_motion(m.t1_s)
        return self.position_m

    # ---- readings -------------------------------------------------------------------------
    def available_w(self, t_s: float) -> float:
        """Available MPP power at the robot's position at time ``t_s``."""
        k = min(int((t_s + EPS_S) // self.step_s), self.n_total - 1)
        row = self._row_field(k)
        pos = self.field.positions_m
        x = self.position_at(t_s)
        # linear interpolation between the two positions around x (np.interp's clamping),
        # written out: the positions are evenly spaced, and np.interp costs ~3 us a call
        n = pos.size - 1
        u = x / self._dx
        j = int(u)
        if j >= n:
            return float(row[n]) if x >= pos[n] else float(row[n - 1] + (row[n] - row[n - 1]) * (u - (n - 1)))
        if j < 0 or x <= 0.0:
            return float(row[0])
        return float(row[j] + (row[j + 1] - row[j]) * (u - j))

    def tracked_w(self, t_s: float, available_w: float | None = None) -> float:
        """Settled MPPT panel power at the robot's position at time ``t_s``."""
        a = self.available_w(t_s) if available_w is None else available_w
        last = self._tracked_last
        if a == last[0]:
            return last[1]
        w = float(mppt_mod.tracked_power_at_w(a, self.mp))
        self._tracked_last = (a, w)
        return w

    def true_panel_w(self, t_s: float, available_w: float | None = None) -> float:
        """The panel power now, unsettled if the MPPT has not caught up since the last move."""
        return float(mppt_mod.unsettled_power_w(self.settle_from_w, self.tracked_w(t_s, available_w),
                                                t_s - self.settle_t_s, self.mp.settling_s))

    def measure(self, t_s: float) -> float | None:
        """What the policy reads: the INA219's power reading of the (maybe unsettled) panel power.

        The reading is taken at the panel's MPP voltage for the light where the robot is; the
        charger's status pin tells the firmware when a full pack curtails the harvest, so it
        reads the tracker's power, not the curtailed one.
        """
        if self.faults is not None:
            mode = self.faults.sensor_fault(t_s)
            if mode is not None:  # the I2C read fails, or a stuck register without its CNVR flag
                self.events.append(event_row(t_s, "sensor_dropout" if mode == "none" else "sensor_stuck", self))
                return None
        a = self.available_w(t_s)
        p = self.true_panel_w(t_s, a)
        last = self._vmp_last
        if a == last[0]:
            v = last[1]
        else:
            v = float(self.mp.panel_voltage_at(a))
            self._vmp_last = (a, v)
        return float(sensors.read_panel_power(self.sensor, p, v))

    # ---- integration -------------------------------------------------------------------
    def _draw_w(self, logic_out: float, motor_out: float) -> float:
        """Battery-side draw of the loads through their converters (memoised: the inputs repeat)."""
        key = (logic_out, motor_out)
        hit = self._draws.get(key)
        if hit is None:
            draw = conv.drawn_w(logic_out, self.buck, logic_out > 0) + conv.drawn_w(motor_out, self.boost, motor_out > 0)
            loss = (conv.dissipated_w(logic_out, self.buck, logic_out > 0)
                    + conv.dissipated_w(motor_out, self.boost, motor_out > 0))
            if len(self._draws) > 4096:
                self._draws.clear()
            hit = self._draws[key] = (float(draw), float(loss))
        return hit[0]

    def _converter_loss_w(self, logic_out: float, motor_out: float) -> float:
        self._draw_w(logic_out, motor_out)
        return self._draws[(logic_out, motor_out)][1]

    def _battery_step(self, charge_w: float, logic_out: float, motor_out: float, dt: float):
        """One battery step with the loads that can run; returns (result, logic_out, motor_out).

        The motor needs the boost, whose input range ends at ``battery.v_min``; the logic needs
        the buck-boost, down to ``converters.buck_boost_min_input_v``. A piece whose motor load
        would pull the terminal below the boost's floor runs without the motor (the move stops);
        one whose logic load cannot be met is a brownout (no load at all).
        """
        bp = self.bp
        loads = [(logic_out, motor_out)]
        if motor_out > 0:
            loads.append((logic_out, 0.0))
        if logic_out > 0:
            loads.append((0.0, 0.0))
        for lo, mo in loads:
            alive = lo > 0
            draw = self._draw_w(lo, mo)
            floor = max(self.boost.min_input_v if mo > 0 else 0.0, self.buck.min_input_v if alive else 0.0)
            res = bat.step(self.bstate, charge_w - draw, dt, bp, v_floor=floor)
            if res.feasible:
                return res, lo, mo
        raise RuntimeError("internal: a battery step without loads must be feasible")

    # ---- integration -------------------------------------------------------------------
    def _panel_chain(self, available):
        """Panel to battery for the light ``available`` (a float, or an array of rows).

        The tracker's power (:mod:`raccoonsim.mppt`), the panel's voltage there, the INA219
        shunt's I^2 R between panel and charger (:mod:`raccoonsim.sensors`) and what the charger
        delivers toward the battery: (panel_w, panel_v, shunt_w, charge_w).
        """
        mp = self.mp
        scalar = np.ndim(available) == 0
        panel = mppt_mod.tracked_power_at_w(available, mp)
        if scalar:
            panel = float(panel)
            v_panel = float(mp.panel_voltage_at(available)) if panel > 0 else 0.0
        else:
            panel = np.asarray(panel, dtype=float)
            v_panel = np.where(panel > 0, np.asarray(mp.panel_voltage_at(available), dtype=float), 0.0)
        shunt = sensors.shunt_loss_w(panel, v_panel, self.sensor.params)
        return panel, v_panel, shunt, mppt_mod.battery_side_w(panel - shunt, mp.charger_efficiency)

    # ---- rows ahead of the clock ------------------------------------------------------------
    MIN_AHEAD_ROWS = 8

    def _look_ahead(self) -> bool:
        """Integrate the rest of the day's rows at once while the robot holds still (vectorised).

        From a row boundary to the day's last row but one, the requested battery powers do not
        depend on the battery: the light where the robot sits, the tracker, the shunt, the
        charger and a constant logic load. :func:`raccoonsim.stretch.run_stretch` solves the rows
        together and stops before the first one where a limit binds or a discharge fails (and,
        while browned out, before the row that would restart the robot); those rows are left to
        the scalar path, so results equal row-by-row stepping to round-off. The rows are held
        in ``_ahead`` and committed as the clock passes them (:meth:`_commit_ahead`); a move
        starting earlier drops the rest (:meth:`_drop_ahead`). The day's last row is never taken
        ahead, so a day is written out only by the scalar path.
        """
        step = self.step_s
        t0 = self.t_s
        k0 = int((t0 + EPS_S) // step)
        if abs(t0 - k0 * step) > EPS_S:
            return False  # mid-row: the scalar path finishes the row first
        day_last = (k0 // self.spd + 1) * self.spd - 1
        k_end = min(day_last, self.n_total - 1)
        n = k_end - k0
        if n < self.MIN_AHEAD_ROWS:
            return False
        self._row_field(k0)  # loads the day if needed
        day = self._day
        rows = np.arange(k0, k_end) - day.day * self.spd
        pos = self.field.positions_m
        x = self.position_m
        j = int(np.clip(np.searchsorted(pos, x, side="right") - 1, 0, len(pos) - 2))
        w = (x - pos[j]) / (pos[j + 1] - pos[j])
        pv = day.pv_mpp_w
        logic_out = self.logic_w + self.payload_w if self.alive else 0.0
        draw = self._draw_w(logic_out, 0.0)
        floor = self.buck.min_input_v if self.alive else 0.0
        # the first row alone first (one scalar step): a stretch not smooth from its start
        # (a pack at SOC 0, a CC/CV phase) is not worth the day's arrays
        r0 = rows[0]
        charge0 = self._panel_chain(float(pv[r0, j] * (1.0 - w) + pv[r0, j + 1] * w))[3]
        if probe(self.bstate, charge0 - draw, step, self.bp, floor):
            self._smooth = False  # a limit binds right away: step by step until it no longer does
            return False
        available = pv[rows, j] * (1.0 - w) + pv[rows, j + 1] * w
        panel, v_panel, shunt, charge = self._panel_chain(available)
        res = run_stretch(self.bstate, charge - draw, step, self.bp, v_floor=floor)
        keep = res.k_stop
        if not self.alive and keep > 0:
            up = np.flatnonzero(res.soc[:keep] >= self.bp.restart_soc)
            if up.size:
                keep = int(up[0])  # the restarting row is the scalar path's
        if keep == 0:
            self._smooth = False  # a limit binds right away: step by step until it no longer does
            return False
        self._ahead = _Ahead(k0, keep, 0, res, available, panel, shunt, logic_out)
        return True

    def _commit_ahead(self, t_s: float) -> None:
        """Commit the rows ahead that end by ``t_s``: ledger, extremes, columns, state."""
        a = self._ahead
        step = self.step_s
        upto = min(a.n, int((t_s + EPS_S) // step) - a.k0)
        if upto <= a.done:
            return
        sl = slice(a.done, upto)
        res = a.res
        led = self.ledger
        led.available_j += float(a.available[sl].sum()) * step
        led.harvested_j += float(a.panel[sl].sum()) * step
        led.sensor_loss_j += float(a.shunt[sl].sum()) * step
        led.charger_loss_j += float(mppt_mod.charger_loss_w(a.panel[sl] - a.shunt[sl],
                                                            self.mp.charger_efficiency).sum()) * step
        n = upto - a.done
        led.logic_j += a.logic_out * step * n
        if a.logic_out > 0:
            led.payload_j += self.payload_w * step * n
        led.converter_loss_j += self._converter_loss_w(a.logic_out, 0.0) * step * n
        led.battery_loss_j += float(res.loss_j[sl].sum())
        if not self.alive:
            self.brownout_s += step * n
        v_low = np.minimum(res.voltage_v[sl], res.voltage_end_v[sl])
        self.min_soc = min(self.min_soc, float(res.soc[sl].min()))
        self.min_voltage_v = min(self.min_voltage_v, float(v_low.min()))
        for i in range(a.done, upto):  # the rows' columns, as the scalar path writes them
            r = self._row
            r.e_pv = a.available[i] * step
            r.e_harv = a.panel[i] * step
            r.e_load = a.logic_out * step
            r.e_batt = res.power_w[i] * step
            r.v_min = v_low[i - a.done]
            self.soc = float(res.soc[i])
            self.t_s = (a.k0 + i + 1) * step
            self._finish_row(a.k0 + i)
        self.bstate = res.state if upto == res.k_stop else res.step_result(upto - 1).state
        self.soc = self.bstate.soc
        self.stretch_rows += n
        a.done = upto
        if a.done == a.n:
            self._ahead = None

    def _drop_ahead(self) -> None:
        """Forget the rows ahead not yet committed, and integrate step by step up to the clock."""
        if self._ahead is None:
            return
        self._ahead = None
        self._advance_steps(self._clock, ahead=False)  # never ahead here: a move is about to start

    # ---- deferred integration ----------------------------------------------------------------
    # While the pack provably cannot refuse any load (no brownout, no stopped move), nothing the
    # controller sees depends on the battery: the readings come from the light and the tracker,
    # and every move runs to its end. The bus then only records the clock's intervals (moves,
    # state labels) and integrates them together (``_fast_flush``): at each day's end, or as
    # soon as the next interval could break the bound. The bound is then set again from the
    # state just integrated (which counts the sun's charge since the last one); only if the
    # interval does not fit that one either is it integrated by the row-by-row path, which
    # handles a refused load, and the bound is set again from its end.
    #
    # The bound (``_fast_enter``). With no sun, the pack's terminal power is at most the
    # draw P of the loads, and while its terminal voltage stays above V = floor + margin
    # (floor: the higher of the two converters' input floors) its current is below P / V
    # (Q below: the capacity, less the fade a day's throughput could cause).
    # Under a current I <= I_cap = P_cap / V the terminal voltage is at least
    # OCV(SOC) - I_cap R0 + sum_k min(v_k, -R_k I_cap) (an RC voltage relaxes toward -R_k I);
    # the lowest SOC where that is still >= V (and I_cap R_eff <= 0.4 OCV: far from the
    # power maximum) is the floor lo the SOC may fall to. At any SOC s above lo the terminal
    # voltage is at least that bound at s, v_min(s) (>= V), so taking the SOC from s0 down to
    # lo delivers at least E = 3600 Q integral_lo^s0 v_min(s) ds: the bound counts the energy
    # drawn against E (and the self-discharge at v_min(s0), the most a unit of SOC can hold).
    # An interval whose draw exceeds P_cap (a move heavier than any seen) goes to the
    # row-by-row path and P_cap is raised.

    def _fast_try(self) -> bool:
        """Enter deferred integration if it is allowed and the bound leaves room (throttled)."""
        if (not self.deferred or self.max_piece_s is not None or not self.alive or self._ahead is not None
                or self.t_s < self._fast_retry_s):
            return False
        if not self._fast_enter():
            self._fast_retry_s = self.t_s + 600.0  # low pack: the row-by-row path for a while
            return False
        return True

    def _fast_enter(self) -> bool:
        bp, st = self.bp, self.bstate
        v_ok = max(self.boost.min_input_v, self.buck.min_input_v) + self.DEFER_MARGIN_V
        i_cap = self._fast_p_cap / v_ok
        rc_low = 0.0
        r_sum = bp.r0_ohm
        for v_k, r_k in zip(st.v_rc, bp.rc_resistance_ohm):
            if r_k > 0.0:
                rc_low += min(v_k, -r_k * i_cap)
                r_sum += r_k

        def safe(soc: float) -> bool:
            ocv = bat._ocv(soc, bp)
            return ocv - i_cap * bp.r0_ohm + rc_low >= v_ok and i_cap * r_sum <= 0.4 * ocv

        if st.soc <= self.DEFER_MIN_SOC or not safe(st.soc):
            return False
        lo, hi = self.DEFER_MIN_SOC, st.soc  # safe(hi); the lowest safe SOC by bisection (OCV rises with SOC)
        if not safe(lo):
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                if safe(mid):
                    hi = mid
                else:
                    lo = mid
            lo = hi
        throughput_day_ah = (bp.max_charge_current_a + i_cap) * 86400.0 / 3600.0
        q_ah = max(st.capacity_ah - 0.5 * bp.fade_per_full_cycle * throughput_day_ah, 1e-9)
        # energy per unit SOC: at SOC s (>= lo) the terminal voltage is >= v_min(s) = OCV(s) -
        # i_cap R0 + rc_low (>= v_ok), so drawing the SOC from s0 down to lo delivers at least
        # E = 3600 Q integral_lo^s0 v_min(s) ds; the room is counted in SOC at that mean voltage
        # (q_j = E / room). Self-discharge (taken as if it came first, off the top of the range,
        # where v_min is highest) costs at most v_min(s0) per unit SOC: its rate is scaled by
        # v_min(s0) / mean so that e / q_j + sd t < room still proves e + sd t v_min(s0) 3600 Q < E
        room = st.soc - lo
        shift = rc_low - i_cap * bp.r0_ohm
        v_lo = bat._ocv(lo, bp) + shift
        v_top = bat._ocv(st.soc, bp) + shift
        v_mean = (max(bat._ocv_integral(st.soc, bp) - bat._ocv_integral(lo, bp), 0.0) / room + shift
                  if room > 0.0 else v_lo)  # (no room: safe only at the SOC itself)
        # (the OCV table rises with SOC: the mean lies in [v_lo, v_top]; clamped there against
        # the round-off of a difference of integrals over a tiny room)
        v_mean = max(min(v_mean, v_top), v_lo, v_ok)
        self._fast_q_j = v_mean * 3600.0 * q_ah
        self._fast_sd_per_s = bp.self_discharge_per_month / bat.SECONDS_PER_MONTH * max(v_top / v_mean, 1.0)
        self._fast_soc_room = room
        self._fast = True
        self._fast_t0 = self.t_s
        self._fast_x0 = self.position_at(self.t_s)
        self._fast_moves = [self.motion] if self.motion is not None else []
        self._fast_labels = []
        self._fast_label0 = self._state_label
        self._fast_payloads = []
        self._fast_payload0 = self.payload_w
        self._fast_e_j = 0.0
        return True

    def _fast_advance(self, t_end_s: float) -> None:
        """Record [t_s, t_end_s] (flushing at each day's end), or integrate it row by row if
        the bound does not cover it."""
        step_day = self.spd * self.step_s
        while self.t_s < t_end_s - EPS_S:
            day_end = (math.floor((self.t_s + EPS_S) / step_day) + 1) * step_day
            t1 = t_end_s if t_end_s < day_end - EPS_S else min(day_end, self.end_s)
            m = self.motion
            moving = m is not None and self.t_s < m.t1_s - EPS_S
            draw = self._draw_w(self.logic_w + self.payload_w, m.motor_w if moving else 0.0)
            e = self._fast_e_j + draw * (t1 - self.t_s)
            drop = e / self._fast_q_j + self._fast_sd_per_s * (t1 - self._fast_t0)
            if draw > self._fast_p_cap or drop >= self._fast_soc_room:
                fresh = self._fast_t0 >= self.t_s - EPS_S  # the bound was set here: nothing recorded since
                self._fast_flush()
                self._fast = False
                if draw > self._fast_p_cap:
                    self._fast_p_cap = 1.25 * draw
                self._fast_retry_s = -math.inf
                if not fresh and self._fast_try():
                    continue  # the bound set again from the state just integrated (the sun's charge counted)
                self._advance_steps(t1, ahead=False)
                if not self._fast_try():
                    self._advance_steps(t_end_s)
                    return
                continue
            self._fast_e_j = e
            self.t_s = t1
            if t1 >= day_end - EPS_S or t1 >= self.end_s - EPS_S:
                self._fast_flush()
                self._fast = False
                self._fast_retry_s = -math.inf
                if not self._fast_try():
                    self._advance_steps(t_end_s)
                    return

    def sync(self) -> None:
        """Bring the pack's state up to the clock (for a decision that reads it: the mission's
        arbitration); the deferred integration then starts afresh from here."""
        if self._fast:
            self._fast_flush()
            self._fast = False
            self._fast_retry_s = -math.inf
            self._fast_try()

    def flush(self) -> None:
        """Integrate what the clock has passed and is still deferred (at the run's end)."""
        if self._fast:
            self._fast_flush()

    def _fast_flush(self) -> None:
        """Integrate the recorded intervals [_fast_t0, t_s] at once (see the section's comment)."""
        t_a, t_b = self._fast_t0, self.t_s
        self._fast_e_j = 0.0
        if t_b <= t_a + EPS_S:
            self._fast_t0 = t_b
            return
        step = self.step_s
        k_a = int((t_a + EPS_S) // step)
        k_b = int((t_b - EPS_S) // step)  # the row holding the last piece
        self._row_field(k_a)
        day = self._day
        if k_b // self.spd != day.day:  # pragma: no cover - flushes never span midnight
            raise RuntimeError("internal: a deferred interval spans midnight")
        moves = [m for m in self._fast_moves if m.t1_s > t_a + EPS_S and m.t0_s < t_b - EPS_S]
        m_t0 = np.array([m.t0_s for m in moves])
        m_t1 = np.array([m.t1_s for m in moves])
        # pieces: the grid rows, split where a move starts or ends (times within EPS_S of a
        # row boundary are on it, as in the row-by-row path)
        pay_t = np.array([t for t, _ in self._fast_payloads])
        pay_w = np.array([self._fast_payload0] + [w for _, w in self._fast_payloads])
        cuts = np.concatenate(([t_a, t_b], np.arange(k_a + 1, k_b + 1) * step, m_t0, m_t1, pay_t))
        cuts = cuts[(cuts >= t_a) & (cuts <= t_b)]
        near = np.round(cuts / step) * step
        cuts = np.where(np.abs(cuts - near) <= EPS_S, near, cuts)
        cuts = np.unique(cuts)
        keep = np.concatenate(([True], np.diff(cuts) > EPS_S))
        cuts = cuts[keep]
        if cuts[-1] < t_b - EPS_S:  # pragma: no cover - t_b is always kept
            cuts = np.append(cuts, t_b)
        a, b = cuts[:-1], cuts[1:]
        dt = b - a
        mid = 0.5 * (a + b)
        row = ((a + EPS_S) // step).astype(np.int64)
        # where the robot is, and what it draws, in each piece
        n_mv = len(moves)
        if n_mv:
            idx = np.searchsorted(m_t0, mid, side="right") - 1
            ii = np.maximum(idx, 0)
            moving = (idx >= 0) & (a < m_t1[ii] - EPS_S)
            m_x0 = np.array([m.x0_m for m in moves])
            m_x1 = np.array([m.x1_m for m in moves])
            m_v = np.array([m.velocity_m_s for m in moves])
            m_w = np.array([m.motor_w for m in moves])
            m_duty = np.array([m.duty for m in moves])
            held = np.where(idx >= 0, m_x1[ii], self._fast_x0)
            x = np.where(moving, m_x0[ii] + m_v[ii] * (mid - m_t0[ii]), held)
            motor = np.where(moving, m_w[ii], 0.0)
            duty = np.where(moving, m_duty[ii], 0.0)
        else:
            moving = np.zeros(a.size, dtype=bool)
            x = np.full(a.size, self._fast_x0)
            motor = duty = np.zeros(a.size)
        # the logic rail: the logic and the mission's payload in force at each piece's middle
        payload = pay_w[np.searchsorted(pay_t, mid, side="right")] if pay_t.size else np.full(a.size, pay_w[0])
        logic = self.logic_w + payload
        if not pay_t.size:  # one logic load: the draw per move (memoised), or at rest
            lo = float(logic[0])
            if n_mv:
                d_mv = np.array([self._draw_w(lo, float(w)) for w in m_w])
                c_mv = np.array([self._converter_loss_w(lo, float(w)) for w in m_w])
                draw = np.where(moving, d_mv[ii], self._draw_w(lo, 0.0))
                conv_loss = np.where(moving, c_mv[ii], self._converter_loss_w(lo, 0.0))
            else:
                draw = np.full(a.size, self._draw_w(lo, 0.0))
                conv_loss = np.full(a.size, self._converter_loss_w(lo, 0.0))
        else:
            pairs, inv = np.unique(np.stack([logic, motor]), axis=1, return_inverse=True)
            inv = inv.ravel()
            draw = np.array([self._draw_w(float(lo), float(mo)) for lo, mo in pairs.T])[inv]
            conv_loss = np.array([self._converter_loss_w(float(lo), float(mo)) for lo, mo in pairs.T])[inv]
        pos = self.field.positions_m
        j = np.clip(np.searchsorted(pos, x, side="right") - 1, 0, len(pos) - 2)
        w = np.clip((x - pos[j]) / (pos[j + 1] - pos[j]), 0.0, 1.0)
        pv = day.pv_mpp_w
        r_day = row - day.day * self.spd
        available = pv[r_day, j] * (1.0 - w) + pv[r_day, j + 1] * w
        panel, v_panel, shunt, charge = self._panel_chain(available)
        floor_motor = max(self.boost.min_input_v, self.buck.min_input_v)
        floor = np.where(moving, floor_motor, self.buck.min_input_v)
        path = run_path(self.bstate, charge - draw, dt, self.bp, floor)
        if path.n_done < dt.size:
            raise RuntimeError(f"internal: the deferred integration's bound failed at t = {a[path.n_done]:.1f} s")
        eta_ch = self.mp.charger_efficiency
        lim = path.limited
        if lim.any():  # the pack refused part of the charge: the MPPT backs off (as _advance_steps)
            new_panel, new_shunt = _back_off(path.power_w[lim], draw[lim], charge[lim], shunt[lim], v_panel[lim],
                                             eta_ch)
            self.ledger.curtailed_j += float(((panel[lim] - new_panel) * dt[lim]).sum())
            panel = panel.copy()
            shunt = shunt.copy()
            panel[lim] = new_panel
            shunt[lim] = new_shunt
        led = self.ledger
        led.available_j += float((available * dt).sum())
        led.harvested_j += float((panel * dt).sum())
        led.sensor_loss_j += float((shunt * dt).sum())
        led.charger_loss_j += float((mppt_mod.charger_loss_w(panel - shunt, eta_ch) * dt).sum())
        led.logic_j += float((logic * dt).sum())
        led.payload_j += float((payload * dt).sum())
        led.motor_j += float((motor * dt).sum())
        led.converter_loss_j += float((conv_loss * dt).sum())
        led.battery_loss_j += float(path.loss_j.sum())
        v_low = np.minimum(path.voltage_v, path.voltage_end_v)
        self.min_soc = min(self.min_soc, float(path.soc.min()))
        self.min_voltage_v = min(self.min_voltage_v, float(v_low.min()))
        self.bstate = path.state
        self.soc = path.state.soc
        # the rows: per-row sums of the pieces, the first one continuing the row in progress
        starts = np.flatnonzero(np.concatenate(([True], row[1:] != row[:-1])))
        rows = row[starts]
        sums = {name: np.add.reduceat(v * dt, starts) for name, v in
                (("e_pv", available), ("e_harv", panel), ("e_motor", motor), ("e_duty", duty),
                 ("e_batt", path.power_w))}
        sums["e_load"] = np.add.reduceat(logic * dt, starts)
        v_row = np.minimum.reduceat(v_low, starts)
        r0 = self._row
        for name in ("e_pv", "e_harv", "e_load", "e_motor", "e_duty", "e_batt"):
            sums[name][0] += getattr(r0, name)
        v_row[0] = min(v_row[0], r0.v_min)
        ends = np.concatenate((starts[1:], [row.size])) - 1
        soc_row = path.soc[ends]
        row_end = (rows + 1) * step
        done = row_end <= t_b + EPS_S
        n_done = int(done.sum())
        last_partial = n_done < rows.size
        # state label and position at each finished row's end
        if n_done:
            lab_t = np.array([t for t, _ in self._fast_labels])
            labels = [self._fast_label0] + [lab for _, lab in self._fast_labels]
            li = np.searchsorted(lab_t, row_end[:n_done] - EPS_S, side="left") if lab_t.size else \
                np.zeros(n_done, dtype=np.int64)
            te = row_end[:n_done]
            if n_mv:
                ie = np.searchsorted(m_t0, te, side="right") - 1
                ie_c = np.maximum(ie, 0)
                in_move = (ie >= 0) & (te < m_t1[ie_c])
                x_end = np.where(ie >= 0, np.where(in_move, m_x0[ie_c] + m_v[ie_c] * (te - m_t0[ie_c]), m_x1[ie_c]),
                                 self._fast_x0)
            else:
                x_end = np.full(n_done, self._fast_x0)
            c = self._cols
            jr = rows[:n_done] - day.day * self.spd
            c["t_s"][jr] = rows[:n_done] * step
            c["position_m"][jr] = x_end
            c["pv_power_w"][jr] = sums["e_pv"][:n_done] / step
            c["harvested_power_w"][jr] = sums["e_harv"][:n_done] / step
            c["load_power_w"][jr] = sums["e_load"][:n_done] / step
            c["motor_power_w"][jr] = sums["e_motor"][:n_done] / step
            c["motor_duty"][jr] = sums["e_duty"][:n_done] / step
            c["battery_power_w"][jr] = sums["e_batt"][:n_done] / step
            c["battery_voltage_v"][jr] = v_row[:n_done]
            c["soc"][jr] = soc_row[:n_done]
            lab_arr = np.array(labels, dtype=object)
            c["state"][jr] = lab_arr[li]
            c["alive"][jr] = True
            self.deferred_rows += n_done
        if last_partial:
            r = _Row(sums["e_pv"][-1], sums["e_harv"][-1], sums["e_load"][-1], sums["e_motor"][-1],
                     sums["e_duty"][-1], sums["e_batt"][-1], float(v_row[-1]))
        else:
            r = _Row()
        self._row = r
        self._fast_t0 = t_b
        self._fast_x0 = self.position_at(t_b)
        self._fast_moves = [self.motion] if self.motion is not None else []
        self._fast_label0 = self._state_label
        self._fast_labels = []
        self._fast_payloads = []
        self._fast_payload0 = self.payload_w
        self._smooth = True
        if n_done and rows[n_done - 1] - day.day * self.spd == day.n_steps - 1:
            c["time"] = day.times
            events, self.events = self.events, []
            self.on_day(day.day, c, events)

    def advance(self, t_end_s: float) -> None:
        """Integrate every energy flow from the bus's time up to ``t_end_s``.

        While the robot holds still, whole rows may be integrated ahead of the clock
        (:meth:`_look_ahead`); they are committed as the clock passes them, so everything
        observable at ``t_end_s`` (the ledger, the rows written, alive or not) is as if
        integrated step by step.
        """
        t_end_s = min(t_end_s, self.end_s)
        self._clock = max(self._clock, t_end_s)
        if self._fast:
            if self.t_s < t_end_s - EPS_S:  # (the controller often asks for the time it is at)
                self._fast_advance(t_end_s)
            return
        if self._ahead is not None:
            self._commit_ahead(t_end_s)
            if self._ahead is not None:
                return  # the clock is inside the rows taken ahead
        self._advance_steps(t_end_s)

    def _advance_steps(self, t_end_s: float, ahead: bool = True) -> None:
        step = self.step_s
        positions = self.field.positions_m
        bp, mp = self.bp, self.mp
        eta_ch = mp.charger_efficiency
        led = self.ledger
        while self.t_s < t_end_s - EPS_S:
            if ahead and self._fast_try():
                self._fast_advance(t_end_s)
                return
            if ahead and self._smooth and self.motion is None and self.max_piece_s is None and self._look_ahead():
                self._commit_ahead(t_end_s)
                if self._ahead is not None:
                    return  # the clock is inside the rows taken ahead
                continue
            t0 = self.t_s
            # times within EPS_S of a grid boundary are on it (float round-off of event
            # times): a piece ending that close to a boundary is stretched onto it
            k = int((t0 + EPS_S) // step)
            row_end = (k + 1) * step
            t1 = min(t_end_s, row_end)
            m = self.motion
            if m is not None and t0 + EPS_S < m.t1_s < t1 - EPS_S:
                t1 = m.t1_s  # split the interval where the move ends
            if row_end - t1 <= EPS_S:
                t1 = row_end
            if self.max_piece_s is not None and t1 - t0 > self.max_piece_s + EPS_S:
                t1 = t0 + self.max_piece_s
            dt = t1 - t0
            x_mid = self.position_at(0.5 * (t0 + t1))
            available = float(np.interp(x_mid, positions, self._row_field(k)))
            moving = m is not None and t0 < m.t1_s - EPS_S
            logic_out = self.logic_w + self.payload_w if self.alive else 0.0
            motor_out = m.motor_w if (moving and self.alive) else 0.0
            panel, v_panel, shunt, charge = self._panel_chain(available)
            res, lo, mo = self._battery_step(charge, logic_out, motor_out, dt)
            shed = mo < motor_out or lo < logic_out
            if mo < motor_out:  # the battery sagged below the boost's input floor: the move stops
                self._stop_motion(t0)
                self.motor_stops += 1
                self.events.append(event_row(t0, "motor_undervoltage", self))
                moving = False
            if lo < logic_out:  # brownout: every load is shed from this piece on
                self.alive = False
                self.brownouts += 1
                self.state_label = "brownout"
                self._stop_motion(t0)
                self.events.append(event_row(t0, "brownout", self))
                moving = False
            logic_out, motor_out = lo, mo
            load_in = self._draw_w(lo, mo)
            if res.limited:  # the pack refuses part of the charge: the MPPT backs off
                new_panel, new_shunt = (float(v) for v in _back_off(res.power_w, load_in, charge, shunt, v_panel,
                                                                    eta_ch))
                led.curtailed_j += (panel - new_panel) * dt
                panel, shunt = new_panel, new_shunt
            self.bstate = res.state
            self.soc = res.soc
            self._smooth = not res.limited and not shed
            if not self.alive:
                self.brownout_s += dt
            # ledger
            led.available_j += available * dt
            led.harvested_j += panel * dt
            led.sensor_loss_j += shunt * dt
            led.charger_loss_j += mppt_mod.charger_loss_w(panel - shunt, eta_ch) * dt
            led.logic_j += logic_out * dt
            if logic_out > 0:
                led.payload_j += self.payload_w * dt
            led.motor_j += motor_out * dt
            led.converter_loss_j += self._converter_loss_w(logic_out, motor_out) * dt
            led.battery_loss_j += res.loss_j
            r = self._row
            r.e_pv += available * dt
            r.e_harv += panel * dt
            r.e_load += logic_out * dt
            r.e_motor += motor_out * dt
            if motor_out > 0 and m is not None:
                r.e_duty += m.duty * dt
            r.e_batt += res.power_w * dt
            v_low = min(res.voltage_v, res.voltage_end_v)
            if v_low < r.v_min:
                r.v_min = v_low
            if self.soc < self.min_soc:
                self.min_soc = self.soc
            if v_low < self.min_voltage_v:
                self.min_voltage_v = v_low
            self.t_s = t1
            if self.motion is not None and t1 >= self.motion.t1_s - EPS_S:
                self._stop_motion(self.motion.t1_s)  # arrived (a move ending within EPS_S of t1 ends here)
            if not self.alive and self.soc >= bp.restart_soc:
                self.alive = True
                self.boots += 1
                self.state_label = "restart"
                self.events.append(event_row(t1, "restart", self))
            if t1 == row_end:
                self._finish_row(k)


def _back_off(accepted_w, load_w, charge_w, shunt_w, v_panel, charger_efficiency: float):
    """Panel power and shunt loss once the MPPT has backed off to what a full (or CC/CV-limited)
    pack accepts (floats or arrays): the charger then delivers the accepted power plus the
    loads, and the shunt's I^2 R scales with the square of the smaller current."""
    panel = np.maximum(0.0, mppt_mod.panel_for_battery_side_w(np.asarray(accepted_w) + load_w, charger_efficiency))
    ok = (panel > 0) & (np.asarray(v_panel) > 0)
    scale = panel / np.maximum(np.asarray(charge_w) / charger_efficiency, 1e-300)
    shunt = np.where(ok, np.asarray(shunt_w) * scale * scale, 0.0)
    return np.where(ok, panel + shunt, panel), shunt


def event_row(t_s: float, decision: str, bus: PowerBus, d: Decision | None = None,
              detail: str | None = None) -> dict[str, Any]:
    if d is None:  # the bus's own events (brownout, restart): no reading, no search state
        nan = math.nan
        d = Decision(decision, bus.state_label, bus.position_m, nan, nan, nan, nan, nan)
    row = d.as_row()
    row["t_s"] = t_s
    row["detail"] = detail
    return row
