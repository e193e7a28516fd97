"""MPPT charger: the power it extracts from the panel and what reaches the battery.

First version (``mppt.model: ideal``): once settled the tracker extracts a fixed fraction
``tracking_efficiency`` of the available MPP power; the DC-DC stage passes
``charger_efficiency`` of that to the battery. After the operating point changes (the robot
moved into other light) the tracker needs ``settling_s`` to climb back to the MPP; the paper
(citing Femia et al. 2005 and Deboucha et al. 2023) puts this at up to 50 ms for P&O
trackers. While unsettled it is modelled as a linear climb from the power it held before
to the new settled value:

    P(t) = P_old + (P_new - P_old) * min(1, (t - t_change) / settling_s)

References: N. Femia, G. Petrone, G. Spagnuolo, M. Vitelli, "Optimization of perturb and
observe maximum power point tracking method", IEEE Trans. Power Electron. 20(4), 2005,
doi:10.1109/TPEL.2005.850975.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scenario import Mppt


@dataclass(frozen=True)
class MpptParams:
    tracking_efficiency: float
    settling_s: float
    charger_efficiency: float

    @classmethod
    def from_scenario(cls, m: Mppt) -> "MpptParams":
        return cls(m.tracking_efficiency, m.settling_s, m.charger_efficiency)


def tracked_power_w(available_w, tracking_efficiency: float):
    """Settled panel power the tracker extracts: eta_track * P_mpp (floats or arrays)."""
    return tracking_efficiency * available_w


def unsettled_power_w(previous_w, settled_w, elapsed_s, settling_s: float):
    """Panel power ``elapsed_s`` after a change of operating point (linear climb)."""
    if settling_s <= 0:
        return np.asarray(settled_w, dtype=float)
    frac = np.clip(np.asarray(elapsed_s, dtype=float) / settling_s, 0.0, 1.0)
    return np.asarray(previous_w, dtype=float) + (np.asarray(settled_w, dtype=float)
                                                  - np.asarray(previous_w, dtype=float)) * frac


def battery_side_w(panel_w, charger_efficiency: float):
    """Power the charger delivers toward the battery: eta_charger * P_panel (floats or arrays)."""
    return charger_efficiency * panel_w


def panel_for_battery_side_w(battery_side_w, charger_efficiency: float):
    """Inverse of :func:`battery_side_w`: the panel power that delivers ``battery_side_w``."""
    return battery_side_w / charger_efficiency


def charger_loss_w(panel_w, charger_efficiency: float):
    """Power lost in the charger: P_panel * (1 - eta_charger)."""
    return panel_w * (1.0 - charger_efficiency)
