"""The interpolated solar position against pvlib's SPA, and the field's multi-day chunks."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pvlib
import pytest

import raccoonsim
from raccoonsim.environment.solar import solar_position
from raccoonsim.hardware import panel


def _unit(el_deg, az_deg):
    el, az = np.radians(np.asarray(el_deg, float)), np.radians(np.asarray(az_deg, float))
    return np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])


@pytest.mark.parametrize("lat, lon, start", [(33.6, -117.8, "2026-12-18"), (64.8, -147.7, "2026-06-19"),
                                              (-45.0, 170.0, "2026-03-20"), (0.3, 30.0, "2026-09-22")])
def test_interpolated_position_is_within_a_thousandth_of_a_degree_of_spa(lat, lon, start):
    # three days at 37 s steps (not a divisor of the knots), through sunrise, noon and sunset;
    # at the equator near the equinox the sun passes within a degree of the zenith
    times = pd.date_range(start, periods=3 * 86400 // 37, freq="37s", tz="UTC")
    ref = pvlib.solarposition.get_solarposition(times, lat, lon, 10.0, temperature=15.0)
    got = solar_position(times, lat, lon, 10.0, temperature_c=15.0)
    sep = np.degrees(np.arccos(np.clip((_unit(ref["apparent_elevation"], ref["azimuth"])
                                        * _unit(got["apparent_elevation"], got["azimuth"])).sum(axis=0), -1, 1)))
    assert sep.max() < 1e-3
    for col in ("apparent_elevation", "elevation", "apparent_zenith", "zenith"):
        assert np.abs(ref[col].to_numpy() - got[col].to_numpy()).max() < 1e-3, col
    # the refraction is SPA's, applied per timestamp: near the horizon too
    low = np.abs(ref["elevation"].to_numpy()) < 2.0
    assert low.any()
    assert np.abs(ref["apparent_elevation"].to_numpy()[low] - got["apparent_elevation"].to_numpy()[low]).max() < 1e-3


def test_few_timestamps_are_spa_itself():
    times = pd.date_range("2026-12-18 18:00", periods=5, freq="1h", tz="UTC")
    ref = pvlib.solarposition.get_solarposition(times, 33.6, -117.8, 10.0, temperature=12.0)
    got = solar_position(times, 33.6, -117.8, 10.0)
    np.testing.assert_array_equal(ref["azimuth"].to_numpy(), got["azimuth"].to_numpy())


def test_multi_day_chunks_give_the_fields_of_single_days(monkeypatch):
    """The sky is computed for several days at once; clouds are still drawn per day, so each
    day's field must equal the one computed alone."""
    from raccoonsim.sim.engine import Engine
    from raccoonsim.environment.field import PowerField

    sc = raccoonsim.load_scenario("scenarios/crystal-cove-clouds-28d.yaml", days=4)
    pf = Engine(sc).field
    chunked = [pf.day(d) for d in range(4)]
    monkeypatch.setattr(PowerField, "CHUNK_ROWS", 1)
    pf1 = Engine(sc).field
    single = [pf1.day(d) for d in range(4)]
    assert len(pf._chunk) == 0  # every day handed out
    for a, b in zip(chunked, single):
        np.testing.assert_allclose(a.pv_mpp_w, b.pv_mpp_w, rtol=1e-12, atol=1e-12)
        assert (a.times == b.times).all()
    # and clouds differ between days (the per-day draws are not one repeated day)
    assert not np.allclose(chunked[1].pv_mpp_w, chunked[2].pv_mpp_w)


def test_the_in_place_cell_temperature_and_pvwatts_are_pvlibs_numbers():
    """panel.faiman_c and panel.pvwatts_w (the field's in-place versions) give exactly what
    cell_temperature_c and pv_dc_power_w (pvlib's faiman and pvwatts_dc) give."""

    rng = np.random.default_rng(3)
    e = rng.uniform(0.0, 1100.0, (50, 7))
    e[::5] = 0.0
    air = rng.uniform(-10.0, 40.0, (50, 1))
    wind = rng.uniform(0.0, 8.0, (50, 1))
    t_ref = panel.cell_temperature_c(e, air, wind)
    p_ref = panel.pv_dc_power_w(e, t_ref, 2.0, -0.004)
    t = panel.faiman_c(e, air, wind, out=np.empty_like(e))
    assert np.array_equal(t, t_ref)
    p = panel.pvwatts_w(e.copy(), t, 2.0, -0.004, out=np.empty_like(e))
    assert np.array_equal(p, p_ref)


def _run_table(days=2.0):
    from raccoonsim.environment.solar import SunTable

    sc = raccoonsim.load_scenario("scenarios/crystal-cove-28d.yaml", days=days)
    site = sc.site
    return sc, SunTable.for_run(sc.start_timestamp(), days * 86400.0, site.latitude_deg, site.longitude_deg,
                                site.altitude_m)


