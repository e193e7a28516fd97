"""The survival study and sizing for a reliability, through the API and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from raccoonsim.batch.reliability_sizing import min_replicates, size_for_survival
from raccoonsim.batch.survival import estimate, wilson_interval
from raccoonsim.cli import main

ROOT = Path(__file__).resolve().parents[2]
CLOUDS = ROOT / "scenarios" / "crystal-cove-clouds-28d.yaml"
CLEAR = ROOT / "scenarios" / "crystal-cove-28d.yaml"
#: a short, coarse study: 3 days after a 2-day warm-up, 2-minute steps, 1 m positions
FAST = ["simulation.step_s=120", "simulation.position_step_m=1.0", "simulation.warmup_days=2"]


@pytest.fixture(scope="module")
def client():
    from raccoonsim.batch.cluster import dask_client

    with dask_client(workers=2) as c:
        yield c


def test_wilson_interval_against_a_hand_value():
    # 8 of 10, z = 1.96: centre (0.8 + 0.19208) / 1.38416, half 1.96 sqrt(0.016 + 0.009604) / 1.38416
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.490162, abs=1e-5) and hi == pytest.approx(0.943318, abs=1e-5)
    assert wilson_interval(0, 20) == (0.0, pytest.approx(0.161125, abs=1e-5))
    assert wilson_interval(20, 20)[1] == 1.0
    assert wilson_interval(20, 20)[0] == pytest.approx(20 / (20 + 1.959963984540054 ** 2))


def test_estimate_and_the_alive_curve_by_hand():
    table = pd.DataFrame({"survived": [True, False, False, True], "energy_neutral": [True, False, True, False],
                          "energy_positive": [True, False, False, False], "min_soc": [0.5, 0.0, 0.0, 0.3],
                          "unmet_load_fraction": [0.0, 0.2, 0.1, 0.0], "first_brownout_day": [np.nan, 1.5, 2.2, np.nan],
                          "error": [None, None, None, None]})
    stats, alive = estimate(table, days=3, target=0.5)
    assert stats["p_survived"] == 0.5 and stats["n_survived"] == 2 and stats["passed"]
    assert not estimate(table, days=3, target=0.51)[0]["passed"]
    assert stats["p_both"] == 0.25
    assert (stats["p_survived_ci_low"], stats["p_survived_ci_high"]) == wilson_interval(2, 4)
    assert alive["alive_fraction"].tolist() == [1.0, 1.0, 0.75, 0.5]  # day 0, 1, 2, 3
    assert stats["unmet_load_fraction"]["mean"] == pytest.approx(0.075)


def test_survival_through_the_cli_writes_its_files_and_resumes(tmp_path, capsys):
    out = tmp_path / "surv"
    args = ["survival", str(CLOUDS), "--replicates", "4", "--days", "3", "--out", str(out), "--workers", "2",
            "--quiet", "--target", "0", *sum((["--set", o] for o in FAST), [])]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "P(survived)" in text and "P(energy-neutral)" in text
    df = pd.read_parquet(out / "survival.parquet")
    assert list(df["replicate"]) == [0, 1, 2, 3] and list(df["seed"]) == [0, 1, 2, 3]
    assert {"survived", "energy_neutral", "min_soc", "unmet_load_fraction", "first_brownout_day"} <= set(df.columns)
    doc = json.loads((out / "survival.json").read_text())
    for key in ("p_survived", "p_survived_ci_low", "p_survived_ci_high", "p_energy_neutral"):
        assert key in doc
    k = int(df["survived"].sum())
    assert doc["p_survived"] == k / 4 and (doc["p_survived_ci_low"], doc["p_survived_ci_high"]) == \
        pytest.approx(wilson_interval(k, 4))
    assert (out / "survival.png").stat().st_size > 10_000
    # the replicates differ (other skies) but each is reproducible: a rerun runs nothing and agrees
    assert df["harvested_wh"].nunique() == 4
    rows = sorted(p.name for p in (out / "rows").iterdir())
    rc = main([*args, "--target", "1"])  # the later --target wins
    assert rc == (0 if doc["p_survived"] == 1.0 else 1)
    assert ("passes" if rc == 0 else "FAILS") in capsys.readouterr().out
    again = pd.read_parquet(out / "survival.parquet")
    pd.testing.assert_frame_equal(df, again)
    assert sorted(p.name for p in (out / "rows").iterdir()) == rows


def test_survival_refuses_a_weather_with_one_realisation(tmp_path, capsys):
    # a clear sky with no marine layer in the simulated months (December) has one realisation
    rc = main(["survival", str(CLEAR), "-n", "3", "--days", "1", "--out", str(tmp_path / "x"), "--quiet",
               "--set", "simulation.start=2025-12-01"])
    err = capsys.readouterr().err
    assert rc == 2 and "one realisation" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_realisations_of_each_kind_of_weather():
    from raccoonsim.batch.survival import realisation_kind
    from raccoonsim.config.loading import load_scenario

    assert realisation_kind(load_scenario(CLEAR))[0] == "seed"  # June: the marine layer is drawn from the seed
    assert realisation_kind(load_scenario(CLOUDS)) == ("seed", None)
    two = load_scenario(ROOT / "scenarios" / "greensboro-deciduous-year.yaml",
                        ["weather.path=[pvlib:723170TYA.CSV, pvlib:723170TYA.CSV]"])
    assert realisation_kind(two) == ("realisation", 2)
    boot = load_scenario(ROOT / "scenarios" / "greensboro-deciduous-year.yaml", ["weather.bootstrap_block_days=5"])
    assert realisation_kind(boot) == ("seed", None)


def test_min_replicates():
    assert min_replicates(0.95) == 73 and min_replicates(0.5) == 4
    # the all-survive lower bound at that count reaches the target, one fewer does not
    for p in (0.5, 0.8, 0.9, 0.95):
        n = min_replicates(p)
        assert wilson_interval(n, n)[0] >= p > wilson_interval(n - 1, n - 1)[0]


def test_size_for_a_reliability_is_monotone_and_holds_on_fresh_seeds(client, tmp_path):
    r = size_for_survival(CLOUDS, "battery.capacity_ah", 0.3, 6.0, target=0.5, replicates=6, days=3,
                          overrides=FAST, tol=0.8, out_dir=tmp_path / "size", client=client)
    assert r.status == "found" and r.monotone
    probes = r.probe_table()
    main_probes = probes[~probes["fresh"]].sort_values("value")
    # common random numbers: more battery, the same skies: never fewer replicates survive
    assert (np.diff(main_probes["passes"].to_numpy()) >= 0).all()
    at = r.probe_at(r.value)
    below = r.probe_at(r.fail_value)
    assert at.ci_low >= 0.5 > below.ci_low and r.value - r.fail_value <= 0.8 + 1e-9
    # the answer on six realisations it did not see (seeds 6..11)
    assert r.fresh is not None and r.fresh.fresh and r.fresh.p >= 0.5
    assert main_probes["replicates"].eq(6).all()


def test_size_refuses_too_few_replicates_for_the_target(capsys):
    rc = main(["size", str(CLOUDS), "--vary", "battery.capacity_ah", "--range", "1,4", "--target-survival", "0.95",
               "-n", "20"])
    err = capsys.readouterr().err
    assert rc == 2 and "at least 73" in err


def test_a_sizing_curve_through_the_cli(tmp_path, capsys):
    out = tmp_path / "map"
    rc = main(["size", str(CLOUDS), "--vary", "battery.capacity_ah", "--range", "0.3,6", "--vary",
               "panel.peak_power_w", "--range", "1,3", "--points", "2", "--target-survival", "0.5", "-n", "4",
               "--days", "3", "--tol", "1.2", "--workers", "2", "--out", str(out),
               *sum((["--set", o] for o in FAST), [])])
    text = capsys.readouterr().out
    assert rc in (0, 1) and "panel.peak_power_w = 1" in text
    curve = pd.read_parquet(out / "sizing_curve.parquet")
    assert list(curve["panel.peak_power_w"]) == [1.0, 3.0]
    found = curve.dropna(subset=["battery.capacity_ah"])
    if len(found) == 2:  # a bigger panel never needs a bigger pack
        assert found["battery.capacity_ah"].iloc[1] <= found["battery.capacity_ah"].iloc[0] + 1.2
    assert (out / "sizing_curve.png").stat().st_size > 10_000
    assert len(pd.read_parquet(out / "sizing_probes.parquet")) >= 4
