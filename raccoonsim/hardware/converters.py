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
    """One DC-DC converter: its efficiency (a constant or a table in output power), output
    voltage [V], quiescent draw [W] and input floor [V]."""

    efficiency: float  # the constant model's efficiency
    output_v: float
    curve_power_w: tuple[float, ...] = ()  # empty: constant efficiency
    curve_efficiency: tuple[float, ...] = ()
    quiescent_w: float = 0.0
    min_input_v: float = 0.0

    @property
    def is_curve(self) -> bool:
        """Whether the efficiency is a table (else the constant)."""
        return len(self.curve_power_w) > 0


def efficiency_at(output_power_w, params: ConverterParams):
    """eta(P_out): the table interpolated linearly in power (end values outside), or the constant.

    Parameters
    ----------
    output_power_w : float or array-like
        P_out [W].
    params : ConverterParams
        The converter.

    Returns
    -------
    float or numpy.ndarray
        eta [-].
    """
    if not params.is_curve:
        return np.full(np.shape(output_power_w), params.efficiency) if np.ndim(output_power_w) else params.efficiency
    eta = np.interp(output_power_w, params.curve_power_w, params.curve_efficiency)
    return float(eta) if np.ndim(eta) == 0 else eta


def drawn_w(output_power_w, params: ConverterParams, enabled: bool = True):
    """Battery-side input power: P_in = P_out / eta(P_out) + P_quiescent while enabled (0 when disabled).

    Parameters
    ----------
    output_power_w : float or array-like
        P_out [W].
    params : ConverterParams
        The converter.
    enabled : bool
        Whether the converter is on.

    Returns
    -------
    float or numpy.ndarray
        P_in [W].
    """
    if not enabled:
        return 0.0 * np.asarray(output_power_w) if np.ndim(output_power_w) else 0.0
    return output_power_w / efficiency_at(output_power_w, params) + params.quiescent_w


def dissipated_w(output_power_w, params: ConverterParams, enabled: bool = True):
    """Power lost in the converter: P_in - P_out [W] (quiescent included), ``output_power_w`` [W]."""
    return drawn_w(output_power_w, params, enabled) - (output_power_w if enabled else 0.0 * np.asarray(output_power_w))


def from_scenario(converters: Converters, battery: Battery | None = None) -> tuple[ConverterParams, ConverterParams]:
    """The scenario's two converters.

    Parameters
    ----------
    converters : Converters
        The scenario's ``converters`` section.
    battery : Battery, optional
        The ``battery`` section: its ``v_min`` is the boost's input floor (None: 0 V).

    Returns
    -------
    boost, buck_boost : ConverterParams
        The boost to the motor rail and the buck-boost to the logic rail.
    """
    c = converters
    v_floor = battery.v_min if battery is not None else 0.0
    if c.model == "constant":
        return (ConverterParams(c.boost_efficiency, c.boost_output_v, min_input_v=v_floor),
                ConverterParams(c.buck_boost_efficiency, c.buck_boost_output_v, min_input_v=c.buck_boost_min_input_v))
    boost_power, boost_efficiency = zip(*c.boost_curve)
    logic_power, logic_efficiency = zip(*c.buck_boost_curve)
    return (ConverterParams(c.boost_efficiency, c.boost_output_v, tuple(boost_power), tuple(boost_efficiency),
                            c.boost_quiescent_w, v_floor),
            ConverterParams(c.buck_boost_efficiency, c.buck_boost_output_v, tuple(logic_power), tuple(logic_efficiency),
                            c.buck_boost_quiescent_w, c.buck_boost_min_input_v))