def test_the_sun_table_is_pvlibs_sun_at_its_entries_and_linear_between():
    sc, table = _run_table()
    site = sc.site
    assert table.step_s == 120.0 and table.t_s[0] == 0.0 and table.t_s[-1] == 4 * 86400.0 - 120.0
    # at the entries: pvlib's own solar position (SPA), to a thousandth of a degree
    t = np.array([0.0, 6 * 3600.0, 13 * 3600.0 + 240.0, 20 * 3600.0, 30 * 3600.0])
    times = pd.DatetimeIndex(sc.start_timestamp() + pd.to_timedelta(t, unit="s"))
    ref = pvlib.solarposition.get_solarposition(times, site.latitude_deg, site.longitude_deg, site.altitude_m,
                                                temperature=12.0)
    for k, ts in enumerate(t):
        az, el = table.at(ts)
        assert abs((az - ref["azimuth"].iloc[k] + 180.0) % 360.0 - 180.0) < 1e-3
        assert abs(el - ref["apparent_elevation"].iloc[k]) < 1e-3
    # between two entries, a quarter of the way: the linear interpolation by hand
    i = int(13 * 3600 / 120)
    az, el = table.at(table.t_s[i] + 30.0)
    assert el == pytest.approx(0.75 * table.elevation_deg[i] + 0.25 * table.elevation_deg[i + 1], abs=1e-12)
    a0, a1 = np.degrees(table.azimuth_rad[i:i + 2])
    assert az == pytest.approx((0.75 * a0 + 0.25 * a1) % 360.0, abs=1e-9)
    # outside the table: its ends
    assert table.at(-500.0) == table.at(0.0)
    assert table.at(1e9)[1] == pytest.approx(table.elevation_deg[-1], abs=1e-4)


def test_the_sun_table_is_the_one_the_engine_interpolated_before():
    """The table and its read-out as the engine computed them in place (same operations)."""
    import math

    sc, table = _run_table()
    site = sc.site
    t = np.arange(0.0, 2 * 86400.0 + 2 * 86400.0, 120.0)
    sp = solar_position(pd.DatetimeIndex(sc.start_timestamp() + pd.to_timedelta(t, unit="s")),
                        site.latitude_deg, site.longitude_deg, site.altitude_m)
    az = np.unwrap(np.radians(sp["azimuth"].to_numpy(dtype=float)))
    el = sp["apparent_elevation"].to_numpy(dtype=float)
    np.testing.assert_array_equal(table.t_s, t)
    np.testing.assert_array_equal(table.azimuth_rad, az)
    np.testing.assert_array_equal(table.elevation_deg, el)
    for ts in (0.0, 1234.5, 43210.0, 86399.9, 3 * 86400.0 + 17.0):
        u = min(max(ts / 120.0, 0.0), t.size - 1.000001)
        i = int(u)
        f = u - i
        assert table.at(ts) == (math.degrees(az[i] + (az[i + 1] - az[i]) * f) % 360.0,
                                float(el[i] + (el[i + 1] - el[i]) * f))


def test_next_sun_looks_every_ten_minutes_for_the_first_time_above():
    from raccoonsim.environment.solar import SunTable

    t = np.arange(0.0, 86400.0, 120.0)
    table = SunTable(t, np.zeros_like(t), np.where(t >= 21720.0, 8.0, -3.0), 120.0)  # up at 06:02
    assert table.next_sun_s(0.0, 5.0) == 22200.0  # the first 10-minute entry after 06:02 (06:10)
    assert table.next_sun_s(0.0, 5.0, every_s=120.0) == 21720.0
    assert table.next_sun_s(30000.0, 5.0) == 30000.0  # up already
    assert table.next_sun_s(0.0, 10.0) == float("inf")  # never that high


def test_the_field_function_is_the_engines_field_with_the_runs_seeds():
    from raccoonsim.environment.field import COMPONENTS, component_seeds, field_of_day, power_field
    from raccoonsim.sim.engine import Engine

    sc = raccoonsim.load_scenario("scenarios/crystal-cove-clouds-28d.yaml", days=2)
    want = Engine(sc).field.day(1)
    got = field_of_day(sc, 1)
    np.testing.assert_array_equal(got.pv_mpp_w, want.pv_mpp_w)
    assert got.times.equals(want.times)
    # the seeds: the scenario's SeedSequence's children, spawned in COMPONENTS' order
    assert COMPONENTS == ("canopy", "weather", "sensors", "policy")
    seeds = component_seeds(sc.seed)
    for k, name in enumerate(COMPONENTS):
        assert seeds[name].entropy == sc.seed and seeds[name].spawn_key == (k,)
    other = power_field(sc, dict(seeds, weather=np.random.SeedSequence(sc.seed + 1)))
    try:
        assert not np.array_equal(other.day(1).pv_mpp_w, want.pv_mpp_w)  # other clouds, same stand
        np.testing.assert_array_equal(other.raster.top_m, Engine(sc).field.raster.top_m)
    finally:
        other.close()
