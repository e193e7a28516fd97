"""A panel whose current the INA219 cannot carry is refused up front, naming the key; the same
panel with a shunt sized for it runs and closes its balance (it used to end in an internal error
of the deferred integration: the shunt's I^2 R exceeded the panel's power)."""

from __future__ import annotations

import json

from _util import one_line_error

from raccoonsim.cli import main

DEFAULT = "scenarios/crystal-cove-28d.yaml"


def test_a_panel_beyond_the_sensors_range_is_refused_naming_the_key(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["run", DEFAULT, "--days", "1", "--out", str(out), "--no-plot", "--set", "panel.peak_power_w=1000"])
    assert rc == 2
    line = one_line_error(capsys.readouterr().err, "panel.peak_power_w", "INA219", "sensor.shunt_ohm")
    assert "168 A" in line and "3.2 A" in line
    assert not out.exists() and not (tmp_path / "run.partial").exists()


def test_the_same_panel_with_a_shunt_sized_for_it_runs(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["run", DEFAULT, "--days", "1", "--out", str(out), "--no-plot", "--set", "panel.peak_power_w=1000",
               "--set", "sensor.shunt_ohm=0.001", "--set", "mppt.model=ideal"])
    assert rc == 0, capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert s["complete"] and abs(s["energy_balance_error_wh"]) <= 1e-9 * s["harvested_wh"]
    assert s["curtailed_wh"] > 0  # a 1000 W panel on a 2 Ah pack: the charge is limited


def test_a_panel_within_range_is_not_refused(tmp_path):
    assert main(["validate", DEFAULT, "--set", "panel.peak_power_w=15"]) == 0
