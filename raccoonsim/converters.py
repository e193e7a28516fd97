"""DC-DC converters between the battery and the loads.

The paper's robot has a boost from the battery to 12 V for the motor's H-bridge and a
buck-boost to a stable 5 V for the logic, both "around 90 %" efficient on average
(RaccoonBot paper, section "Electrical Features"). First version: a constant efficiency,

    P_in = P_out / eta,        P_loss = P_out * (1 / eta - 1),

and both stop below the battery's ``v_min`` (the boost's input floor in the paper), which
the power bus treats as a brownout. Load-dependent efficiency curves come later.
"""

from __future__ import annotations

from dataclasses import dataclass

from .scenario import Converters


@dataclass(frozen=True)
class ConverterParams:
    efficiency: float
    output_v: float


def input_power_w(output_power_w, efficiency: float):
    """Battery-side power drawn to deliver ``output_power_w``: P_out / eta (floats or arrays)."""
    return output_power_w / efficiency


def loss_w(output_power_w, efficiency: float):
    """Power dissipated in the converter: P_out * (1/eta - 1) (floats or arrays)."""
    return output_power_w * (1.0 / efficiency - 1.0)


def from_scenario(c: Converters) -> tuple[ConverterParams, ConverterParams]:
    """(boost to the motor rail, buck-boost to the logic rail)."""
    return (ConverterParams(c.boost_efficiency, c.boost_output_v),
            ConverterParams(c.buck_boost_efficiency, c.buck_boost_output_v))
