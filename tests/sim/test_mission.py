"""The mission: stations, payload and radio loads, and the energy-aware arbitration."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import raccoonsim
from raccoonsim.sim.mission import need_until_sun_j, next_sun_s, should_start, task_energy_j

ROOT = Path(__file__).resolve().parents[2]
MON = str(ROOT / "scenarios" / "crystal-cove-monitoring.yaml")


def test_the_barrier_by_hand():
    # 10 Wh stored, a 1 Wh task, 3 Wh until the sun, a 5 Wh reserve: 10 - 1 - 3 = 6 >= 5
    assert should_start(10 * 3600, 1 * 3600, 3 * 3600, 5 * 3600)
    assert should_start(9 * 3600, 1 * 3600, 3 * 3600, 5 * 3600)  # exactly at the reserve
    assert not should_start(8.99 * 3600, 1 * 3600, 3 * 3600, 5 * 3600)


def test_a_tasks_predicted_energy_by_hand():
    from raccoonsim.schema.scenario import Mission

    m = Mission(sample_duration_s=100, sample_power_w=0.5, radio_energy_j=30, radio_power_w=1.5)
    # a move costs 10 s and 2 J per metre; the converter draws 1.25 W per W of payload
    move = lambda a, b: (10 * abs(b - a), 2 * abs(b - a))  # noqa: E731
    extra = lambda w: 1.25 * w  # noqa: E731
    # 4 m there and back: 80 s, 16 J; sampling: 100 s at 0.625 W = 62.5 J
    assert task_energy_j("sample", 14.0, 10.0, m, move, extra) == pytest.approx((78.5, 180.0))
    assert task_energy_j("sample", 10.0, 10.0, m, move, extra) == pytest.approx((62.5, 100.0))  # already there
    # the radio: 30 J / 1.5 W = 20 s at 1.875 W = 37.5 J
    assert task_energy_j("uplink", None, 3.0, m, move, extra) == pytest.approx((37.5, 20.0))
    # the need: 0.2 W for the 5 h until the sun; none with the sun up; capped at the horizon
    assert need_until_sun_j(0.2, 3600.0, 3600.0 + 5 * 3600) == pytest.approx(3600.0)
    assert need_until_sun_j(0.2, 3600.0, 1800.0) == 0.0
    assert need_until_sun_j(0.2, 0.0, float("inf"), horizon_s=100.0) == pytest.approx(20.0)


def test_next_sun_is_the_first_time_above_the_threshold():
    t = np.arange(0, 86400 * 2, 600.0)
    el = 40 * np.sin(2 * np.pi * (t / 86400 - 0.25))  # up from 06:00 to 18:00
    # the first time above 10 deg after 20:00: asin(0.25) past 06:00 the next day
    expected = 86400 + 21600 + 86400 * np.arcsin(0.25) / (2 * np.pi)
    got = next_sun_s(t, el, 20 * 3600.0, 10.0)
    assert expected <= got < expected + 600
    assert next_sun_s(t, el, 12 * 3600.0, 10.0) == 12 * 3600.0  # the sun is up now


def _run(tmp_path, name, overrides, days=None):
    sc = raccoonsim.load_scenario(MON, overrides, days=days)
    res = raccoonsim.run(sc, out_dir=tmp_path / name)
    return sc, res.summary, pd.read_parquet(tmp_path / name / "timeseries.parquet"), \
        pd.read_parquet(tmp_path / name / "events.parquet")


def test_with_ample_energy_every_task_is_done(tmp_path):
    sc, s, ts, ev = _run(tmp_path, "ample", ["battery.capacity_ah=20", "battery.initial_soc=0.9"], days=2)
    assert s["energy_positive"]
    assert s["tasks_due"] > 20 and s["tasks_done"] == s["tasks_due"] and s["task_completion"] == 1.0
    assert s["tasks_deferred"] == 0 and not ev.decision.str.endswith("_deferred").any()
    # the stations were visited: each sample starts away from or at its station and is done there
    done = ev[ev.decision == "sample_done"]
    for i, st in enumerate(sc.mission.stations):
        assert (done.detail == f"station {i}").sum() >= 10
    # no station waited much longer than its interval (a task waits for the policy's next wait)
    assert s["max_gap_s"] < sc.mission.stations[0].interval_s + 2 * 3600


def test_payload_and_radio_energy_are_what_the_tasks_drew_and_energy_balances(tmp_path):
    sc, s, ts, ev = _run(tmp_path, "bal", ["battery.capacity_ah=20", "battery.initial_soc=0.9"], days=2)
    m = sc.mission
    n_samples = int((ev.decision == "sample_done").sum())
    n_uplinks = int((ev.decision == "uplink_done").sum())
    expected_wh = (n_samples * m.sample_power_w * m.sample_duration_s + n_uplinks * m.radio_energy_j) / 3600
    assert n_uplinks >= 7
    assert s["payload_wh"] == pytest.approx(expected_wh, rel=1e-9)
    assert abs(s["energy_balance_error_wh"]) <= 1e-9 * s["harvested_wh"]
    # the load column carries the payload: the logic's 0.12 W plus 0.5 W in rows spent sampling
    # (a 2-minute sample covers whole rows; a 30 s uplink at 1 W averages 0.5 W over its row)
    assert ts.load_power_w.max() == pytest.approx(sc.loads.logic_w + m.sample_power_w, rel=1e-9)
    assert (ts.load_power_w > sc.loads.logic_w + 1e-9).sum() >= n_samples  # at least a row per sample


@pytest.fixture(scope="module")
def tight(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tight")
    return {arb: _run(tmp, arb, [f"mission.arbitration={arb}"], days=7) for arb in ("always", "energy_aware")}


def test_on_the_tight_scenario_always_runs_down_and_energy_aware_survives(tight):
    _, sa, _, _ = tight["always"]
    _, se, _, ev = tight["energy_aware"]
    assert not sa["energy_positive"] and sa["brownouts"] > 0
    assert se["energy_positive"] and se["brownouts"] == 0
    assert 0 < se["tasks_done"] < sa["tasks_done"]
    assert se["tasks_deferred"] > 0 and ev.decision.str.endswith("_deferred").any()
    for r in (sa, se):
        assert abs(r["energy_balance_error_wh"]) <= 1e-9 * r["harvested_wh"]


def test_a_task_never_starts_when_its_prediction_breaks_the_reserve(tight):
    sc, s, ts, ev = tight["energy_aware"]
    # every deferral records a negative margin; every start happened above the reserve SOC
    deferred = ev[ev.decision.str.endswith("_deferred")]
    margins = deferred.detail.map(lambda d: float(re.search(r"margin (-?[\d.]+) Wh", d).group(1)))
    assert (margins < 0).all()
    started = ev[ev.decision.str.endswith("_started")]
    assert len(started) > 10
    soc_at = np.interp(started.t_s, ts.t_s + sc.simulation.step_s, ts.soc)  # the row ending nearest before
    assert (soc_at > sc.mission.reserve_soc).all()


def test_compare_and_size_reach_the_mission(tmp_path):
    exe = str(Path(sys.executable).with_name("raccoonsim"))
    out = tmp_path / "cmp"
    proc = subprocess.run([exe, "compare", MON, "--policies", "paper_sts,stationary", "--days", "2", "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    df = pd.read_parquet(out / "comparison.parquet")
    assert {"tasks_due", "tasks_done", "task_completion", "max_gap_s"} <= set(df.columns)
    assert (df.tasks_due > 0).all() and "completion" in proc.stdout
    proc = subprocess.run([exe, "size", MON, "--vary", "mission.stations.0.interval_s", "--range", "600,43200",
                           "--days", "2", "--set", "mission.arbitration=always",
                           "--set", "mission.stations.1.interval_s=86400", "--workers", "2"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    value = float(re.search(r"interval_s = ([\d.]+)", proc.stdout).group(1))
    ok = raccoonsim.run(raccoonsim.load_scenario(MON, ["mission.arbitration=always",
                                                       "mission.stations.1.interval_s=86400",
                                                       f"mission.stations.0.interval_s={value}"], days=2))
    assert ok.summary["energy_positive"]
