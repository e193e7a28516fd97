"""The Python API a notebook user calls: ``raccoonsim.run`` on a path, a mapping or a Scenario, with
days and overrides; its frames equal the Parquet files; ``load_scenario`` of a mapping;
``compare``, ``sweep`` and ``size`` answering with DataFrames."""

from __future__ import annotations

import inspect
from pathlib import Path

import pandas as pd
import pytest
import yaml

import raccoonsim
from raccoonsim.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "scenarios" / "crystal-cove-28d.yaml"


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """The same half day run twice: in memory, and written to a directory."""
    out = tmp_path_factory.mktemp("api") / "run"
    written = raccoonsim.run(str(DEFAULT), days=0.5, out=out)
    memory = raccoonsim.run(DEFAULT, days=0.5)
    return written, memory


def test_run_takes_a_path_and_days_and_writes_nothing_without_out(pair, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = raccoonsim.run(DEFAULT, days=0.25)
    assert res.out_dir is None and list(tmp_path.iterdir()) == []
    assert res.summary["sim_days"] == pytest.approx(0.25)
    assert res.scenario.simulation.duration_days == 0.25
    written, _ = pair
    assert written.summary["name"] == "crystal-cove-28d"
    assert (written.out_dir / "summary.json").is_file()


def test_in_memory_frames_equal_the_parquet_files(pair):
    written, memory = pair
    for name in ("timeseries", "events"):
        from_file = pd.read_parquet(written.out_dir / f"{name}.parquet").set_index("time")
        in_memory = memory.tables.frame(name)  # built from the day columns, not read back
        pd.testing.assert_frame_equal(in_memory, from_file)
        pd.testing.assert_frame_equal(getattr(memory, name), from_file)
        pd.testing.assert_frame_equal(getattr(written, name), from_file)
    ts = memory.timeseries
    assert isinstance(ts.index, pd.DatetimeIndex) and str(ts.index.tz) == "America/Los_Angeles"
    assert len(ts) == 720 and len(memory.events) > 0
    assert memory.summary["harvested_wh"] == written.summary["harvested_wh"]


def test_field_is_the_runs_power_field_over_time_and_position(pair):
    _, memory = pair
    field = memory.field
    assert field.dims == ("time", "position_m")
    assert field.shape == (len(memory.timeseries), len(field.position_m))
    assert field.indexes["time"].equals(memory.timeseries.index)
    assert float(field.position_m[-1]) == pytest.approx(memory.scenario.wire.length_m)
    assert float(field.max()) > 0 and float(field.min()) >= 0
    assert "sun_elevation_deg" in field.coords


def test_run_takes_overrides_as_a_mapping_or_as_set_strings():
    a = raccoonsim.run(DEFAULT, days=0.25, overrides={"battery.capacity_ah": 3, "policy.kind": "stationary"})
    b = raccoonsim.run(DEFAULT, days=0.25, overrides=["battery.capacity_ah=3", "policy.kind=stationary"])
    assert a.scenario.battery.capacity_ah == 3 and a.summary["policy"] == "stationary"
    assert a.summary["stored_start_wh"] == b.summary["stored_start_wh"]
    assert a.summary["harvested_wh"] == b.summary["harvested_wh"]
    assert a.summary["distance_m"] == 0


def test_run_takes_a_mapping_and_a_scenario_the_same_as_the_file():
    data = yaml.safe_load(DEFAULT.read_text())
    from_dict = raccoonsim.run(data, days=0.25)
    sc = raccoonsim.load_scenario(DEFAULT, days=0.25)
    from_sc = raccoonsim.run(sc)
    from_file = raccoonsim.run(DEFAULT, days=0.25)
    for res in (from_dict, from_sc):
        pd.testing.assert_frame_equal(res.timeseries, from_file.timeseries)
    assert raccoonsim.run(sc, days=0.1).summary["sim_days"] == pytest.approx(0.1)


def test_the_old_keywords_still_work(tmp_path):
    sc = raccoonsim.load_scenario(DEFAULT, days=0.25)
    seen = []
    res = raccoonsim.run(sc, out_dir=tmp_path / "r", source=str(DEFAULT), progress=lambda d, n: seen.append((d, n)))
    assert res.out_dir == tmp_path / "r" and (tmp_path / "r" / "timeseries.parquet").is_file()
    assert seen == [(1, 1)]
    with pytest.raises(TypeError):
        raccoonsim.run(sc, out=tmp_path / "a", out_dir=tmp_path / "b")
    params = inspect.signature(raccoonsim.run).parameters
    assert list(params)[:4] == ["scenario", "days", "overrides", "out"]


def test_load_scenario_takes_a_mapping():
    data = yaml.safe_load(DEFAULT.read_text())
    sc = raccoonsim.load_scenario(data, overrides={"battery.capacity_ah": 2.5}, days=3)
    assert sc == raccoonsim.load_scenario(DEFAULT, ["battery.capacity_ah=2.5"], days=3)
    assert yaml.safe_load(DEFAULT.read_text()) == data  # the mapping given is not changed
    assert raccoonsim.load_scenario({}).name  # every default
    with pytest.raises(ScenarioError, match="battery.capacity_ah"):
        raccoonsim.load_scenario(data, {"battery.capacity_ah": -1})
    with pytest.raises(ScenarioError, match="unknown key"):
        raccoonsim.load_scenario(data, ["battery.nope=1"])


def test_compare_takes_a_path_and_returns_a_dataframe():
    df = raccoonsim.compare(DEFAULT, ["paper_sts", "stationary"], days=0.25)
    assert isinstance(df, pd.DataFrame)
    assert list(df.policy) == ["paper_sts", "stationary"]
    assert df.loc[df.policy == "stationary", "distance_m"].iloc[0] == 0


def test_sweep_and_size_answer_with_dataframes():
    assert raccoonsim.sweep is raccoonsim.run_sweep
    from raccoonsim.batch.sizing import SizeResult

    r = SizeResult(key="battery.capacity_ah", lo=1, hi=4, status="found", value=2, summary={}, fail_value=1.5,
                   fail_summary={}, tol=0.5, rounds=2, runs=3, workers=1,
                   history=[(1, False, 0.1), (4, True, 0.8), (2, True, 0.5)])
    assert list(r.probes.value) == [1, 2, 4] and list(r.probes.columns) == ["value", "passed", "min_soc"]
