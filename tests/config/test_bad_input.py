"""Input a user can type (dates, huge integers, symlink loops) ends in one line and exit 2."""

from __future__ import annotations

import json
import os

import pytest
import yaml

from raccoonsim.cli import main
from raccoonsim.config.loading import load_scenario, scenario_from_dict
from _util import one_line_error

DEFAULT = "scenarios/crystal-cove-28d.yaml"


def _scenario(tmp_path, text: str, name: str = "s.yaml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# ---- dates ----------------------------------------------------------------------------------
@pytest.mark.parametrize("written, start", [
    ("2025-06-15", "2025-06-15"),
    ("2025-06-15 06:30:00", "2025-06-15T06:30:00"),
    ("2025-06-15T06:30:00Z", "2025-06-15T06:30:00+00:00"),
    ('"2025-06-15"', "2025-06-15"),
])
def test_unquoted_yaml_dates_are_accepted_and_round_trip(tmp_path, capsys, written, start):
    path = _scenario(tmp_path, f"simulation:\n  start: {written}\n  duration_days: 1\n")
    assert main(["validate", str(path)]) == 0, capsys.readouterr().err
    sc = load_scenario(path)
    assert sc.simulation.start == start
    # the resolved scenario, as saved (JSON) and as YAML, loads back to the same scenario
    saved = json.loads(json.dumps(sc.to_dict()))
    assert scenario_from_dict(saved) == sc
    again = _scenario(tmp_path, yaml.safe_dump(sc.to_dict()), "again.yaml")
    assert load_scenario(again) == sc


def test_set_takes_an_unquoted_date(capsys):
    assert main(["validate", DEFAULT, "--set", "simulation.start=2025-06-15"]) == 0, capsys.readouterr().err
    assert load_scenario(DEFAULT, ["simulation.start=2025-06-15"]).start_timestamp().day == 15


@pytest.mark.parametrize("value", ["01.05.2025", "01/06/2025", "June 1 2025", "20250601", "2025-6-1"])
def test_non_iso_dates_are_refused(capsys, value):
    assert main(["validate", DEFAULT, "--set", f"simulation.start={value!r}"]) == 2
    one_line_error(capsys.readouterr().err, "simulation.start", "ISO 8601")


@pytest.mark.parametrize("value", ["2026-02-30", "2025-13-01"])
def test_an_impossible_unquoted_date_is_a_located_line(tmp_path, capsys, value):
    path = _scenario(tmp_path, f"name: x\nsimulation:\n  start: {value}\n")
    assert main(["validate", str(path)]) == 2
    one_line_error(capsys.readouterr().err, str(path), "line 3", "invalid date")
    assert main(["validate", DEFAULT, "--set", f"simulation.start={value}"]) == 2
    one_line_error(capsys.readouterr().err, "simulation.start", "invalid date")


@pytest.mark.parametrize("value", ["0001-01-01", "1677-09-22", "9999-12-31", "'1000-01-01T00:00'"])
def test_years_outside_the_range_are_refused_by_validation(capsys, value):
    assert main(["validate", DEFAULT, "--set", f"simulation.start={value}"]) == 2
    one_line_error(capsys.readouterr().err, "simulation.start", "year must be from 1900 to 2199")


def test_a_start_in_the_dst_gap_is_refused(capsys):
    argv = ["validate", DEFAULT, "--set", "site.timezone=America/New_York", "--set",
            "simulation.start='2025-03-09T02:30'"]
    assert main(argv) == 2
    one_line_error(capsys.readouterr().err, "simulation.start", "does not exist in America/New_York")


def test_a_start_in_the_dst_fold_is_the_first_pass_daylight_time(capsys):
    sc = load_scenario(DEFAULT, ["site.timezone=America/New_York", "simulation.start='2025-11-02T01:30'"])
    ts = sc.start_timestamp()
    assert ts.utcoffset().total_seconds() == -4 * 3600  # EDT, the first 01:30
    assert main(["validate", DEFAULT, "--set", "site.timezone=America/New_York",
                 "--set", "simulation.start='2025-11-02T01:30'"]) == 0


@pytest.mark.parametrize("day", ["15.12.2025", "1000-01-01", "2025-02-30", "2025-06-01T10:00"])
def test_plot_field_day_is_an_iso_date_in_range(tmp_path, capsys, day):
    assert main(["plot", "field", DEFAULT, "--day", day, "-o", str(tmp_path / "f.png")]) == 2
    one_line_error(capsys.readouterr().err, "--day", "YYYY-MM-DD")
    assert not (tmp_path / "f.png").exists()


# ---- integers beyond Python's int-str conversion limit --------------------------------------
@pytest.mark.parametrize("digits", ["1" * 4301, "0x" + "f" * 4000])
def test_an_integer_of_over_4300_digits_is_one_line(tmp_path, capsys, digits):
    path = _scenario(tmp_path, f"name: x\nbattery:\n  capacity_ah: {digits}\n")
    assert main(["validate", str(path)]) == 2
    one_line_error(capsys.readouterr().err, str(path), "line 3", "more than 4300 digits")
    assert main(["validate", DEFAULT, "--set", f"seed={digits}"]) == 2
    one_line_error(capsys.readouterr().err, "--set", "seed", "more than 4300 digits")


def test_a_4300_digit_integer_is_read(tmp_path, capsys):
    path = _scenario(tmp_path, f"seed: {'9' * 4300}\n")
    assert main(["validate", str(path)]) in (0, 2)
    assert "internal error" not in capsys.readouterr().err


# ---- a symlink loop ---------------------------------------------------------------------------
@pytest.mark.parametrize("key, text", [
    ("weather.path", "weather:\n  model: file\n  path: {path}\n"),
    ("canopy.path", "wire:\n  anchor_a_xy_m: [0, 0]\n  anchor_b_xy_m: [30, 0]\n"
                    "canopy:\n  source: file\n  path: {path}\n"),
])
@pytest.mark.parametrize("relative", [False, True])
def test_a_path_in_a_symlink_loop_is_one_line(tmp_path, capsys, key, text, relative):
    os.symlink(tmp_path / "b", tmp_path / "a")
    os.symlink(tmp_path / "a", tmp_path / "b")
    path = _scenario(tmp_path, text.format(path="a" if relative else tmp_path / "a"))
    assert main(["validate", str(path)]) == 2
    one_line_error(capsys.readouterr().err, key, "loop of symbolic links")
    assert main(["validate", DEFAULT, "--set", f"{key}={tmp_path / 'a'}"] +
                (["--set", "weather.model=file"] if key == "weather.path" else
                 ["--set", "canopy.source=file", "--set", "wire.anchor_a_xy_m=[0, 0]",
                  "--set", "wire.anchor_b_xy_m=[30, 0]"])) == 2
    one_line_error(capsys.readouterr().err, key, "loop of symbolic links")


def test_a_sweeps_scenario_in_a_symlink_loop_is_one_line(tmp_path, capsys):
    os.symlink(tmp_path / "b", tmp_path / "a")
    os.symlink(tmp_path / "a", tmp_path / "b")
    sweep = _scenario(tmp_path, "scenario: a\ngrid:\n  seed: [0, 1]\n", "sweep.yaml")
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "-q"]) == 2
    one_line_error(capsys.readouterr().err, "scenario")
    assert not (tmp_path / "out").exists()


def test_a_yaml_date_in_a_text_key_is_its_iso_text(tmp_path, capsys):
    path = _scenario(tmp_path, "name: 2025-06-01\n")
    assert load_scenario(path).name == "2025-06-01"
    assert main(["validate", DEFAULT, "--set", "battery.capacity_ah=2025-06-01"]) == 2
    one_line_error(capsys.readouterr().err, "battery.capacity_ah", "'2025-06-01'")


def test_a_list_index_of_over_4300_digits_is_one_line(capsys):
    assert main(["validate", "scenarios/faults-week.yaml", "--set", f"faults.{'1' * 5000}.duration_h=1"]) == 2
    one_line_error(capsys.readouterr().err, "--set", "has no entry")
