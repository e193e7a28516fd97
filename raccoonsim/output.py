"""Run outputs: ``timeseries.parquet``, ``events.parquet`` and ``summary.json``.

Parquet files are written with pyarrow as the run goes, one row group per simulated day
(events too), so memory does not grow with the run's length and an interrupted run keeps
every day already simulated: on any exit the writers are closed, which writes the footers.
Every file carries its provenance (resolved scenario, package version, git revision, seed)
in the Parquet schema metadata under the key ``raccoonsim`` and in ``summary.json``.

Numeric guard: no NaN or infinity is ever written. A time-series float column, an event's
``t_s`` or ``position_m``, or a number of a completed run's summary that is not finite raises
:class:`OutputError` (a bug in the simulation, not bad input) before anything of it is
written. The event columns of :data:`EVENT_OPTIONAL` may have no value (a bus event has no
reading and no search state): NaN there is written as Parquet null, infinity is refused.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ._version import __version__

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
]


#: Event columns that may hold no value (written as null): the reading of a decision taken without
#: one, and the search state of the power bus's own events (brownout, restart, motor_undervoltage).
EVENT_OPTIONAL = ("measured_w", "g_best_w", "x_best_m", "step_m", "inertia")


class OutputError(RuntimeError):
    """A value the writer refuses to write (NaN or infinity): a bug in the simulation, not bad input."""


def _first_bad(values: Any) -> int | None:
    bad = ~np.isfinite(np.asarray(values, dtype=float))
    return int(np.argmax(bad)) if bad.any() else None


def check_timeseries(columns: dict[str, Any]) -> None:
    """Every float column of a day's time series is finite, or :class:`OutputError`."""
    t = np.asarray(columns["t_s"], dtype=float)
    for name, typ in TIMESERIES_COLUMNS:
        if not pa.types.is_floating(typ):
            continue
        i = _first_bad(columns[name])
        if i is not None:
            when = f"t_s = {t[i]:.6g}" if np.isfinite(t[i]) else f"row {i}"
            raise OutputError(f"timeseries column {name} is {float(np.asarray(columns[name])[i])} "
                              f"at {when}; a run never writes NaN or infinity")


def clean_events(events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The day's event rows with "no value" (NaN) as None; non-finite anything else is :class:`OutputError`."""
    out = []
    for row in events:
        row = dict(row)
        for name, typ in EVENT_COLUMNS:
            if not pa.types.is_floating(typ):
                continue
            v = math.nan if row.get(name) is None else float(row[name])
            if name in EVENT_OPTIONAL and np.isnan(v):
                row[name] = None
            elif not np.isfinite(v):
                raise OutputError(f"events column {name} is {v} in the {row.get('decision')!r} "
                                  f"row at t_s = {row.get('t_s')}; a run never writes NaN or infinity")
        out.append(row)
    return out


def check_summary(summary: dict[str, Any]) -> None:
    """Every number of a completed run's summary is finite, or :class:`OutputError`."""
    for key, v in summary.items():
        if key == "provenance" or isinstance(v, (bool, np.bool_, str)) or v is None:
            continue
        if isinstance(v, (int, float, np.integer, np.floating)) and not np.isfinite(float(v)):
            raise OutputError(f"summary {key} is {float(v)}; a run never writes NaN or infinity")


def _nulls_for_non_finite(summary: dict[str, Any]) -> dict[str, Any]:
    """An interrupted run's summary: a quantity that could not be computed yet is null, not NaN."""
    return {k: (None if isinstance(v, (float, np.floating)) and not np.isfinite(v) else v)
            for k, v in summary.items()}


def git_revision() -> str | None:
    """The source tree's git revision, if the package runs from a checkout."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    rev = out.stdout.strip()
    return rev if out.returncode == 0 and rev else None


def input_files(scenario: dict[str, Any]) -> dict[str, dict[str, str]]:
    """The input files a scenario reads (weather, canopy), each with its SHA-256."""
    import hashlib

    out = {}
    for section, key, used in (("weather", "path", scenario.get("weather", {}).get("model") == "file"),
                               ("canopy", "path", scenario.get("canopy", {}).get("source") == "file")):
        path = scenario.get(section, {}).get(key)
        if not used or not path:
            continue
        try:
            digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        except OSError:
            digest = "unreadable"
        out[f"{section}.{key}"] = {"path": str(path), "sha256": digest}
    return out


def provenance(scenario: dict[str, Any], source: str | None) -> dict[str, Any]:
    return {"raccoonsim_version": __version__, "git_revision": git_revision(), "seed": scenario.get("seed"),
            "scenario_file": source, "input_files": input_files(scenario), "scenario": scenario}


def _schema(columns: list[tuple[str, pa.DataType]], tz: str, meta: dict[str, Any]) -> pa.Schema:
    fields = [pa.field("time", pa.timestamp("ns", tz=tz))] + [pa.field(n, t) for n, t in columns]
    return pa.schema(fields, metadata={"raccoonsim": json.dumps(meta)})


class RunWriter:
    """Streams a run's rows to Parquet, a row group per simulated day."""

    def __init__(self, out_dir: Path, tz: str, meta: dict[str, Any]):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.meta = meta
        self.ts_schema = _schema(TIMESERIES_COLUMNS, tz, meta)
        self.ev_schema = _schema(EVENT_COLUMNS, tz, meta)
        self._ts = pq.ParquetWriter(self.out_dir / "timeseries.parquet", self.ts_schema)
        self._ev = pq.ParquetWriter(self.out_dir / "events.parquet", self.ev_schema)
        self.rows_written = 0
        self.events_written = 0

    def write_day(self, columns: dict[str, np.ndarray], events: list[dict[str, Any]]) -> None:
        """Write one day; a NaN or infinity anywhere it must not be raises :class:`OutputError` first."""
        check_timeseries(columns)
        rows = clean_events(events)
        data = {f.name: columns[f.name] for f in self.ts_schema}
        data["time"] = pa.array(columns["time"], type=self.ts_schema.field("time").type)
        table = pa.Table.from_pydict(data, schema=self.ts_schema)
        self._ts.write_table(table)
        self.rows_written += table.num_rows
        if rows:
            ev = pa.Table.from_pylist(rows, schema=self.ev_schema)
            self._ev.write_table(ev)
            self.events_written += ev.num_rows

    def write_events(self, events: list[dict[str, Any]]) -> None:
        """Events after the last day's rows (e.g. a fault applied at the run's end)."""
        if events:
            ev = pa.Table.from_pylist(events, schema=self.ev_schema)
            self._ev.write_table(ev)
            self.events_written += ev.num_rows

    def close(self, summary: dict[str, Any] | None) -> None:
        """Close the Parquet files and write ``summary.json``: a completed run's must be all finite."""
        self._ts.close()
        self._ev.close()
        if summary is not None:
            if summary.get("complete", True):
                check_summary(summary)
            else:
                summary = _nulls_for_non_finite(summary)
            write_json_atomic(self.out_dir / "summary.json", {**summary, "provenance": self.meta})


def write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    text = json.dumps(data, indent=2, sort_keys=False, default=_json_default, allow_nan=False)  # strict JSON
    tmp.write_text(text + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The provenance stored in a raccoonsim Parquet file."""
    md = pq.read_schema(path).metadata or {}
    return json.loads(md[b"raccoonsim"])
