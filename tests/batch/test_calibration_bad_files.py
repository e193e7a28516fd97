"""The deployer's bad files through ``raccoonsim calibrate``: a LAS with no ground returns, a PVGIS
file for another site than the scenario's, a log with positions off the wire. Each is one line
naming the file and the key, exit 2, and nothing written (``run`` is tested on the first two in
tests/environment/test_pointcloud.py and test_weather_sources.py)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import yaml

from raccoonsim.cli import main
from raccoonsim.environment import pointcloud as pc
from _util import one_line_error

ROOT = Path(__file__).resolve().parents[2]


def _log(path: Path, start: str, tz: str, positions=(1.0, 2.0, 3.0)) -> Path:
    t = pd.date_range(pd.Timestamp(f"{start} 11:00", tz=tz), periods=len(positions), freq="10min")
    pd.DataFrame({"time": t, "position_m": positions, "panel_power_w": 0.1}).to_csv(path, index=False)
    return path


def _no_ground_scenario(tmp_path: Path) -> Path:
    cloud = pc.read_point_cloud(ROOT / "scenarios" / "data" / "harvard-forest-lidar.laz")
    veg = ~cloud.is_ground
    bad = tmp_path / "no-ground.las"
    pc.write_point_cloud(bad, pc.PointCloud(cloud.x_m[veg], cloud.y_m[veg], cloud.z_m[veg], cloud.classification[veg]))
    data = yaml.safe_load((ROOT / "scenarios" / "harvard-forest-lidar-28d.yaml").read_text())
    data["canopy"]["path"] = str(bad)
    path = tmp_path / "lidar.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _calibrate_expect_2(tmp_path, capsys, scenario: Path, log: Path, *args: str) -> str:
    out = tmp_path / "cal"
    capsys.readouterr()
    assert main(["calibrate", str(scenario), str(log), "--out", str(out), *args]) == 2
    line = one_line_error(capsys.readouterr().err)
    assert not out.exists() and not list(tmp_path.glob(".cal.partial-*"))
    return line


def test_a_las_with_no_ground_returns(tmp_path, capsys):
    scenario = _no_ground_scenario(tmp_path)
    log = _log(tmp_path / "log.csv", "2025-09-08", "America/New_York")
    line = _calibrate_expect_2(tmp_path, capsys, scenario, log)
    assert "no-ground.las" in line and "canopy.path" in line and "no ground returns" in line


def test_a_pvgis_file_for_another_site(tmp_path, capsys):
    scenario = ROOT / "scenarios" / "hainich-pvgis-june-28d.yaml"
    log = _log(tmp_path / "log.csv", "2025-06-02", "Europe/Berlin")
    # the same file, the scenario moved 6 degrees south (to the Alps)
    line = _calibrate_expect_2(tmp_path, capsys, scenario, log, "--set", "site.latitude_deg=45.08")
    assert "hainich-pvgis-tmy.csv" in line and "weather.path" in line and "51.080" in line


@pytest.mark.parametrize("position, row", [(31.5, 2), (-0.5, 1)])
def test_a_log_with_positions_off_the_wire(tmp_path, capsys, position, row):
    scenario = ROOT / "scenarios" / "hainich-pvgis-june-28d.yaml"
    positions = [1.0, position, 2.0] if row == 2 else [position, 1.0, 2.0]
    log = _log(tmp_path / "log.csv", "2025-06-02", "Europe/Berlin", positions)
    line = _calibrate_expect_2(tmp_path, capsys, scenario, log)
    assert f"{log}: position_m: row {row}: {position:g} m is off the wire" in line
