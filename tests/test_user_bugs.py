"""What a new user met: each bug through the command line or the API, where the user meets it."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml

from raccoonsim.cli import main

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = str(ROOT / "scenarios" / "crystal-cove-28d.yaml")
GREENSBORO = str(ROOT / "scenarios" / "greensboro-deciduous-year.yaml")


# ---- canopy.leaf_area_index: the resolved scenario must load again ----------------------------
def test_compare_runs_a_scenario_with_a_leaf_area_index(tmp_path, capsys):
    assert main(["compare", GREENSBORO, "--days", "1", "--policies", "stationary", "--out", str(tmp_path / "c")]) == 0


def test_the_resolved_scenario_in_summary_json_validates_as_yaml(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", DEFAULT, "--days", "1", "-q", "--no-plot", "--out", str(out),
                 "--set", "canopy.leaf_area_index=2.5"]) == 0
    resolved = json.loads((out / "summary.json").read_text())["provenance"]["scenario"]
    back = tmp_path / "back.yaml"
    back.write_text(yaml.safe_dump(resolved))
    assert main(["validate", str(back)]) == 0


# ---- a CSV weather file in another spelling ----------------------------------------------------
def _weather_case(tmp_path: Path, header: list[str], sep: str) -> Path:
    labels = pd.date_range("2025-05-30 01:00", "2025-06-04 00:00", freq="h")
    ghi = [max(0.0, 800.0 * (1 - abs(t.hour - 12) / 7)) for t in labels]
    rows = [sep.join(header)] + [sep.join([t.strftime("%Y-%m-%d %H:%M"), f"{g:.1f}"]) for t, g in zip(labels, ghi)]
    (tmp_path / "w.csv").write_text("\n".join(rows) + "\n")
    yml = tmp_path / "s.yaml"
    yml.write_text("site: {latitude_deg: 36.1, longitude_deg: -79.95, altitude_m: 273, timezone: Etc/GMT+5}\n"
                   "simulation: {start: '2025-06-01', step_s: 600, duration_days: 1}\ncanopy: {source: none}\n"
                   "weather: {model: file, path: w.csv, csv_timezone: Etc/GMT+5}\n")
    return yml


@pytest.mark.parametrize("header,sep", [(["timestamp", "GHI"], ","), (["Time", "ghi"], ";"),
                                        (["DateTime", "Ghi"], "\t")])
def test_a_weather_csv_in_common_spellings_is_read(tmp_path, capsys, header, sep):
    assert main(["validate", str(_weather_case(tmp_path, header, sep))]) == 0, capsys.readouterr().err


def test_a_weather_csv_without_ghi_names_the_columns_it_has(tmp_path, capsys):
    assert main(["validate", str(_weather_case(tmp_path, ["when", "irradiance"], ","))]) == 2
    err = capsys.readouterr().err
    assert "found: when, irradiance" in err and "'time'" in err
