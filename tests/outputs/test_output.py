"""Parquet schema, metadata, row groups; the summary; an interrupted run keeps its days."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

import raccoonsim
from raccoonsim.outputs.writer import read_metadata

TS_REQUIRED = ["time", "position_m", "pv_power_w", "harvested_power_w", "load_power_w", "motor_power_w",
               "battery_voltage_v", "soc", "state"]
EV_REQUIRED = ["time", "state", "position_m", "measured_w", "g_best_w", "x_best_m", "step_m", "inertia"]
SUMMARY_REQUIRED = ["harvested_wh", "consumed_wh", "motor_wh", "min_soc", "min_voltage_v", "final_soc",
                    "distance_m", "energy_positive", "sim_days", "wall_s", "energy_balance_error_wh"]


def test_timeseries_schema_rows_and_row_groups(sts_run):
    sc, res = sts_run
    f = pq.ParquetFile(res.out_dir / "timeseries.parquet")
    names = f.schema_arrow.names
    for col in TS_REQUIRED:
        assert col in names
    assert f.metadata.num_rows == 28 * 1440
    assert f.metadata.num_row_groups == 28  # one per simulated day
    assert str(f.schema_arrow.field("time").type) == "timestamp[ns, tz=America/Los_Angeles]"
    ts = pd.read_parquet(res.out_dir / "timeseries.parquet", columns=["time", "state"])
    assert ts["time"].iloc[0] == pd.Timestamp("2025-06-01 00:00", tz="America/Los_Angeles")
    assert (ts["time"].diff().dropna() == pd.Timedelta(seconds=60)).all()
    assert set(ts["state"]) <= {"startup", "sleep", "hold", "search", "return", "brownout", "restart"}
    assert {"sleep", "hold", "search"} <= set(ts["state"])


def test_events_one_row_per_decision(sts_run):
    _, res = sts_run
    ev = pd.read_parquet(res.out_dir / "events.parquet")
    for col in EV_REQUIRED:
        assert col in ev.columns
    assert ev["time"].is_monotonic_increasing
    # every search starts, and every search that starts converges
    starts = (ev["decision"] == "search_start").sum()
    assert starts >= 28
    assert (ev["decision"] == "converged").sum() == starts
    # the first search of the run uses the paper's initial step, later ones on condition A the finer one
    first = ev[ev["decision"] == "search_start"].iloc[0]
    assert first["step_m"] == pytest.approx(7.8)
    assert 2.25 in set(ev.loc[ev["decision"] == "search_start", "step_m"].round(6))


def test_events_trace_the_whole_path(sts_run):
    # every move ends in a decision row, so the decision positions add up to the distance
    # the power bus integrated on its own
    _, res = sts_run
    ev = pd.read_parquet(res.out_dir / "events.parquet")
    assert ev["position_m"].diff().abs().sum() == pytest.approx(res.summary["distance_m"], rel=1e-9)


def test_provenance_in_parquet_and_summary(sts_run):
    sc, res = sts_run
    for name in ("timeseries.parquet", "events.parquet"):
        meta = read_metadata(res.out_dir / name)
        assert meta["raccoonsim_version"] == raccoonsim.__version__
        assert meta["seed"] == sc.seed
        assert meta["scenario"] == sc.to_dict()
        # the resolved scenario rebuilds the same scenario
        assert raccoonsim.Scenario.model_validate(meta["scenario"]) == sc
    summary = json.loads((res.out_dir / "summary.json").read_text())
    for key in SUMMARY_REQUIRED:
        assert key in summary
    assert summary["provenance"]["scenario"]["battery"]["capacity_ah"] == sc.battery.capacity_ah
    assert summary["provenance"]["raccoonsim_version"] == raccoonsim.__version__


def test_interrupted_run_keeps_the_days_already_simulated(tmp_path):
    sc = raccoonsim.load_scenario("scenarios/crystal-cove-28d.yaml", ["simulation.duration_days=6"])

    def stop_after_three(done, total):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        raccoonsim.run(sc, out_dir=tmp_path / "r", progress=stop_after_three)
    f = pq.ParquetFile(tmp_path / "r" / "timeseries.parquet")  # a valid file with its footer
    assert f.metadata.num_row_groups == 3
    assert f.metadata.num_rows == 3 * 1440
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["complete"] is False
    assert summary["sim_days"] == pytest.approx(3.0, abs=1 / 1440)


def test_every_column_key_and_decision_is_documented(sts_run, stationary_run):
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "outputs.md").read_text()
    _, res = sts_run
    for name in ("timeseries.parquet", "events.parquet"):
        for col in pq.read_schema(res.out_dir / name).names:
            assert f"`{col}`" in doc, col
    summary = json.loads((res.out_dir / "summary.json").read_text())
    for key in summary:
        assert f"`{key}`" in doc, key
    for _, r in (sts_run, stationary_run):
        for decision in set(pd.read_parquet(r.out_dir / "events.parquet")["decision"]):
            assert f"`{decision}`" in doc, decision


def test_provenance_names_the_input_files_with_their_hashes(tmp_path):
    import hashlib

    import raccoonsim
    from raccoonsim.outputs.writer import read_metadata

    path = Path(__file__).resolve().parents[2] / "scenarios" / "greensboro-deciduous-year.yaml"
    sc = raccoonsim.load_scenario(path, ["simulation.step_s=900"], days=1)
    raccoonsim.run(sc, out_dir=tmp_path / "run", source=str(path))
    files = read_metadata(tmp_path / "run" / "timeseries.parquet")["input_files"]
    assert set(files) == {"weather.path", "canopy.path"}
    for entry in files.values():
        assert entry["sha256"] == hashlib.sha256(Path(entry["path"]).read_bytes()).hexdigest()
    assert files["canopy.path"]["path"].endswith("piedmont-chm.tif")


# ---- numeric guards: no NaN or infinity is ever written ----------------------------------------
def _no_constant(name: str):
    raise AssertionError(f"{name} in summary.json")


def _day(n: int = 4) -> dict:
    import numpy as np

    from raccoonsim.outputs.writer import TIMESERIES_COLUMNS

    cols = {name: np.linspace(0.1, 0.4, n) for name, _ in TIMESERIES_COLUMNS}
    cols["time"] = pd.date_range("2025-06-01", periods=n, freq="60s", tz="America/Los_Angeles")
    cols["t_s"] = np.arange(n) * 60.0
    cols["state"] = np.array(["hold"] * n, dtype=object)
    cols["alive"] = np.ones(n, dtype=bool)
    return cols


def _event(**kw) -> dict:
    row = {"time": pd.Timestamp("2025-06-01 00:01", tz="America/Los_Angeles"), "t_s": 60.0, "decision": "hold",
           "state": "hold", "position_m": 1.0, "measured_w": 0.2, "g_best_w": 0.3, "x_best_m": 1.0, "step_m": 7.8,
           "inertia": 1.0}
    row.update(kw)
    return row


@pytest.mark.parametrize("column, value", [("pv_power_w", float("nan")), ("soc", float("inf")),
                                           ("battery_voltage_v", float("-inf")), ("t_s", float("nan"))])
def test_the_writer_refuses_nan_or_infinity_in_a_time_series_column(column, value, tmp_path):
    from raccoonsim.outputs.writer import OutputError, RunWriter

    w = RunWriter(tmp_path, "America/Los_Angeles", {})
    good = _day()
    w.write_day(good, [])
    bad = _day()
    bad[column][2] = value
    with pytest.raises(OutputError, match=f"timeseries column {column} is {value}"):
        w.write_day(bad, [_event()])
    w.close(None)
    assert pq.ParquetFile(tmp_path / "timeseries.parquet").metadata.num_rows == 4  # the good day only
    assert pq.ParquetFile(tmp_path / "events.parquet").metadata.num_rows == 0


def test_an_event_without_a_value_is_written_as_null_never_as_nan(tmp_path):
    import pyarrow.compute as pc

    from raccoonsim.outputs.writer import OutputError, RunWriter

    w = RunWriter(tmp_path, "America/Los_Angeles", {})
    nan = float("nan")
    w.write_day(_day(), [_event(decision="returned", measured_w=nan),
                         _event(decision="brownout", measured_w=nan, g_best_w=nan, x_best_m=nan, step_m=nan,
                                inertia=nan)])
    for bad in (_event(measured_w=float("inf")), _event(position_m=nan), _event(position_m=None),
                _event(t_s=float("-inf"))):
        with pytest.raises(OutputError, match="events column"):
            w.write_day(_day(), [bad])
    w.close(None)
    ev = pq.read_table(tmp_path / "events.parquet")
    assert ev.num_rows == 2
    assert ev.column("measured_w").null_count == 2
    for name in ("g_best_w", "x_best_m", "step_m", "inertia"):
        assert ev.column(name).null_count == 1
    for name in ("t_s", "position_m", "measured_w", "g_best_w", "x_best_m", "step_m", "inertia"):
        assert not pc.any(pc.is_nan(ev.column(name))).as_py(), name


def test_a_completed_runs_summary_must_be_finite_an_interrupted_ones_may_be_null(tmp_path):
    from raccoonsim.outputs.writer import OutputError, RunWriter

    w = RunWriter(tmp_path / "a", "America/Los_Angeles", {})
    with pytest.raises(OutputError, match="summary min_voltage_v is inf"):
        w.close({"complete": True, "harvested_wh": 1.5, "min_voltage_v": float("inf")})
    assert not (tmp_path / "a" / "summary.json").exists()
    w = RunWriter(tmp_path / "b", "America/Los_Angeles", {})
    w.close({"complete": False, "harvested_wh": 1.5, "min_voltage_v": float("inf")})
    text = (tmp_path / "b" / "summary.json").read_text()
    assert json.loads(text, parse_constant=_no_constant)["min_voltage_v"] is None


def test_a_run_writes_no_nan_or_infinity(sts_run, stationary_run):
    """The shipped default run, tracking and stationary (whose pack browns out): every float is finite,
    and the only missing values are the nulls of the event columns that may have none."""
    import numpy as np

    from raccoonsim.outputs.writer import EVENT_OPTIONAL

    for _, res in (sts_run, stationary_run):
        ts = pq.read_table(res.out_dir / "timeseries.parquet")
        for name in ts.column_names:
            if ts.schema.field(name).type == "double":
                assert np.isfinite(ts.column(name).to_numpy()).all(), name
        ev = pq.read_table(res.out_dir / "events.parquet")
        for name in ev.column_names:
            if ev.schema.field(name).type != "double":
                continue
            values = ev.column(name).to_numpy(zero_copy_only=False)
            present = values[~np.asarray(ev.column(name).is_null())]
            assert np.isfinite(present).all(), name
            if name not in EVENT_OPTIONAL:
                assert ev.column(name).null_count == 0, name
        assert json.loads((res.out_dir / "summary.json").read_text(), parse_constant=_no_constant)
    ev = pq.read_table(stationary_run[1].out_dir / "events.parquet").to_pandas()
    assert (ev["decision"] == "brownout").any()  # the bus's own events, with no search state
    assert ev.loc[ev["decision"] == "brownout", "g_best_w"].isna().all()


# ---- determinism: same scenario and seed, same outputs; another seed, other noise and clouds ----
CLOUDS = "scenarios/crystal-cove-clouds-28d.yaml"


def _run_cli(out, *sets, subprocess_run: bool = False):
    import os
    import subprocess
    import sys

    from raccoonsim.cli import main

    argv = ["run", CLOUDS, "--days", "2", "--out", str(out), "-q", "--no-plot"]
    for s in sets:
        argv += ["--set", s]
    if subprocess_run:  # another interpreter: another hash seed, nothing shared in memory
        root = str(Path(__file__).resolve().parents[2])
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]),
               "PYTHONHASHSEED": "12345"}
        proc = subprocess.run([sys.executable, "-c", "from raccoonsim.cli import entry; entry()", *argv],
                              capture_output=True, text=True, timeout=300, env=env, check=False)
        assert proc.returncode == 0, proc.stderr
    else:
        assert main(argv) == 0
    return (pq.read_table(out / "timeseries.parquet").to_pandas(), pq.read_table(out / "events.parquet").to_pandas())


def test_same_scenario_and_seed_give_identical_outputs_row_for_row(tmp_path):
    # a charged pack and no warm-up: the robot is alive both days (December under the forest
    # drains a pack warmed up from the default start), so the events are many
    alive = ("simulation.warmup_days=0", "battery.initial_soc=0.9")
    ts_a, ev_a = _run_cli(tmp_path / "a", *alive)
    ts_b, ev_b = _run_cli(tmp_path / "b", *alive, subprocess_run=True)
    assert len(ts_a) == 2 * 1440 and len(ev_a) > 10
    pd.testing.assert_frame_equal(ts_a, ts_b, check_exact=True)
    pd.testing.assert_frame_equal(ev_a, ev_b, check_exact=True)
    assert ts_a["pv_power_w"].max() > 0.1  # a day with light in it, not two nights


def test_another_seed_gives_other_clouds(tmp_path):
    # open sky: the seed draws nothing but the clouds (and the sensor's noise)
    sets = ["canopy.source=none", "policy.kind=stationary"]
    ts0, _ = _run_cli(tmp_path / "s0", *sets, "seed=0")
    ts1, _ = _run_cli(tmp_path / "s1", *sets, "seed=1")
    day = (ts0["pv_power_w"] > 0) | (ts1["pv_power_w"] > 0)
    assert day.sum() > 600  # two December days of about 10 h
    differ = (ts0.loc[day, "pv_power_w"] - ts1.loc[day, "pv_power_w"]).abs() > 1e-6
    assert differ.mean() > 0.5
    assert (ts0.loc[~day, "pv_power_w"] == 0).all() and (ts1.loc[~day, "pv_power_w"] == 0).all()


def test_another_seed_gives_other_sensor_noise(tmp_path):
    # clear sky, open sky, a robot that never moves: the light is the same for every seed, so the
    # readings differ by the INA219's noise alone
    sets = ["weather.model=clearsky", "canopy.source=none", "policy.kind=stationary"]
    ts0, ev0 = _run_cli(tmp_path / "s0", *sets, "seed=0")
    ts1, ev1 = _run_cli(tmp_path / "s1", *sets, "seed=1")
    pd.testing.assert_series_equal(ts0["pv_power_w"], ts1["pv_power_w"], check_exact=True)
    assert list(ev0["t_s"]) == list(ev1["t_s"])  # the same wake-ups
    lit = (ev0["measured_w"] > 0.05).to_numpy()
    assert lit.sum() >= 20
    noise = (ev0["measured_w"] - ev1["measured_w"]).to_numpy()[lit]
    assert (noise != 0).mean() > 0.5  # the INA219 quantises: a small noise often rounds to the same code
    assert abs(noise).max() < 0.05 * ev0["measured_w"].to_numpy()[lit].max()  # noise, not another sky
    _, ev0_again = _run_cli(tmp_path / "s0b", *sets, "seed=0")
    pd.testing.assert_series_equal(ev0["measured_w"], ev0_again["measured_w"], check_exact=True)
