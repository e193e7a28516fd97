"""The columns the power bus records: one row per grid step, one event per decision.

``timeseries.parquet`` and ``events.parquet`` (:mod:`raccoonsim.outputs.writer`) are these
columns; ``docs/outputs.md`` describes each.
"""

from __future__ import annotations

import pyarrow as pa

TIMESERIES_COLUMNS: list[tuple[str, pa.DataType]] = [
    ("t_s", pa.float64()),
    ("position_m", pa.float64()),
    ("pv_power_w", pa.float64()),
    ("harvested_power_w", pa.float64()),
    ("load_power_w", pa.float64()),
    ("motor_power_w", pa.float64()),
    ("motor_duty", pa.float64()),
    ("battery_power_w", pa.float64()),
    ("battery_voltage_v", pa.float64()),
    ("soc", pa.float64()),
    ("state", pa.string()),
    ("alive", pa.bool_()),
]

EVENT_COLUMNS: list[tuple[str, pa.DataType]] = [
    ("t_s", pa.float64()),
    ("decision", pa.string()),
    ("state", pa.string()),
    ("position_m", pa.float64()),
    ("measured_w", pa.float64()),
    ("g_best_w", pa.float64()),
    ("x_best_m", pa.float64()),
    ("step_m", pa.float64()),
    ("inertia", pa.float64()),
    ("detail", pa.string()),
]


#: Event columns that may hold no value (written as null): the reading of a decision taken without
#: one, and the search state of the power bus's own events (brownout, restart, motor_undervoltage).
EVENT_OPTIONAL = ("measured_w", "g_best_w", "x_best_m", "step_m", "inertia")
