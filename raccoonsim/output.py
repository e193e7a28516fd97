"""Run outputs: ``timeseries.parquet``, ``events.parquet`` and ``summary.json``.

Parquet files are written with pyarrow as the run goes, one row group per simulated day
(events too), so memory does not grow with the run's length and an interrupted run keeps
every day already simulated: on any exit the writers are closed, which writes the footers.
Every file carries its provenance (resolved scenario, package version, git revision, seed)
in the Parquet schema metadata under the key ``raccoonsim`` and in ``summary.json``.
"""

from __future__ import annotations

import json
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
        data = {f.name: columns[f.name] for f in self.ts_schema}
        data["time"] = pa.array(columns["time"], type=self.ts_schema.field("time").type)
        table = pa.Table.from_pydict(data, schema=self.ts_schema)
        self._ts.write_table(table)
        self.rows_written += table.num_rows
        if events:
            ev = pa.Table.from_pylist(events, schema=self.ev_schema)
            self._ev.write_table(ev)
            self.events_written += ev.num_rows

    def write_events(self, events: list[dict[str, Any]]) -> None:
        """Events after the last day's rows (e.g. a fault applied at the run's end)."""
        if events:
            ev = pa.Table.from_pylist(events, schema=self.ev_schema)
            self._ev.write_table(ev)
            self.events_written += ev.num_rows

    def close(self, summary: dict[str, Any] | None) -> None:
        self._ts.close()
        self._ev.close()
        if summary is not None:
            write_json_atomic(self.out_dir / "summary.json", {**summary, "provenance": self.meta})


def write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False, default=_json_default) + "\n", encoding="utf-8")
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
