"""The day recorder: the day's field as the bus reaches it, the time-series rows, the day's close.

One row per grid step (:data:`raccoonsim.power.columns.TIMESERIES_COLUMNS`): the step's mean
powers (its energies over the step length), the lowest battery voltage within it, and the state
at its end. The integrators accumulate a row's energies in :class:`RowSums` and hand finished
rows to :meth:`DayRecorder.write_rows` (one row or many); when the day's last row is written
the day is closed: its columns and the events since the last close go to the ``on_day``
callback (the run's writer), and the next day's field is loaded when first asked for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import pyarrow as pa

from ..environment.field import DayField, PowerField
from .columns import TIMESERIES_COLUMNS


@dataclass
class RowSums:
    """Accumulators of the grid step being integrated: energies [J] and the lowest voltage [V]."""

    e_pv: float = 0.0
    e_harv: float = 0.0
    e_load: float = 0.0
    e_motor: float = 0.0
    e_duty: float = 0.0
    e_batt: float = 0.0
    v_min: float = math.inf


_NUMPY = {pa.float64(): np.float64, pa.string(): object, pa.bool_(): bool}


class DayRecorder:
    """Rows and events of the day in progress, and the day's field they are integrated on."""

    def __init__(self, power_field: PowerField, step_s: float, on_day: Callable[[int, dict, list], None]):
        self.field = power_field
        self.step_s = step_s
        self.steps_per_day = power_field.steps_per_day
        self.on_day = on_day
        self.day: DayField | None = None
        self.first_day: DayField | None = None  # kept for the overview figure
        self.columns: dict[str, np.ndarray] = {}
        self.row = RowSums()
        self.events: list[dict[str, Any]] = []

    def _load_day(self, day: int) -> None:
        self.day = self.field.day(day)
        if day == 0:
            self.first_day = self.day
        n = self.day.n_steps
        self.columns = {name: (np.empty(n, dtype=object) if _NUMPY[t] is object else np.zeros(n, dtype=_NUMPY[t]))
                        for name, t in TIMESERIES_COLUMNS}

    def row_field(self, k: int) -> np.ndarray:
        """The field's row of grid step ``k`` [W at each wire position] (loads its day if needed)."""
        day = k // self.steps_per_day
        if self.day is None or self.day.day != day:
            if self.day is not None and (day != self.day.day + 1 or self.columns["state"][-1] is None):
                raise RuntimeError(f"internal: day {day} requested before day {self.day.day} was written")
            self._load_day(day)
        return self.day.pv_mpp_w[k - day * self.steps_per_day]

    def day_field_at(self, k: int) -> DayField:
        """The day's field holding grid step ``k`` (loaded if not yet)."""
        self.row_field(k)
        return self.day

    def finish_row(self, k: int, position_m: float, soc: float, state: str, alive: bool) -> None:
        """Write grid step ``k`` from the accumulated :attr:`row` and start the next one."""
        r, dt = self.row, self.step_s
        self.write_rows(k, k * dt, position_m, r.e_pv / dt, r.e_harv / dt, r.e_load / dt, r.e_motor / dt,
                        r.e_duty / dt, r.e_batt / dt, r.v_min, soc, state, alive)
        self.row = RowSums()

    def write_rows(self, k, t_s, position_m, pv_power_w, harvested_power_w, load_power_w, motor_power_w, motor_duty,
                   battery_power_w, battery_voltage_v, soc, state, alive) -> None:
        """Write the rows of grid steps ``k`` (an int, or an array of one day's steps), then close
        the day if its last row is among them."""
        j = k - self.day.day * self.steps_per_day
        c = self.columns
        c["t_s"][j] = t_s
        c["position_m"][j] = position_m
        c["pv_power_w"][j] = pv_power_w
        c["harvested_power_w"][j] = harvested_power_w
        c["load_power_w"][j] = load_power_w
        c["motor_power_w"][j] = motor_power_w
        c["motor_duty"][j] = motor_duty
        c["battery_power_w"][j] = battery_power_w
        c["battery_voltage_v"][j] = battery_voltage_v  # every row gets at least one piece
        c["soc"][j] = soc
        c["state"][j] = state
        c["alive"][j] = alive
        last = j if type(j) is int or np.ndim(j) == 0 else (j[-1] if len(j) else -1)
        if last == self.day.n_steps - 1:
            self._close_day()

    def _close_day(self) -> None:
        c = self.columns
        c["time"] = self.day.times
        events, self.events = self.events, []
        self.on_day(self.day.day, c, events)
