"""The step-by-step integrator: one battery step per piece of a grid step (the reference path).

``advance(t_end)`` walks the grid steps up to ``t_end``, splitting a step where a move ends.
Per piece: the available MPP power where the robot is (the day's field at the piece's middle
position), the panel chain, the loads through their converters, and one battery step
(:func:`raccoonsim.hardware.battery.step`). A charge the pack refuses (CC/CV/full) curtails the
harvest: the MPPT backs off. A discharge it cannot meet is shed: the motor first (the boost's
input floor is the higher one: the move stops), then the logic (a brownout, every load off
until the SOC is back above ``battery.restart_soc``). Sign convention (see
:mod:`raccoonsim.hardware.battery`): positive battery power charges.

Every other integrator (:mod:`.lookahead`, :mod:`.deferred`) must give what this one gives
on the same pieces, to round-off: ``tests/power/test_integrators.py`` checks it.
"""

from __future__ import annotations

import math

from ..hardware import battery as bat
from .chain import back_off


EPS_S = 1e-6  # [s] event-time round-off; simulated times stay below 3.2e8 s (ulp 6e-8 s)


def _same(a: float, b: float) -> bool:
    """The same float (a zero's sign included: a step's outputs carry it)."""
    return a == b and (a != 0.0 or math.copysign(1.0, a) == math.copysign(1.0, b))


class LastStep:
    """:func:`raccoonsim.hardware.battery.step`, memoised for its last arguments.

    The step is a pure function of the pack's state (a frozen object, compared by identity and
    held here), the requested power, the step length, the parameters and the floor. The
    look-ahead's probe of a row and the step-by-step path's step of the same row ask for the
    same step where the probe finds the stretch cannot start (a browned-out pack at SOC 0 all
    night): the second is the first's result.
    """

    def __init__(self):
        self._args: tuple | None = None
        self._result: bat.StepResult | None = None

    def __call__(self, state: bat.BatteryState, power_w: float, dt_s: float, p: bat.BatteryParams,
                 v_floor: float) -> bat.StepResult:
        a = self._args
        if (a is not None and a[0] is state and a[3] is p and _same(a[1], power_w) and a[2] == dt_s and type(a[2]) is type(dt_s)
                and _same(a[4], v_floor)):
            return self._result
        res = bat.step(state, power_w, dt_s, p, v_floor=v_floor)
        self._args = (state, power_w, dt_s, p, v_floor)
        self._result = res
        return res


