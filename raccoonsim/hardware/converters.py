"""DC-DC converters between the battery and the loads.

The paper's robot has a boost from the battery to 12 V for the motor's H-bridge and a
buck-boost to a stable 5 V for the logic, both "around 90 %" efficient on average
(RaccoonBot paper, section "Electrical Features").

``converters.model: curve`` (default): efficiency depends on the output power, as every
datasheet's efficiency-versus-load figure shows (switching and gate-drive losses dominate at
light load, conduction losses at heavy load), interpolated linearly in a table of
(P_out, eta) points and held at the end values outside it; a quiescent draw P_q is added
while the converter is enabled:

    P_in = P_out / eta(P_out) + P_q,        P_loss = P_in - P_out.

The boost is enabled only while the motor turns (the firmware drives its enable pin); the
buck-boost runs whenever the robot is alive. The default curves follow the shape of small
boost (TI TPS61088 class) and buck-boost (TI TPS63020 class) datasheet curves, rounded and set
so that the mean over the robot's operating range (motor 0.2-1 W, logic 0.1-0.3 W) is about
the paper's 90 %; they are not a particular part's measured data.

``converters.model: constant``: ``P_in = P_out / eta`` with a fixed eta and no quiescent draw.

Input range: the boost runs only while the battery's terminal voltage is at least
``battery.v_min`` (below it the motor cannot run); the buck-boost down to
``converters.buck_boost_min_input_v`` (below it the logic rail browns out).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..schema.scenario import Battery, Converters


@dataclass(frozen=True)
class ConverterParams:
    efficiency: float  # the constant model's efficiency
    output_v: float
    curve_power_w: tuple[float, ...] = ()  # empty: constant efficiency
    curve_efficiency: tuple[float, ...] = ()
    quiescent_w: float = 0.0
    min_input_v: float = 0.0

    @property
    def is_curve(self) -> bool:
        return len(self.curve_power_w) > 0


def efficiency_at(output_power_w, p: ConverterParams):
    """eta(P_out): the table interpolated linearly in power (end values outside), or the constant."""
    if not p.is_curve:
        return np.full(np.shape(output_power_w), p.efficiency) if np.ndim(output_power_w) else p.efficiency
    eta = np.interp(output_power_w, p.curve_power_w, p.curve_efficiency)
    return float(eta) if np.ndim(eta) == 0 else eta


def drawn_w(output_power_w, p: ConverterParams, enabled: bool = True):
    """Battery-side input power: P_out / eta(P_out) + quiescent while enabled (0 when disabled)."""
    if not enabled:
        return 0.0 * np.asarray(output_power_w) if np.ndim(output_power_w) else 0.0
    return output_power_w / efficiency_at(output_power_w, p) + p.quiescent_w


def dissipated_w(output_power_w, p: ConverterParams, enabled: bool = True):
    """Power lost in the converter: input minus output (quiescent included)."""
    return drawn_w(output_power_w, p, enabled) - (output_power_w if enabled else 0.0 * np.asarray(output_power_w))


def from_scenario(c: Converters, battery: Battery | None = None) -> tuple[ConverterParams, ConverterParams]:
    """(boost to the motor rail, buck-boost to the logic rail)."""
    v_floor = battery.v_min if battery is not None else 0.0
    if c.model == "constant":
        return (ConverterParams(c.boost_efficiency, c.boost_output_v, min_input_v=v_floor),
                ConverterParams(c.buck_boost_efficiency, c.buck_boost_output_v, min_input_v=c.buck_boost_min_input_v))
    bp, be = zip(*c.boost_curve)
    lp, le = zip(*c.buck_boost_curve)
    return (ConverterParams(c.boost_efficiency, c.boost_output_v, tuple(bp), tuple(be), c.boost_quiescent_w, v_floor),
            ConverterParams(c.buck_boost_efficiency, c.buck_boost_output_v, tuple(lp), tuple(le),
                            c.buck_boost_quiescent_w, c.buck_boost_min_input_v))
