"""The schema: docs in step with the code, overrides, shipped scenarios."""

from __future__ import annotations

from pathlib import Path

import pytest

from raccoonsim.errors import ScenarioError
from raccoonsim.schema.docs import scenario_docs_markdown
from raccoonsim.config.loading import load_scenario, parse_override
from raccoonsim.schema.scenario import Scenario, field_model

ROOT = Path(__file__).resolve().parents[2]

REQUIRED_KEYS = [
    "site.latitude_deg", "site.longitude_deg", "site.altitude_m", "site.timezone", "simulation.start",
    "simulation.duration_days", "simulation.step_s", "wire.length_m", "canopy.source", "panel.peak_power_w",
    "battery.capacity_ah", "battery.initial_soc", "battery.v_max", "battery.v_min", "loads.logic_w",
    "policy.kind", "policy.power_threshold_w", "policy.drop_fraction", "policy.initial_step_m",
    "policy.reinit_step_m", "policy.damping", "policy.wait_s", "policy.check_period_s",
]


def _all_keys(model=Scenario, prefix=""):
    for name, info in model.model_fields.items():
        sub = field_model(model, name)
        if sub is None:
            yield prefix + name, info
        else:
            yield from _all_keys(sub, f"{prefix}{name}.")


def test_docs_are_generated_from_the_schema():
    committed = (ROOT / "docs" / "scenario.md").read_text()
    assert committed == scenario_docs_markdown(), "run: python -m raccoonsim.schema.docs > docs/scenario.md"


def test_every_key_has_meaning_unit_and_source():
    keys = dict(_all_keys())
    for k in REQUIRED_KEYS:
        assert k in keys, k
    for k, info in keys.items():
        assert info.description, k
        extra = info.json_schema_extra or {}
        assert extra.get("unit") and extra.get("source"), k


def test_paper_defaults():
    sc = Scenario()
    assert (sc.battery.v_max, sc.battery.v_min) == (8.2, 4.0)
    assert sc.policy.power_threshold_w == 0.05 and sc.policy.drop_fraction == 0.2
    assert (sc.policy.initial_step_m, sc.policy.reinit_step_m, sc.policy.wait_s) == (7.8, 2.25, 0.05)
    assert sc.simulation.step_s == 60 and sc.robot.gear_ratio == 28
    assert sc.robot.speed_m_s == pytest.approx(1 / 60)
    assert sc.converters.boost_efficiency == 0.9 and sc.converters.buck_boost_efficiency == 0.9


def test_override_values_are_parsed_as_yaml():
    assert parse_override("battery.capacity_ah=4") == ("battery.capacity_ah", 4)
    assert parse_override("name=two words") == ("name", "two words")
    assert parse_override("canopy.source=none") == ("canopy.source", "none")
    sc = load_scenario(ROOT / "scenarios" / "crystal-cove-28d.yaml",
                       ["battery.capacity_ah=4", "canopy.source=none"], days=3)
    assert sc.battery.capacity_ah == 4.0 and sc.canopy.source == "none"
    assert sc.simulation.duration_days == 3


def test_override_errors_name_the_command_line():
    with pytest.raises(ScenarioError) as e:
        load_scenario(ROOT / "scenarios" / "crystal-cove-28d.yaml", ["battery.initial_soc=2"])
    assert "--set" in e.value.source and e.value.key == "battery.initial_soc"
    with pytest.raises(ScenarioError) as e:
        load_scenario(ROOT / "scenarios" / "crystal-cove-28d.yaml", ["wire.lenght_m=3"])
    assert e.value.key == "wire.lenght_m" and "unknown key" in e.value.message


def test_start_is_local_time_at_the_site():
    sc = Scenario.model_validate({"simulation": {"start": "2025-06-01"}})
    ts = sc.start_timestamp()
    assert str(ts.tz) == "America/Los_Angeles" and ts.hour == 0
    assert ts.tz_convert("UTC").hour == 7  # PDT is UTC-7


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_scenarios_validate(path):
    sc = load_scenario(path)
    assert sc.name


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_scenarios_run_two_days_and_balance(path):
    import raccoonsim

    sc = load_scenario(path, ["simulation.step_s=300"], days=2)
    s = raccoonsim.run(sc).summary
    assert s["sim_days"] == pytest.approx(2.0)
    assert s["harvested_wh"] > 0
    assert abs(s["energy_balance_error_wh"]) < 1e-3 * max(s["harvested_wh"], 1.0)


def test_file_paths_resolve_against_the_scenario_file_and_set_against_the_cwd(tmp_path, monkeypatch):
    import shutil

    import pvlib

    tmy = Path(pvlib.__file__).parent / "data" / "723170TYA.CSV"
    (tmp_path / "deploy" / "wx").mkdir(parents=True)
    shutil.copy(tmy, tmp_path / "deploy" / "wx" / "site.csv")
    yml = tmp_path / "deploy" / "s.yaml"
    yml.write_text("weather: {model: file, path: wx/site.csv}\nsite: {latitude_deg: 36.1, longitude_deg: -79.95}\n")
    monkeypatch.chdir(tmp_path)
    sc = load_scenario(yml)
    assert Path(sc.weather.path) == (tmp_path / "deploy" / "wx" / "site.csv").resolve()
    # from the command line a relative path is the user's, relative to where they stand
    sc = load_scenario(yml, ["weather.path=deploy/wx/site.csv"])
    assert Path(sc.weather.path) == (tmp_path / "deploy" / "wx" / "site.csv").resolve()
    with pytest.raises(ScenarioError) as e:
        load_scenario(yml, ["weather.path=wx/site.csv"])  # not there from the cwd
    assert e.value.key == "weather.path" and "no such weather file" in e.value.message
    # pvlib's own sample files by name
    sc = load_scenario(yml, ["weather.path=pvlib:723170TYA.CSV"])
    assert Path(sc.weather.path) == tmy


