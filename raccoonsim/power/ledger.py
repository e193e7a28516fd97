"""The energy ledger: every flow of the run, booked in one place.

Energy accounting over a whole run (the balance the summary checks, to round-off)::

    harvested = consumed (logic + motor) + sensor loss + charger loss + converter losses
                + battery loss + change in stored energy

Each term is accumulated on its own; the integrators (:mod:`.stepwise`, :mod:`.lookahead`,
:mod:`.deferred`) compute the joules of what they integrated and hand them to
:meth:`Ledger.book`. Sign convention (see :mod:`raccoonsim.hardware.battery`): positive battery
power charges.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Ledger:
    """Energy totals over the run [J]."""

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

    def book(self, available_j: float, harvested_j: float, sensor_loss_j: float, charger_loss_j: float,
             logic_j: float, payload_j: float, motor_j: float, converter_loss_j: float,
             battery_loss_j: float) -> None:
        """Add one integrated interval's energies [J] to the totals (curtailment is booked
        where the charge is refused: :meth:`book_curtailed`)."""
        self.available_j += available_j
        self.harvested_j += harvested_j
        self.sensor_loss_j += sensor_loss_j
        self.charger_loss_j += charger_loss_j
        self.logic_j += logic_j
        self.payload_j += payload_j
        self.motor_j += motor_j
        self.converter_loss_j += converter_loss_j
        self.battery_loss_j += battery_loss_j

    def book_curtailed(self, curtailed_j: float) -> None:
        """The harvest the MPPT gave up [J] because the pack refused part of the charge."""
        self.curtailed_j += curtailed_j

    def book_fade(self, lost_j: float) -> None:
        """The energy the lost capacity held [J] when the pack fades (a battery loss)."""
        self.battery_loss_j += lost_j
