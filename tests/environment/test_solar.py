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
