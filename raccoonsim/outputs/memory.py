"""A run's rows kept in memory: the tables ``timeseries.parquet`` and ``events.parquet`` would hold.

:class:`MemoryTables` takes each simulated day's columns and events, as the engine hands them to
:class:`raccoonsim.outputs.writer.RunWriter` (its ``on_day`` callback), and keeps them as they are;
the Arrow tables, and from them the pandas frames, are built on first use with the writer's own
column lists and event conversion (:func:`raccoonsim.outputs.writer.events_table`), so the frames
equal the files read back with ``pandas.read_parquet`` (indexed by ``time``).
"""

from __future__ import annotations

from typing import Any

import pandas as pd
import pyarrow as pa

from ..power.columns import EVENT_COLUMNS, TIMESERIES_COLUMNS
from .writer import check_timeseries, events_table


def table_schema(columns: list[tuple[str, pa.DataType]], tz: str) -> pa.Schema:
    """The schema of a run's Parquet file without its provenance: ``time`` (tz-aware), then ``columns``."""
    return pa.schema([pa.field("time", pa.timestamp("ns", tz=tz))] + [pa.field(n, t) for n, t in columns])


class MemoryTables:
    """The rows of a run, day by day, as the writer would write them.

    Parameters
    ----------
    tz : str
        The site's time zone (of the ``time`` column).
    start : pandas.Timestamp
        The run's start (events' times from their ``t_s``).
    """

    def __init__(self, tz: str, start: Any):
        self.start = start
        self.ts_schema = table_schema(TIMESERIES_COLUMNS, tz)
        self.ev_schema = table_schema(EVENT_COLUMNS, tz)
        self.days: list[dict[str, Any]] = []
        self.events: list[dict[str, Any]] = []
        self._frames: dict[str, pd.DataFrame] = {}

    def on_day(self, day: int, columns: dict[str, Any], events: list[dict[str, Any]]) -> None:
        """Keep one day (the engine's ``on_day``: the day's columns and the events since the last)."""
        self.days.append(columns)
        self.events.extend(events)

    def add_events(self, events: list[dict[str, Any]]) -> None:
        """Events after the last day's rows (the run's end)."""
        self.events.extend(events)

    def timeseries_table(self) -> pa.Table:
        """One row per grid step (a NaN or infinity is :class:`raccoonsim.outputs.writer.OutputError`, as in the file)."""
        tables = []
        for columns in self.days:
            check_timeseries(columns)
            data = {f.name: columns[f.name] for f in self.ts_schema}
            data["time"] = pa.array(columns["time"], type=self.ts_schema.field("time").type)
            tables.append(pa.Table.from_pydict(data, schema=self.ts_schema))
        return pa.concat_tables(tables) if tables else self.ts_schema.empty_table()

    def events_table(self) -> pa.Table:
        """One row per decision, as in ``events.parquet``."""
        if not self.events:
            return self.ev_schema.empty_table()
        return events_table(self.events, self.ev_schema, self.start)

    def frame(self, name: str) -> pd.DataFrame:
        """``"timeseries"`` or ``"events"`` as a pandas frame indexed by its tz-aware ``time`` (built once)."""
        if name not in self._frames:
            table = self.timeseries_table() if name == "timeseries" else self.events_table()
            self._frames[name] = table.to_pandas().set_index("time")
        return self._frames[name]