class Stepwise:
    """Integrates the bus's state piece by piece; hands over to the look-ahead and the deferred
    integrators where they can take over (and the bus allows them)."""

    def __init__(self, bus):
        """``bus``: the :class:`raccoonsim.power.bus.PowerBus` whose state this integrates."""
        self.bus = bus
        self.step = LastStep()

    def battery_step(self, charge_w: float, logic_w: float, motor_w: float, dt_s: float):
        """One battery step with the loads that can run; returns (result, logic_w, motor_w) run.

        The motor needs the boost, whose input range ends at ``battery.v_min``; the logic needs
        the buck-boost, down to ``converters.buck_boost_min_input_v``. A piece whose motor load
        would pull the terminal below the boost's floor runs without the motor (the move stops);
        one whose logic load cannot be met is a brownout (no load at all).
        """
        b = self.bus
        loads = [(logic_w, motor_w)]
        if motor_w > 0:
            loads.append((logic_w, 0.0))
        if logic_w > 0:
            loads.append((0.0, 0.0))
        for logic, motor in loads:
            draw = b.loads.draw_w(logic, motor)
            floor = max(b.boost.min_input_v if motor > 0 else 0.0, b.buck.min_input_v if logic > 0 else 0.0)
            res = self.step(b.bstate, charge_w - draw, dt_s, b.battery_params, floor)
            if res.feasible:
                return res, logic, motor
        raise RuntimeError("internal: a battery step without loads must be feasible")

    def advance(self, t_end_s: float, ahead: bool = True) -> None:
        """Integrate up to ``t_end_s``; with ``ahead``, let the deferred or the look-ahead
        integrator take over wherever they can."""
        b = self.bus
        step = b.step_s
        wire_field, chain, recorder = b.wire_field, b.chain, b.recorder
        battery_params = b.battery_params
        eta_ch = b.mppt_params.charger_efficiency
        led = b.ledger
        while b.t_s < t_end_s - EPS_S:
            if ahead and b.deferred_path.start():
                b.deferred_path.advance(t_end_s)
                return
            if ahead and b.smooth and b.motion is None and b.max_piece_s is None and b.lookahead.start():
                b.lookahead.advance(t_end_s)
                if b.lookahead.active:
                    return  # the clock is inside the rows taken ahead
                continue
            t0 = b.t_s
            # times within EPS_S of a grid boundary are on it (float round-off of event
            # times): a piece ending that close to a boundary is stretched onto it
            k = int((t0 + EPS_S) // step)
            row_end = (k + 1) * step
            t1 = min(t_end_s, row_end)
            m = b.motion
            if m is not None and t0 + EPS_S < m.t1_s < t1 - EPS_S:
                t1 = m.t1_s  # split the interval where the move ends
            if row_end - t1 <= EPS_S:
                t1 = row_end
            if b.max_piece_s is not None and t1 - t0 > b.max_piece_s + EPS_S:
                t1 = t0 + b.max_piece_s
            dt = t1 - t0
            x_mid = b.position_at(0.5 * (t0 + t1))
            available = wire_field.interp(recorder.row_field(k), x_mid)
            moving = m is not None and t0 < m.t1_s - EPS_S
            logic_asked = b.logic_w + b.payload_w if b.alive else 0.0
            motor_asked = m.motor_w if (moving and b.alive) else 0.0
            panel, v_panel, shunt, charge = chain(available)
            res, logic_w, motor_w = self.battery_step(charge, logic_asked, motor_asked, dt)
            shed = motor_w < motor_asked or logic_w < logic_asked
            if motor_w < motor_asked:  # the battery sagged below the boost's input floor: the move stops
                b.end_motion(t0)
                b.motor_stops += 1
                b.record_event(t0, "motor_undervoltage")
            if logic_w < logic_asked:  # brownout: every load is shed from this piece on
                b.alive = False
                b.brownouts += 1
                if b.first_brownout_s is None:
                    b.first_brownout_s = t0
                b.state_label = "brownout"
                b.end_motion(t0)
                b.record_event(t0, "brownout")
            load_in = b.loads.draw_w(logic_w, motor_w)
            if res.limited:  # the pack refuses part of the charge: the MPPT backs off
                new_panel, new_shunt = (float(v) for v in back_off(res.power_w, load_in, charge, shunt, v_panel,
                                                                   eta_ch))
                led.book_curtailed((panel - new_panel) * dt)
                panel, shunt = new_panel, new_shunt
            b.bstate = res.state
            b.soc = res.soc
            b.smooth = not res.limited and not shed
            if not b.alive:
                b.brownout_s += dt
            led.book(available * dt, panel * dt, shunt * dt, chain.charger_loss_w(panel, shunt) * dt,
                     logic_w * dt, b.payload_w * dt if logic_w > 0 else 0.0, motor_w * dt,
                     b.loads.converter_loss_w(logic_w, motor_w) * dt, res.loss_j)
            r = recorder.row
            r.e_pv += available * dt
            r.e_harv += panel * dt
            r.e_load += logic_w * dt
            r.e_motor += motor_w * dt
            if motor_w > 0 and m is not None:
                r.e_duty += m.duty * dt
            r.e_batt += res.power_w * dt
            v_low = min(res.voltage_v, res.voltage_end_v)
            if v_low < r.v_min:
                r.v_min = v_low
            if b.soc < b.min_soc:
                b.min_soc = b.soc
            if v_low < b.min_voltage_v:
                b.min_voltage_v = v_low
            b.t_s = t1
            if b.motion is not None and t1 >= b.motion.t1_s - EPS_S:
                b.end_motion(b.motion.t1_s)  # arrived (a move ending within EPS_S of t1 ends here)
            if not b.alive and b.soc >= battery_params.restart_soc:
                b.alive = True
                b.boots += 1
                b.state_label = "restart"
                b.record_event(t1, "restart")
            if t1 == row_end:
                recorder.finish_row(k, b.position_at(b.t_s), b.soc, b.state_label, b.alive)