def test_file_sources_need_their_paths():
    with pytest.raises(ScenarioError) as e:
        load_scenario(ROOT / "scenarios" / "crystal-cove-28d.yaml", ["weather.model=file"])
    assert e.value.key == "weather.path"
    with pytest.raises(ScenarioError) as e:
        load_scenario(ROOT / "scenarios" / "crystal-cove-28d.yaml", ["canopy.source=file"])
    assert e.value.key == "canopy.path"


def test_clouds_transition_matrix_is_checked():
    with pytest.raises(ScenarioError) as e:
        load_scenario(ROOT / "scenarios" / "crystal-cove-28d.yaml",
                      ["weather.clouds.transition_per_hour=[[0.5, 0.5, 0.1], [0, 1, 0], [0, 0, 1]]"])
    assert e.value.key == "weather.clouds.transition_per_hour" and "sum to 1" in e.value.message
    with pytest.raises(ScenarioError) as e:
        load_scenario(ROOT / "scenarios" / "crystal-cove-28d.yaml", ["weather.clouds.transition_per_hour=[[1]]"])
    assert "3 x 3" in e.value.message


# ---- found by tests/config/test_fuzz.py ----------------------------------------------------------------
GREENSBORO = ROOT / "scenarios" / "greensboro-deciduous-year.yaml"


@pytest.mark.parametrize("setting, key", [
    ("sensor.pga_gain=yes", "sensor.pga_gain"),  # was gain 1
    ("battery.capacity_ah=true", "battery.capacity_ah"),  # was 1 Ah
    ("policy.max_iterations=on", "policy.max_iterations"),
    ("converters.boost_curve=[[0.05, 0.7], [true, 0.9]]", "converters.boost_curve"),
    ("name=no", "name"),
])
def test_a_boolean_is_never_read_as_a_number(setting, key):
    with pytest.raises(ScenarioError) as e:
        load_scenario(ROOT / "scenarios" / "crystal-cove-28d.yaml", [setting])
    assert e.value.key == key and "boolean" in e.value.message


@pytest.mark.parametrize("setting, key", [
    ("wire.anchor_a_xy_m=[.nan, 3995978.0]", "wire.anchor_a_xy_m.0"),  # was blamed on wire.length_m
    ("wire.anchor_b_xy_m=[595036.0, .inf]", "wire.anchor_b_xy_m.1"),
    ("wire.height_a_m=.nan", "wire.height_a_m"),  # was blamed on wire.length_m
    ("wire.anchor_b_xy_m=[true, 3995996.0]", "wire.anchor_b_xy_m"),
])
def test_a_bad_anchor_or_height_is_blamed_on_itself_not_on_the_length(setting, key):
    with pytest.raises(ScenarioError) as e:
        load_scenario(GREENSBORO, [setting])
    assert e.value.key == key and "(from --set)" in e.value.source


@pytest.mark.parametrize("setting, key", [
    ("wire.length_m=.nan", "wire.length_m"),  # was silently replaced by the anchors' 30 m
    ("wire.azimuth_deg=.inf", "wire.azimuth_deg"),  # was silently replaced by the anchors' 53.1 deg
    ("wire.azimuth_deg=true", "wire.azimuth_deg"),  # was "azimuth_deg = 1 disagrees with the anchors"
])
def test_a_bad_length_or_azimuth_beside_anchors_is_reported_not_replaced(setting, key):
    with pytest.raises(ScenarioError) as e:
        load_scenario(GREENSBORO, [setting])
    assert e.value.key == key


def test_anchors_too_far_apart_name_the_wire_and_the_limit():
    with pytest.raises(ScenarioError) as e:
        load_scenario(GREENSBORO, ["wire.anchor_a_xy_m=[-1.0e+308, 0]", "wire.anchor_b_xy_m=[1.0e+308, 0]"])
    assert e.value.key == "wire" and "at most 1000" in e.value.message and "(from --set)" in e.value.source
    with pytest.raises(ScenarioError) as e:  # 1.5 km apart: beyond the longest wire
        load_scenario(GREENSBORO, ["wire.anchor_b_xy_m=[596512.0, 3995978.0]"])
    assert e.value.key == "wire" and "1500 m long" in e.value.message


def test_an_anchor_error_from_the_command_line_blames_the_command_line():
    with pytest.raises(ScenarioError) as e:  # 5 cm from anchor A
        load_scenario(GREENSBORO, ["wire.anchor_b_xy_m=[595012.05, 3995978.0]"])
    assert e.value.key == "wire" and "less than 0.1 m apart" in e.value.message
    assert e.value.source.endswith("(from --set)")
