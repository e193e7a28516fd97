"""The report of a long run: energy per week or month by a stated rule, the key inputs listed,
progress told step by step, and the time axes drawn from local wall-clock times."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from raccoonsim.outputs import report

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "scenarios" / "crystal-cove-28d.yaml"


def _rows(page: str, table_id: str) -> list[list[str]]:
    m = re.search(rf'<table id="{table_id}">(.*?)</table>', page, re.S)
    assert m, table_id
    return [re.findall(r"<td[^>]*>(.*?)</td>", tr, re.S) for tr in re.findall(r"<tr>(.*?)</tr>", m.group(1), re.S)
            if "<td" in tr]


def _synthetic_run(n_days: int, step_s: float = 3600.0) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """A run of ``n_days`` at hourly steps: 1 W harvested from 8 to 16 h, 0.12 W of logic, no motor."""
    time = pd.date_range("2025-06-01", periods=int(n_days * 86400 / step_s), freq=f"{int(step_s)}s",
                         tz="America/Los_Angeles")
    hour = time.hour.to_numpy()
    n = len(time)
    ts = pd.DataFrame({"time": time, "t_s": np.arange(n) * step_s, "position_m": np.full(n, 10.0),
                       "pv_power_w": np.where((hour >= 8) & (hour < 16), 1.0, 0.0),
                       "harvested_power_w": np.where((hour >= 8) & (hour < 16), 1.0, 0.0),
                       "load_power_w": np.full(n, 0.12), "motor_power_w": np.zeros(n), "motor_duty": np.zeros(n),
                       "battery_power_w": np.zeros(n), "battery_voltage_v": np.full(n, 7.6),
                       "soc": np.full(n, 0.8), "state": ["parked"] * n, "alive": np.ones(n, dtype=bool)})
    events = pd.DataFrame({"t_s": [0.0], "decision": ["search_start"], "position_m": [10.0], "g_best_w": [0.5]})
    scenario = {"name": "synthetic", "seed": 7,
                "site": {"latitude_deg": 33.574, "longitude_deg": -117.84, "timezone": "America/Los_Angeles"},
                "simulation": {"start": "2025-06-01", "duration_days": n_days, "step_s": step_s},
                "panel": {"model": "pvwatts", "peak_power_w": 2.5}, "battery": {"capacity_ah": 3.5, "initial_soc": 0.8},
                "policy": {"kind": "paper_sts"}, "weather": {"model": "file", "path": "/data/site.epw"},
                "canopy": {"source": "synthetic"}, "wire": {"length_m": 30.0}}
    summary = {"name": "synthetic", "policy": "paper_sts", "sim_days": float(n_days), "energy_positive": True,
               "harvested_wh": 8.0 * n_days, "provenance": {"scenario": scenario, "seed": 7}}
    return ts, events, summary


@pytest.mark.parametrize(("days", "period"), [(1, "day"), (28, "day"), (62, "day"), (62.5, "week"), (90, "week"),
                                               (365, "week"), (371, "week"), (372, "month"), (730, "month")])
def test_the_rule_day_up_to_two_months_week_up_to_a_year_month_beyond(days, period):
    assert report.energy_period(days) == period
    assert report.DAILY_MAX_DAYS == 62 and report.WEEKLY_MAX_DAYS == 371


def test_weeks_are_seven_day_blocks_from_the_first_day_and_months_calendar_months():
    ts, _, _ = _synthetic_run(100)
    daily = report.daily_energy_wh(ts, 3600.0)
    assert len(daily) == 100 and daily["harvested_wh"].iloc[0] == pytest.approx(8.0)
    weekly = report.period_energy_wh(daily, "week")
    assert len(weekly) == 15  # 14 whole weeks and 2 days
    assert list(weekly["days"]) == [7] * 14 + [2]
    assert weekly.index[0] == "2025-06-01 – 2025-06-07" and weekly.index[-1] == "2025-09-07 – 2025-09-08"
    assert weekly["harvested_wh"].iloc[0] == pytest.approx(56.0)
    monthly = report.period_energy_wh(daily, "month")
    assert list(monthly.index) == ["2025-06", "2025-07", "2025-08", "2025-09"]
    assert list(monthly["days"]) == [30, 31, 31, 8]
    for agg in (weekly, monthly):  # nothing lost or counted twice
        for col in ("harvested_wh", "logic_wh", "consumed_wh", "surplus_wh"):
            assert agg[col].sum() == pytest.approx(daily[col].sum())
    same = report.period_energy_wh(daily, "day")
    assert (same["days"] == 1).all() and list(same.index) == list(daily.index)


def test_a_long_runs_page_has_a_weekly_table_and_the_key_inputs():
    ts, events, summary = _synthetic_run(100)
    page = report.render_html(ts, events, summary, step_s=3600.0)
    assert 'id="daily-energy-table"' not in page
    rows = _rows(page, "weekly-energy-table")
    assert len(rows) == 15 and rows[0][:3] == ["2025-06-01 – 2025-06-07", "7", "56.0000"]
    assert "Energy per week" in page and "per week (7-day blocks from the first day)" in page
    inputs = dict((k, v) for k, v in re.findall(r"<tr><th>(.*?)</th><td>(.*?)</td></tr>",
                                                re.search(r'<table id="inputs-table">(.*?)</table>', page, re.S)[1]))
    assert inputs["panel"].startswith("2.5 W")
    assert inputs["pack"].startswith("3.5 Ah")
    assert inputs["policy"] == "paper_sts"
    assert inputs["days"] == "100 from 2025-06-01"
    assert inputs["weather"] == "file (site.epw)"
    assert "33.574" in inputs["site"] and "America/Los_Angeles" in inputs["site"]
    assert page.index('id="inputs"') < page.index('id="soc-voltage"')  # beside the verdict, above the figures


def test_a_short_runs_page_keeps_its_daily_table():
    ts, events, summary = _synthetic_run(3)
    page = report.render_html(ts, events, summary, step_s=3600.0)
    rows = _rows(page, "daily-energy-table")
    assert [r[0] for r in rows] == ["2025-06-01", "2025-06-02", "2025-06-03"] and len(rows[0]) == 6


def test_a_summary_without_provenance_lists_no_inputs():
    ts, events, summary = _synthetic_run(2)
    assert report.key_inputs({"name": "x"}) == []
    page = report.render_html(ts, events, {k: v for k, v in summary.items() if k != "provenance"}, step_s=3600.0)
    assert 'id="inputs"' not in page


def test_local_times_are_the_wall_clock_across_a_dst_change():
    t = pd.date_range("2025-11-01 23:00", periods=30, freq="h", tz="America/Los_Angeles")
    local = report.local_times(t)
    assert np.issubdtype(local.dtype, np.datetime64)
    assert [pd.Timestamp(x).hour for x in local[:3]] == [23, 0, 1]
    assert list(pd.Timestamp(x).strftime("%H") for x in local) == list(t.strftime("%H"))


def test_write_report_tells_its_progress_step_by_step(tmp_path):
    import raccoonsim

    raccoonsim.run(DEFAULT, days=0.25, out=tmp_path / "run")
    seen = []
    path = report.write_report(tmp_path / "run", field=False, progress=lambda done, total, what: seen.append((done, total)))
    assert path.is_file()
    total = len(report.REPORT_STEPS)
    assert seen[-1] == (total, total)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen) and len(seen) == total + 1
