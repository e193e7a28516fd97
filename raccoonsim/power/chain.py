"""Panel to battery, and loads to battery: the power chain the integrators evaluate.

Panel side (:class:`PanelChain`): the MPPT's tracked power for the available MPP power
(:mod:`raccoonsim.hardware.mppt`), the panel's voltage there, the INA219 shunt's I^2 R between
panel and charger (:mod:`raccoonsim.hardware.sensors`), and what the charger delivers toward
the battery. Load side (:class:`LoadDraw`): what the logic (buck-boost to 5 V) and the motor
(boost to 12 V) draw from the battery through their converters
(:mod:`raccoonsim.hardware.converters`), and what the converters dissipate.
"""

from __future__ import annotations

import math

import numpy as np

from ..hardware import converters as conv
from ..hardware import mppt as mppt_mod
from ..hardware import sensors


class PanelChain:
    """The panel -> shunt -> charger chain for one scenario's tracker and sensor."""

    def __init__(self, mppt_params: mppt_mod.MpptParams, sensor_params):
        self.mppt = mppt_params
        self.sensor_params = sensor_params
        # the tracker's settled power and the panel's MPP voltage for the last available power
        # asked (pure functions of it: over half the readings repeat the one before, the same
        # row and position or the dark)
        self._tracked_last = (math.nan, 0.0)
        self._vmp_last = (math.nan, 0.0)
        # the whole chain for the last scalar light asked (the dark repeats row after row)
        self._call_last: tuple[float, tuple, float] = (math.nan, (), 0.0)

    def tracked_w(self, available_w: float) -> float:
        """Settled MPPT panel power [W] for the available MPP power ``available_w`` [W] (memoised)."""
        last = self._tracked_last
        if available_w == last[0]:
            return last[1]
        w = float(mppt_mod.tracked_power_at_w(available_w, self.mppt))
        self._tracked_last = (available_w, w)
        return w

    def panel_voltage_v(self, available_w: float) -> float:
        """The panel's MPP voltage [V] for the available MPP power ``available_w`` [W] (memoised)."""
        last = self._vmp_last
        if available_w == last[0]:
            return last[1]
        v = float(self.mppt.panel_voltage_at(available_w))
        self._vmp_last = (available_w, v)
        return v

    def __call__(self, available):
        """Panel to battery for the light ``available`` [W] (a float, or an array of pieces).

        Returns
        -------
        (panel_w, panel_v, shunt_w, charge_w)
            the tracker's panel power [W], the panel's voltage [V] (0 in the dark), the shunt's
            loss [W] and the charger's output toward the battery [W].
        """
        tracker = self.mppt
        if type(available) is float or np.ndim(available) == 0:
            last = self._call_last
            # the same float, its sign of zero included (a pure function of it: the same results)
            if available == last[0] and (available != 0.0 or math.copysign(1.0, available) == last[2]):
                return last[1]
            out = self._scalar(available)
            self._call_last = (available, out, math.copysign(1.0, available) if available == 0.0 else 0.0)
            return out
        panel = mppt_mod.tracked_power_at_w(available, tracker)
        panel = np.asarray(panel, dtype=float)
        v_panel = np.where(panel > 0, np.asarray(tracker.panel_voltage_at(available), dtype=float), 0.0)
        # the shunt dissipates part of the power passing through it, never more (its I^2 R at a
        # panel current the tracker could not reach would exceed it): the charger's input is >= 0
        shunt = sensors.shunt_loss_w(panel, v_panel, self.sensor_params)
        shunt = np.minimum(shunt, panel)
        return panel, v_panel, shunt, mppt_mod.battery_side_w(panel - shunt, tracker.charger_efficiency)

    def _scalar(self, available) -> tuple:
        """:meth:`__call__` for one light [W] (the same expressions on floats)."""
        tracker = self.mppt
        panel = float(mppt_mod.tracked_power_at_w(available, tracker))
        v_panel = float(tracker.panel_voltage_at(available)) if panel > 0 else 0.0
        shunt = sensors.shunt_loss_w(panel, v_panel, self.sensor_params)
        shunt = min(shunt, panel)
        return panel, v_panel, shunt, mppt_mod.battery_side_w(panel - shunt, tracker.charger_efficiency)

    def charger_loss_w(self, panel_w, shunt_w):
        """The charger's loss [W] for the panel power and shunt loss given (floats or arrays)."""
        return mppt_mod.charger_loss_w(panel_w - shunt_w, self.mppt.charger_efficiency)


def back_off(accepted_w, load_w, charge_w, shunt_w, v_panel, charger_efficiency: float):
    """Panel power and shunt loss once the MPPT has backed off to what a full (or CC/CV-limited)
    pack accepts (floats or arrays): the charger then delivers the accepted power plus the
    loads, and the shunt's I^2 R scales with the square of the smaller current."""
    panel = np.maximum(0.0, mppt_mod.panel_for_battery_side_w(np.asarray(accepted_w) + load_w, charger_efficiency))
    ok = (panel > 0) & (np.asarray(v_panel) > 0)
    scale = panel / np.maximum(np.asarray(charge_w) / charger_efficiency, 1e-300)
    shunt = np.where(ok, np.asarray(shunt_w) * scale * scale, 0.0)
    return np.where(ok, panel + shunt, panel), shunt


class LoadDraw:
    """Battery-side draw of the logic and motor loads through their converters (memoised: the
    inputs repeat)."""

    def __init__(self, buck: conv.ConverterParams, boost: conv.ConverterParams):
        self.buck = buck
        self.boost = boost
        self._draws: dict[tuple[float, float], tuple[float, float]] = {}

    def _entry(self, logic_w: float, motor_w: float) -> tuple[float, float]:
        key = (logic_w, motor_w)
        hit = self._draws.get(key)
        if hit is None:
            draw = conv.drawn_w(logic_w, self.buck, logic_w > 0) + conv.drawn_w(motor_w, self.boost, motor_w > 0)
            loss = (conv.dissipated_w(logic_w, self.buck, logic_w > 0)
                    + conv.dissipated_w(motor_w, self.boost, motor_w > 0))
            if len(self._draws) > 4096:
                self._draws.clear()
            hit = self._draws[key] = (float(draw), float(loss))
        return hit

    def draw_w(self, logic_w: float, motor_w: float) -> float:
        """What the battery supplies [W] for ``logic_w`` at the 5 V rail and ``motor_w`` at the 12 V rail."""
        return self._entry(logic_w, motor_w)[0]

    def converter_loss_w(self, logic_w: float, motor_w: float) -> float:
        """What the two converters dissipate [W] for those loads."""
        return self._entry(logic_w, motor_w)[1]
