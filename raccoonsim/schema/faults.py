"""The entries of the scenario's ``faults`` list, one class per ``kind``, and their union :data:`Fault`.

How each fault acts on the simulated robot is in :mod:`raccoonsim.environment.faults` and the
engine; docs/faults.md describes them.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import Discriminator, Tag, model_validator

from .base import Section, param


class _Fault(Section):
    """An entry of the ``faults`` list: when it starts."""

    start_day: float = param(0.0, "d", "-", "When the fault starts, in days after the run's start.", ge=0)


class _WindowFault(_Fault):
    """A fault that lasts ``duration_h``."""

    duration_h: float = param(1.0, "h", "-", "How long the fault lasts.", gt=0, le=24 * 3660)


class SensorDropout(_WindowFault):
    """The INA219 returns no reading (`none`) or a stuck register (`stuck`) for a window."""

    kind: Literal["sensor_dropout"]
    mode: Literal["none", "stuck"] = param(
        "none", "-", "-", "`none`: the I2C read fails. `stuck`: the register holds its last value; the firmware "
        "sees no conversion-ready flag (INA219 datasheet, CNVR) and rejects it the same way.")


class MotorStall(_WindowFault):
    """The robot cannot move for a window; a move in progress stops where it is."""

    kind: Literal["motor_stall"]


class Overcast(_WindowFault):
    """The clear-sky index is forced low (diffuse light only) for a window."""

    kind: Literal["overcast"]
    clear_sky_index: float = param(0.15, "-", "assumption: thick stratus (Morf 2011: overcast 0.1-0.3)",
                                   "Global clear-sky index during the window (no beam).", ge=0, le=1)


class WirePerturbation(_WindowFault):
    """Gusts that swing the wire (the paper's swinging-rope test): motion pauses during each gust."""

    kind: Literal["wire_perturbation"]
    gust_period_s: float = param(600.0, "s", "assumption", "Time between the starts of gusts.", gt=0)
    gust_s: float = param(120.0, "s", "assumption", "Length of each gust (the robot holds still).", gt=0)

    @model_validator(mode="after")
    def _gust_fits(self):
        if self.gust_s >= self.gust_period_s:
            raise ValueError("gust_s must be shorter than gust_period_s (motion would never resume)")
        return self


class BatteryFade(_Fault):
    """The pack loses a fraction of its capacity, linearly in time from ``start_day`` to the run's end."""

    kind: Literal["battery_fade"]
    fraction: float = param(0.1, "-", "-", "Fraction of the capacity lost by the end of the run.", gt=0, lt=1)


class LogicReset(_Fault):
    """The logic rail resets at ``start_day``: the policy restarts from its initial conditions."""

    kind: Literal["brownout"]


def _fault_kind(v: Any) -> Any:
    """The entry's ``kind`` (a callable discriminator: the sections' before-validators rule out
    pydantic's field-based one)."""
    return v.get("kind") if isinstance(v, dict) else getattr(v, "kind", None)


Fault = Annotated[Union[Annotated[SensorDropout, Tag("sensor_dropout")], Annotated[MotorStall, Tag("motor_stall")],
                        Annotated[Overcast, Tag("overcast")], Annotated[WirePerturbation, Tag("wire_perturbation")],
                        Annotated[BatteryFade, Tag("battery_fade")], Annotated[LogicReset, Tag("brownout")]],
                  Discriminator(_fault_kind)]
