"""Physics modules against hand-computed or analytic values.

Every expected number is worked out in the test (arithmetic in the comments), never taken
from a run of the code under test.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from raccoonsim.hardware import battery as bat
from raccoonsim.environment import canopy as can
from raccoonsim.hardware import converters as conv
from raccoonsim.environment import field as fld
from raccoonsim.hardware import motor as mot
from raccoonsim.hardware import mppt
from raccoonsim.environment import solar
from raccoonsim.schema.scenario import Battery, Canopy, Scenario, Wire
from raccoonsim.hardware import panel
from raccoonsim.environment import weather

G = 9.80665


# =====================================================================================
# solar
# =====================================================================================
def test_pv_dc_power_at_stc_is_peak_power():
    # P = P_stc * E/1000 * (1 + gamma (T - 25)) = 2.0 * 1 * (1 + 0) = 2.0
    p = panel.pv_dc_power_w(np.array([1000.0]), np.array([25.0]), 2.0, -0.004)
    assert p[0] == pytest.approx(2.0, rel=1e-12)


def test_pv_dc_power_half_sun_hot_cell():
    # P = 2.0 * 500/1000 * (1 + (-0.004)(35 - 25)) = 2.0 * 0.5 * (1 - 0.04) = 0.96
    p = panel.pv_dc_power_w(np.array([500.0]), np.array([35.0]), 2.0, -0.004)
    assert p[0] == pytest.approx(2.0 * 0.5 * (1 - 0.04), rel=1e-12)
    assert p[0] == pytest.approx(0.96, rel=1e-12)


def test_pv_dc_power_never_negative():
    # A very hot cell: 1 + (-0.004)(400 - 25) = 1 - 1.5 = -0.5 < 0 -> clipped to 0.
    # Zero and negative irradiance also give 0, never a negative number.
    e = np.array([1000.0, 0.0, -10.0, 200.0])
    t = np.array([400.0, 25.0, 25.0, 25.0])
    p = panel.pv_dc_power_w(e, t, 2.0, -0.004)
    assert np.all(p >= 0.0)
    assert p[0] == 0.0 and p[1] == 0.0 and p[2] == 0.0
    # 2.0 * 200/1000 = 0.4
    assert p[3] == pytest.approx(0.4, rel=1e-12)


@pytest.mark.parametrize("e, t_air, wind", [(800.0, 20.0, 1.0), (1000.0, 35.0, 0.0), (300.0, -5.0, 4.5)])
def test_cell_temperature_faiman(e, t_air, wind):
    # Faiman: T_cell = T_air + E / (25 + 6.84 * wind)
    # e.g. 800 W/m2, 20 C, 1 m/s: 20 + 800 / 31.84 = 45.1256...
    expected = t_air + e / (25.0 + 6.84 * wind)
    got = panel.cell_temperature_c(np.array([e]), t_air, wind)
    assert got[0] == pytest.approx(expected, rel=1e-9)


def test_cell_temperature_value_by_hand():
    # 20 + 800 / (25 + 6.84) = 20 + 800 / 31.84 = 20 + 25.12562814 = 45.12562814
    got = panel.cell_temperature_c(np.array([800.0]), 20.0, 1.0)
    assert got[0] == pytest.approx(45.12562814, abs=1e-6)


def _solar_noon_and_midnight_june21():
    # Local mean noon at longitude -117.840: 12:00 UTC + 117.84 * 4 min = 12:00 + 471.36 min
    # = 19:51.4 UTC. The equation of time on 21 June is about -1.7 min (the sun is late),
    # so solar noon is ~19:53 UTC = 12:53 PDT (UTC-7). Local solar midnight is 12 h earlier.
    noon = pd.Timestamp("2025-06-21 12:53", tz="America/Los_Angeles")
    midnight = pd.Timestamp("2025-06-21 00:53", tz="America/Los_Angeles")
    return pd.DatetimeIndex([noon, midnight])


def test_sun_elevation_at_solstice_noon():
    sc = Scenario()
    sun = weather.sun_and_clear_sky(sc, _solar_noon_and_midnight_june21())
    # Noon elevation = 90 - latitude + declination = 90 - 33.574 + 23.44 = 79.866 deg
    # (declination at the June solstice ~ the obliquity 23.44 deg; refraction at 80 deg is
    # ~0.003 deg; a couple of minutes off noon changes the elevation by < 0.01 deg).
    assert sun.elevation_deg[0] == pytest.approx(90.0 - 33.574 + 23.44, abs=0.5)
    assert sun.zenith_deg[0] == pytest.approx(33.574 - 23.44, abs=0.5)
    # At noon the sun is due south of a northern mid-latitude site: azimuth ~180
    # (the hour angle is within a degree; at 80 deg elevation that swings the azimuth by
    # several degrees, so a loose bound).
    assert abs(sun.azimuth_deg[0] - 180.0) < 10.0
    assert sun.ghi_w_m2[0] > 500.0


def test_no_irradiance_at_local_midnight():
    sc = Scenario()
    sun = weather.sun_and_clear_sky(sc, _solar_noon_and_midnight_june21())
    # Midnight elevation = -(90 - 33.574 - 23.44) = -32.986 deg: well below the horizon
    assert sun.elevation_deg[1] == pytest.approx(-(90.0 - 33.574 - 23.44), abs=0.5)
    assert sun.ghi_w_m2[1] == 0.0
    assert sun.dni_w_m2[1] == 0.0
    assert sun.dhi_w_m2[1] == 0.0


def _hand_sunsky(zenith_deg, azimuth_deg, dni, dhi):
    z = np.asarray(zenith_deg, dtype=float)
    dni = np.asarray(dni, dtype=float)
    dhi = np.asarray(dhi, dtype=float)
    times = pd.date_range("2025-06-21 08:00", periods=z.size, freq="h", tz="UTC")
    return solar.SunSky(times=times, azimuth_deg=np.asarray(azimuth_deg, dtype=float),
                        elevation_deg=90.0 - z, zenith_deg=z,
                        ghi_w_m2=dni * np.cos(np.radians(z)) + dhi, dni_w_m2=dni, dhi_w_m2=dhi)


def test_plane_of_array_horizontal_panel():
    # tilt 0: the angle of incidence is the zenith angle, so beam = DNI cos(zenith);
    # isotropic sky diffuse = DHI (1 + cos 0)/2 = DHI; ground = GHI * albedo (1 - cos 0)/2 = 0.
    sun = _hand_sunsky([30.0, 60.0, 0.0], [120.0, 250.0, 180.0], [800.0, 500.0, 900.0], [100.0, 80.0, 50.0])
    poa = solar.plane_of_array(sun, 0.0, 180.0, 0.15)
    # 800 cos30 = 692.8203; 500 cos60 = 250; 900 cos0 = 900
    np.testing.assert_allclose(poa.beam_w_m2, [800.0 * math.sqrt(3) / 2, 250.0, 900.0], rtol=1e-9)
    np.testing.assert_allclose(poa.sky_diffuse_w_m2, [100.0, 80.0, 50.0], rtol=1e-9)
    np.testing.assert_allclose(poa.ground_diffuse_w_m2, 0.0, atol=1e-9)


def test_plane_of_array_beam_zero_with_sun_down():
    # zenith 95 deg: elevation -5, so no beam whatever DNI says.
    sun = _hand_sunsky([95.0], [300.0], [100.0], [0.0])
    poa = solar.plane_of_array(sun, 0.0, 180.0, 0.15)
    assert poa.beam_w_m2[0] == 0.0


# =====================================================================================
# canopy
# =====================================================================================
def _box_raster(lad=0.8, g=0.5, n=20, cell=1.0):
    """A 20 x 20 m raster of 1 m cells with one box of foliage: x, y in [8, 12), z in [6, 10]."""
    top = np.zeros((n, n))
    base = np.zeros((n, n))
    top[8:12, 8:12] = 10.0
    base[8:12, 8:12] = 6.0
    return can.CanopyRaster(x0_m=0.0, y0_m=0.0, cell_size_m=cell, top_m=top, base_m=base,
                            leaf_area_density_m2_m3=lad, extinction_coefficient=g)


def test_vertical_ray_through_box_path_length():
    r = _box_raster()
    pts = np.array([[10.0, 10.0, 2.0]])  # under the box's middle
    path = can.foliage_path_length_m(r, pts, np.array([0.0]), np.array([90.0]))
    assert path.shape == (1, 1)
    # straight up from z=2 the ray is in foliage from z=6 to z=10: 10 - 6 = 4 m,
    # resolved to within one half-cell step (0.5 * 1 m)
    assert abs(path[0, 0] - 4.0) <= 0.5 * r.cell_size_m


def test_ray_that_misses_the_box_has_zero_path():
    r = _box_raster()
    # straight up from (2, 2): the column over (2, 2) is empty
    p1 = can.foliage_path_length_m(r, np.array([[2.0, 2.0, 2.0]]), np.array([0.0]), np.array([90.0]))
    assert p1[0, 0] == 0.0
    # from under the box toward the east at 45 deg: it reaches z = 6 at x = 10 + 4 = 14,
    # already past the box's east edge (x = 12) -> misses
    p2 = can.foliage_path_length_m(r, np.array([[10.0, 10.0, 2.0]]), np.array([90.0]), np.array([45.0]))
    assert p2[0, 0] == 0.0


def test_slanted_ray_path_length():
    r = _box_raster()
    # from (6, 10, 2) east at 45 deg: enters the box bottom z=6 at x = 6 + 4 = 10, leaves
    # through the east face x = 12 at z = 8: path = sqrt(2^2 + 2^2) = 2 sqrt 2 = 2.828 m
    p = can.foliage_path_length_m(r, np.array([[6.0, 10.0, 2.0]]), np.array([90.0]), np.array([45.0]))
    assert abs(p[0, 0] - 2.0 * math.sqrt(2.0)) <= 0.5 * r.cell_size_m


def test_beam_transmittance_beer_lambert():
    r = _box_raster(lad=0.8, g=0.5)
    pts = np.array([[10.0, 10.0, 2.0], [2.0, 2.0, 2.0]])
    path = can.foliage_path_length_m(r, pts, np.array([0.0]), np.array([90.0]))
    t = can.beam_transmittance(r, pts, np.array([0.0]), np.array([90.0]))
    # T = exp(-G * LAD * L)
    np.testing.assert_allclose(t, np.exp(-0.5 * 0.8 * path), rtol=1e-12)
    # with L = 4 m: exp(-0.5 * 0.8 * 4) = exp(-1.6) = 0.2019; with L in 4 +- 0.5:
    # exp(-1.8) = 0.1653 .. exp(-1.4) = 0.2466
    assert math.exp(-1.8) - 1e-12 <= t[0, 0] <= math.exp(-1.4) + 1e-12
    assert t[0, 1] == 1.0  # the ray that misses


def test_beam_transmittance_without_canopy_is_ones():
    pts = np.zeros((5, 3))
    t = can.beam_transmittance(None, pts, np.array([0.0, 90.0, 180.0]), np.array([10.0, 45.0, 80.0]))
    assert t.shape == (3, 5)
    assert np.all(t == 1.0)


def test_sky_view_without_canopy_is_one():
    pts = np.array([[0.0, 0.0, 8.0], [3.0, 1.0, 9.0]])
    svf = can.sky_view_fraction(None, pts)
    assert svf.shape == (2,)
    assert np.all(svf == 1.0)


def test_sky_view_under_opaque_slab_is_near_zero():
    # A slab z in [6, 10] over a 200 m x 200 m raster; the point stands at its centre at
    # z = 2. The lowest sample ring: sin^2(theta) = 7.5/8 -> theta = 75.5 deg, elevation
    # 14.5 deg; that ray reaches z = 10 after 8 / tan(14.5) = 31 m horizontally, well inside
    # the 100 m to the edge. Every ray crosses >= 4 m of foliage (more when slanted);
    # with G * LAD = 0.5 * 5 = 2.5 /m: T <= exp(-2.5 * 3.5) = 1.6e-4 even allowing one
    # half-cell step of sampling error.
    n = 200
    top = np.full((n, n), 10.0)
    base = np.full((n, n), 6.0)
    r = can.CanopyRaster(-100.0, -100.0, 1.0, top, base, leaf_area_density_m2_m3=5.0, extinction_coefficient=0.5)
    svf = can.sky_view_fraction(r, np.array([[0.0, 0.0, 2.0]]))
    assert svf[0] < 1e-3


def test_sky_view_above_every_crown_is_one():
    r = _box_raster()
    # z = 11 > highest top 10: nothing above -> T = exp(0) = 1 in every direction
    svf = can.sky_view_fraction(r, np.array([[10.0, 10.0, 11.0]]))
    assert svf[0] == pytest.approx(1.0, abs=1e-12)


def test_sky_view_partial_under_box_between_0_and_1():
    r = _box_raster(lad=5.0)
    svf = can.sky_view_fraction(r, np.array([[10.0, 10.0, 5.0]]))
    # the near-zenith rings are blocked, the low rings pass beside the 4 m box
    assert 0.0 < svf[0] < 1.0


@pytest.mark.parametrize("azimuth", [90.0, 0.0, 30.0])
def test_wire_points_sloped(azimuth):
    wire = Wire(length_m=20.0, height_a_m=8.0, height_b_m=10.0, azimuth_deg=azimuth)
    # slope = asin((10 - 8) / 20) = asin(0.1) = 0.100167 rad
    slope = math.asin(2.0 / 20.0)
    assert can.wire_slope_rad(wire) == pytest.approx(slope, rel=1e-12)
    xyz = can.wire_points_xyz(wire, np.array([0.0, 10.0, 20.0]))
    assert xyz.shape == (3, 3)
    # s = 0: anchor A at the origin, height 8
    np.testing.assert_allclose(xyz[0], [0.0, 0.0, 8.0], atol=1e-12)
    # s = 20: height 8 + 20 * 0.1 = 10; horizontal 20 cos(asin 0.1) = 20 sqrt(0.99) = 19.8997
    horiz = 20.0 * math.sqrt(1.0 - 0.01)
    az = math.radians(azimuth)
    assert xyz[2, 2] == pytest.approx(10.0, abs=1e-12)
    assert math.hypot(xyz[2, 0], xyz[2, 1]) == pytest.approx(horiz, rel=1e-12)
    # along the compass azimuth: x east = h sin(az), y north = h cos(az)
    assert xyz[2, 0] == pytest.approx(horiz * math.sin(az), abs=1e-9)
    assert xyz[2, 1] == pytest.approx(horiz * math.cos(az), abs=1e-9)
    # s = 10: height 9, half the horizontal distance
    assert xyz[1, 2] == pytest.approx(9.0, abs=1e-12)
    assert math.hypot(xyz[1, 0], xyz[1, 1]) == pytest.approx(horiz / 2.0, rel=1e-12)


def test_shading_table_at_bin_centre_matches_transmittance():
    r = _box_raster()
    pts = np.array([[10.0, 10.0, 2.0], [6.0, 10.0, 2.0], [2.0, 2.0, 2.0]])
    table = can.ShadingTable(r, pts)
    # bin centres: azimuths multiples of 2 deg, integer elevations
    az = np.array([90.0, 0.0, 270.0, 90.0])
    el = np.array([45.0, 90.0, 30.0, 60.0])
    got = table.lookup(az, el)
    assert got.shape == (4, 3)
    want = can.beam_transmittance(r, pts, az, el)
    # the table stores float32 (memory); at a bin centre the bilinear weights are exactly
    # (1, 0, 0, 0), so the lookup is the stored float32 value itself
    np.testing.assert_array_equal(got, want.astype(np.float32).astype(float))
    np.testing.assert_allclose(got, want, rtol=1e-6)
    # and the values are not trivial: the ray through the box is attenuated
    assert got[1, 0] < 0.5


def test_shading_table_interpolates_between_bins():
    r = _box_raster()
    pts = np.array([[6.0, 10.0, 2.0], [10.0, 10.0, 2.0]])
    table = can.ShadingTable(r, pts)
    # az 91 is half-way between bins 90 and 92; el 45.5 half-way between 45 and 46:
    # bilinear weights 1/4 each
    got = table.lookup(np.array([91.0]), np.array([45.5]))
    corners = can.beam_transmittance(r, pts, np.array([90.0, 92.0, 90.0, 92.0]),
                                     np.array([45.0, 45.0, 46.0, 46.0])).astype(np.float32)
    np.testing.assert_allclose(got[0], corners.astype(float).mean(axis=0), rtol=1e-6)


def test_shading_table_zero_below_horizon():
    r = _box_raster()
    pts = np.array([[2.0, 2.0, 2.0], [10.0, 10.0, 2.0]])
    table = can.ShadingTable(r, pts)
    got = table.lookup(np.array([90.0, 180.0, 270.0]), np.array([0.0, -5.0, -30.0]))
    assert np.all(got == 0.0)
    # no canopy: still zero with the sun down, and one with it up
    t2 = can.ShadingTable(None, pts)
    np.testing.assert_array_equal(t2.lookup(np.array([90.0, 90.0]), np.array([-1.0, 20.0])),
                                  [[0.0, 0.0], [1.0, 1.0]])


def test_synthetic_canopy_deterministic_and_bounded():
    params = Canopy()
    wire = Wire()
    a = can.synthetic_canopy(params, wire, np.random.default_rng(7))
    b = can.synthetic_canopy(params, wire, np.random.default_rng(7))
    c = can.synthetic_canopy(params, wire, np.random.default_rng(8))
    np.testing.assert_array_equal(a.top_m, b.top_m)
    np.testing.assert_array_equal(a.base_m, b.base_m)
    assert (a.x0_m, a.y0_m) == (b.x0_m, b.y0_m)
    assert a.top_m.shape == c.top_m.shape  # the grid depends only on the wire and params
    assert not np.array_equal(a.top_m, c.top_m)
    # a crown's top is centre + half_depth * sqrt(1 - d2) <= centre + half_depth = H <= H_max
    for r in (a, c):
        assert r.max_top_m <= params.tree_height_max_m + 1e-12
        assert r.max_top_m > 0.0
        # where there is foliage, it lies between base and top, above the ground
        foliage = r.top_m > r.base_m
        assert np.all(r.base_m[foliage] >= 0.0)
        # crowns span at most crown_depth_fraction * H_max = 0.45 * 22 = 9.9 m vertically
        # per crown; with overlaps the column may be deeper but never above H_max
        assert np.all(r.top_m <= params.tree_height_max_m + 1e-12)


def test_synthetic_canopy_raster_covers_the_stand():
    params = Canopy(lateral_extent_m=12.0, margin_m=25.0)
    wire = Wire()  # 30 m flat, azimuth 90 (east)
    r = can.synthetic_canopy(params, wire, np.random.default_rng(0))
    # pad = margin 25 + lateral 12 + crown radius max 5 = 42 m;
    # x from 0 - 42 to 30 + 42 (ux = sin 90 = 1), y from -42 to 42 (uy = cos 90 ~ 0)
    assert r.x0_m == pytest.approx(-42.0, abs=1e-9)
    assert r.y0_m == pytest.approx(-42.0, abs=1e-9)
    # nx = ceil((72 + 42) / 0.5) = 228, ny = ceil(84 / 0.5) = 168
    assert r.top_m.shape == (168, 228)


# =====================================================================================
# field
# =====================================================================================
def test_wire_positions():
    x = fld.wire_positions_m(30.0, 0.25)
    # 30 / 0.25 = 120 intervals -> 121 points
    assert x.size == 121
    assert x[0] == 0.0 and x[-1] == 30.0
    np.testing.assert_allclose(np.diff(x), 0.25, rtol=1e-12)
    # 10 / 3 = 3.33 intervals -> 4 intervals of 2.5 m (at most 3 m apart) -> 5 points
    y = fld.wire_positions_m(10.0, 3.0)
    np.testing.assert_allclose(y, [0.0, 2.5, 5.0, 7.5, 10.0])


def test_open_sky_field_uniform_and_dark_at_night():
    # the linear, reflection-free panel: the hand-computed chain below (the cover and low light: tests/environment)
    sc = Scenario(canopy=Canopy(source="none"), panel={"iam_model": "none", "low_light": "none"})
    pf = fld.PowerField(sc, np.random.default_rng(0))
    assert pf.raster is None
    df = pf.field_at(_solar_noon_and_midnight_june21())
    assert df.pv_mpp_w.shape == (2, 121)
    noon, night = df.pv_mpp_w
    # open sky: the same at every position
    assert np.all(noon == noon[0])
    assert noon[0] > 0.0
    assert np.all(night == 0.0)
    # noon value by the chain of formulas: horizontal panel, E = DNI cos z + DHI;
    # T_cell = 20 + E / (25 + 6.84 * 1); P = 2.0 * E/1000 * (1 - 0.004 (T_cell - 25))
    sun = weather.sun_and_clear_sky(sc, _solar_noon_and_midnight_june21())
    e = sun.dni_w_m2[0] * math.cos(math.radians(sun.zenith_deg[0])) + sun.dhi_w_m2[0]
    t_cell = 20.0 + e / (25.0 + 6.84 * 1.0)
    p = 2.0 * e / 1000.0 * (1.0 - 0.004 * (t_cell - 25.0))
    assert noon[0] == pytest.approx(p, rel=1e-9)
    # a horizontal panel under a clear sky at 80 deg elevation: E roughly 900-1100 W/m2,
    # so P roughly 2 * 0.9 .. 2 * 1.1 less a few % for heat
    assert 1.6 < noon[0] < 2.2


def test_open_sky_day_field_uniform():
    sc = Scenario(canopy=Canopy(source="none"), simulation={"duration_days": 1.0, "step_s": 3600.0})
    pf = fld.PowerField(sc, np.random.default_rng(0))
    df = pf.day(0)
    assert df.n_steps == 24
    # each row is constant over positions
    assert np.all(df.pv_mpp_w == df.pv_mpp_w[:, :1])
    # dark where the sun is well down, i.e. the midnight hour, lit at midday
    assert np.all(df.pv_mpp_w[df.sun_elevation_deg < -1.0] == 0.0)
    assert df.pv_mpp_w.max() > 1.0


# =====================================================================================
# mppt and converters
# =====================================================================================
def test_mppt_tracked_power_ideal():
    # model ideal: 0.98 * 1.5 W = 1.47 W, whatever the light
    from raccoonsim.schema.scenario import Mppt, Panel

    mp = mppt.MpptParams.from_scenario(Mppt(model="ideal", tracking_efficiency=0.98), Panel())
    assert float(mppt.tracked_power_at_w(1.5, mp)) == pytest.approx(1.47, rel=1e-12)
    np.testing.assert_allclose(mppt.tracked_power_at_w(np.array([0.05, 2.0]), mp), [0.049, 1.96], rtol=1e-12)


def test_mppt_unsettled_linear_climb():
    # from 0.2 W to 1.0 W over 0.05 s: half-way (0.025 s) is 0.2 + 0.8 * 0.5 = 0.6 W
    assert float(mppt.unsettled_power_w(0.2, 1.0, 0.025, 0.05)) == pytest.approx(0.6, rel=1e-12)
    # a quarter of the way: 0.2 + 0.8 * 0.25 = 0.4
    assert float(mppt.unsettled_power_w(0.2, 1.0, 0.0125, 0.05)) == pytest.approx(0.4, rel=1e-12)
    # at the start: the old power; at and after settling: the new one
    assert float(mppt.unsettled_power_w(0.2, 1.0, 0.0, 0.05)) == pytest.approx(0.2, rel=1e-12)
    assert float(mppt.unsettled_power_w(0.2, 1.0, 0.05, 0.05)) == pytest.approx(1.0, rel=1e-12)
    assert float(mppt.unsettled_power_w(0.2, 1.0, 3.0, 0.05)) == pytest.approx(1.0, rel=1e-12)
    # climbing down works the same: 1.0 -> 0.2, half-way 0.6
    assert float(mppt.unsettled_power_w(1.0, 0.2, 0.025, 0.05)) == pytest.approx(0.6, rel=1e-12)


def test_mppt_zero_settling_is_settled():
    assert float(mppt.unsettled_power_w(0.2, 1.0, 0.0, 0.0)) == 1.0
    assert float(mppt.unsettled_power_w(0.2, 1.0, 0.01, 0.0)) == 1.0


def test_mppt_battery_side():
    # 0.9 * 1.47 = 1.323
    assert float(mppt.battery_side_w(1.47, 0.9)) == pytest.approx(1.323, rel=1e-12)


def test_converter_input_power_and_loss_constant_efficiency():
    # P_in = P_out / eta = 0.9 / 0.9 = 1.0; loss = 1.0 - 0.9 = 0.1; 2 W out at 80 %: 2.5 = 2 + 0.5
    p9, p8 = conv.ConverterParams(0.9, 12.0), conv.ConverterParams(0.8, 12.0)
    assert float(conv.drawn_w(0.9, p9)) == pytest.approx(1.0, rel=1e-12)
    assert float(conv.dissipated_w(0.9, p9)) == pytest.approx(0.1, rel=1e-12)
    assert float(conv.drawn_w(2.0, p8)) == pytest.approx(2.5, rel=1e-12)
    assert float(conv.dissipated_w(2.0, p8)) == pytest.approx(0.5, rel=1e-12)


# =====================================================================================
# battery
# =====================================================================================
# A fixed test table (4.0-8.2 V, the package's former hand-made curve), typed in: the hand
# computations below are worked out on it (the model's arithmetic holds for any table). The
# packaged curve (two LG M50 cells, tests/hardware/test_ocv_chen2020.py) is checked apart.
SOC_KNOTS = [0.000, 0.005, 0.010, 0.020, 0.050, 0.100, 0.200, 0.300, 0.400, 0.500, 0.600, 0.700, 0.800,
             0.900, 1.000]
OCV_KNOTS = [4.00, 5.20, 5.80, 6.20, 6.60, 6.90, 7.10, 7.24, 7.36, 7.46, 7.58, 7.72, 7.86, 8.02, 8.20]


def _on_test_table(p: bat.BatteryParams) -> bat.BatteryParams:
    """``p`` with the typed-in table and no BMS cut-off (the floor is v_min = 4.0 V)."""
    return dataclasses.replace(p, soc_knots=tuple(SOC_KNOTS), ocv_knots_v=tuple(OCV_KNOTS), cutoff_v=0.0)


@pytest.fixture
def bp() -> bat.BatteryParams:
    return _on_test_table(bat.BatteryParams.from_scenario(Scenario().battery))


@pytest.fixture
def bp_r0() -> bat.BatteryParams:
    """The R0-only special case of the Thevenin model (no RC pair, every charge stored, no
    self-discharge), for which the step checks below are computed by hand; the full model
    is tested in tests/test_battery.py."""
    return _on_test_table(bat.BatteryParams.from_scenario(Battery(rc1_resistance_ohm=0.0, rc2_resistance_ohm=0.0,
                                                                  coulombic_efficiency=1.0,
                                                                  self_discharge_per_month=0.0)))


def _my_ocv(soc):
    """Piecewise-linear interpolation by hand over the typed-in knots."""
    for k in range(len(SOC_KNOTS) - 1):
        s0, s1 = SOC_KNOTS[k], SOC_KNOTS[k + 1]
        if s0 <= soc <= s1:
            return OCV_KNOTS[k] + (OCV_KNOTS[k + 1] - OCV_KNOTS[k]) * (soc - s0) / (s1 - s0)
    raise ValueError(soc)


def _my_integral_ocv(soc):
    """integral_0^soc OCV(s) ds by the trapezoid rule (exact for a piecewise-linear OCV)."""
    total = 0.0
    for k in range(len(SOC_KNOTS) - 1):
        s0, s1 = SOC_KNOTS[k], SOC_KNOTS[k + 1]
        if soc <= s0:
            break
        hi = min(s1, soc)
        total += 0.5 * (OCV_KNOTS[k] + _my_ocv(hi)) * (hi - s0)
    return total


def test_ocv_table_loaded():
    # the packaged table's first rows and last, typed in from raccoonsim/data/ocv_2s_li_ion.csv
    s, v = bat.load_ocv_table()
    np.testing.assert_allclose(s[:3], [0.0, 0.0015625, 0.003125], rtol=1e-15)
    np.testing.assert_allclose(v[:3], [5.000000, 5.075875, 5.147826], rtol=1e-15)
    assert (s[-1], v[-1]) == (1.0, 8.4) and np.all(np.diff(v) > 0)


def test_ocv_endpoints(bp):
    # the default pack: SOC 0 at the BMS cut-off, SOC 1 at the charge voltage
    default = bat.BatteryParams.from_scenario(Scenario().battery)
    assert float(bat.ocv_v(0.0, default)) == default.cutoff_v == 5.0
    assert float(bat.ocv_v(1.0, default)) == default.v_max == 8.2
    # on the test table: between knots 0.55 -> (7.46 + 7.58) / 2 = 7.52
    assert float(bat.ocv_v(0.0, bp)) == pytest.approx(4.0, abs=1e-12)
    assert float(bat.ocv_v(0.55, bp)) == pytest.approx(7.52, abs=1e-12)


def test_ocv_window_cut_from_the_table():
    p = bat.BatteryParams.from_scenario(Battery(cutoff_v=6.0, v_max=8.0))
    s, v = bat.load_ocv_table()
    # the table's SOC at 6.0 V and 8.0 V, by linear interpolation of the rows around them
    def soc_at(x):
        k = int(np.searchsorted(v, x)) - 1
        return s[k] + (s[k + 1] - s[k]) * (x - v[k]) / (v[k + 1] - v[k])
    lo, hi = soc_at(6.0), soc_at(8.0)
    assert float(bat.ocv_v(0.0, p)) == 6.0 and float(bat.ocv_v(1.0, p)) == 8.0
    mid = lo + 0.5 * (hi - lo)  # the window's SOC 0.5 is the table's mid
    k = int(np.searchsorted(s, mid)) - 1
    assert float(bat.ocv_v(0.5, p)) == pytest.approx(v[k] + (v[k + 1] - v[k]) * (mid - s[k]) / (s[k + 1] - s[k]),
                                                     abs=1e-12)


def test_stored_energy_full_is_capacity_times_trapezoid(bp):
    # trapezoid over the knots with an explicit loop
    area = 0.0
    for k in range(len(SOC_KNOTS) - 1):
        area += 0.5 * (OCV_KNOTS[k] + OCV_KNOTS[k + 1]) * (SOC_KNOTS[k + 1] - SOC_KNOTS[k])
    # (area comes to ~7.37 V, an average pack voltage; 2 Ah * 7.37 V ~ 14.7 Wh)
    assert 7.0 < area < 7.6
    assert float(bat.stored_energy_wh(1.0, bp)) == pytest.approx(2.0 * area, rel=1e-12)
    assert float(bat.stored_energy_wh(0.0, bp)) == 0.0


@pytest.mark.parametrize("soc", [0.003, 0.25, 0.55, 0.93])
def test_stored_energy_partial(bp, soc):
    # e.g. 0.25: trapezoids up to 0.2 plus 0.05 * (7.10 + 7.17) / 2 (OCV(0.25) = 7.17)
    assert float(bat.stored_energy_wh(soc, bp)) == pytest.approx(2.0 * _my_integral_ocv(soc), rel=1e-12)


def test_current_for_power_by_substitution():
    for ocv, r, p in [(7.4, 0.15, 1.0), (7.4, 0.15, -1.0), (5.0, 0.3, 3.0), (8.0, 0.05, -40.0)]:
        i = bat.current_for_power_a(ocv, r, p)
        # R I^2 + OCV I = P
        assert r * i * i + ocv * i == pytest.approx(p, rel=1e-12)
        assert math.copysign(1.0, i) == math.copysign(1.0, p)


def test_current_for_power_quadratic_formula():
    # OCV = 7.4, R = 0.15
    # P = +1: disc = 7.4^2 + 4 * 0.15 * 1 = 54.76 + 0.6 = 55.36, sqrt = 7.4404301
    #         I = (-7.4 + 7.4404301) / 0.3 = 0.1347670 A
    i_c = (-7.4 + math.sqrt(55.36)) / (2 * 0.15)
    assert i_c == pytest.approx(0.134767, abs=1e-6)
    assert bat.current_for_power_a(7.4, 0.15, 1.0) == pytest.approx(i_c, rel=1e-12)
    # P = -1: disc = 54.76 - 0.6 = 54.16, sqrt = 7.3593478
    #         I = (-7.4 + 7.3593478) / 0.3 = -0.1355073 A
    i_d = (-7.4 + math.sqrt(54.16)) / (2 * 0.15)
    assert i_d == pytest.approx(-0.135507, abs=1e-6)
    assert bat.current_for_power_a(7.4, 0.15, -1.0) == pytest.approx(i_d, rel=1e-12)
    # zero resistance: I = P / OCV
    assert bat.current_for_power_a(7.4, 0.0, 1.0) == pytest.approx(1.0 / 7.4, rel=1e-12)


def test_current_for_power_nan_beyond_max_discharge():
    # the most the pack can deliver: OCV^2 / (4 R) = 54.76 / 0.6 = 91.2667 W
    p_max = 7.4 ** 2 / (4 * 0.15)
    assert p_max == pytest.approx(91.2667, abs=1e-4)
    assert math.isnan(bat.current_for_power_a(7.4, 0.15, -(p_max + 0.5)))
    assert math.isnan(bat.current_for_power_a(7.4, 0.15, -100.0))
    # just inside: a real current, close to -OCV / (2R) = -24.67 A
    i = bat.current_for_power_a(7.4, 0.15, -(p_max - 0.01))
    assert not math.isnan(i)
    assert i == pytest.approx(-7.4 / 0.3, rel=0.02)


def test_step_charging_one_hour_moves_soc_by_coulomb_count(bp_r0):
    # 1 W into a pack at SOC 0.5 for one hour: I ~ 1 / 7.5 = 0.133 A,
    # dSOC = I * 3600 / (3600 * 2 Ah) ~ 0.0667
    res = bat.step(0.5, 1.0, 3600.0, bp_r0)
    assert res.feasible and not res.limited
    assert res.soc - 0.5 == pytest.approx(res.current_a * 3600.0 / (3600.0 * 2.0), rel=1e-12)
    # the current is the quadratic root with OCV between OCV(0.5) = 7.46 and
    # OCV(0.5667) = 7.46 + 0.667 * 0.12 = 7.54: 1 / 7.54 = 0.1326 .. 1 / 7.46 = 0.1340
    assert 0.1320 < res.current_a < 0.1341
    assert 0.0655 < res.soc - 0.5 < 0.0675
    # accepted power is the requested power
    assert res.power_w == pytest.approx(1.0, rel=1e-12)
    assert res.loss_w == pytest.approx(res.current_a ** 2 * 0.15, rel=1e-12)
    # terminal voltage above OCV when charging: V = OCV_mid + I R
    assert res.voltage_v == pytest.approx(res.power_w / res.current_a, rel=1e-12)


@pytest.mark.parametrize("soc, p", [(0.51, 1.0), (0.51, -1.0), (0.75, 0.6), (0.33, -3.0)])
def test_step_energy_balance(bp_r0, soc, p):
    # P dt = (E(end) - E(start)) * 3600 + I^2 R dt, steps inside one table segment
    dt = 60.0
    res = bat.step(soc, p, dt, bp_r0)
    assert res.feasible and not res.limited
    de_j = (float(bat.stored_energy_wh(res.soc, bp_r0)) - float(bat.stored_energy_wh(soc, bp_r0))) * 3600.0
    lhs = res.power_w * dt
    rhs = de_j + res.current_a ** 2 * 0.15 * dt
    assert lhs == pytest.approx(p * dt, rel=1e-12)
    assert rhs == pytest.approx(lhs, rel=1e-6)


def test_step_energy_balance_over_an_hour_of_minutes(bp_r0):
    # sixty 1-minute steps of 1 W from SOC 0.51 (stays in the 0.5-0.6 segment: +0.067)
    soc, dt = 0.51, 60.0
    e_in = loss = 0.0
    for _ in range(60):
        res = bat.step(soc, 1.0, dt, bp_r0)
        assert res.feasible and not res.limited
        e_in += res.power_w * dt
        loss += res.loss_w * dt
        soc = res.soc
    # 1 W for an hour = 3600 J
    assert e_in == pytest.approx(3600.0, rel=1e-12)
    de_j = (float(bat.stored_energy_wh(soc, bp_r0)) - float(bat.stored_energy_wh(0.51, bp_r0))) * 3600.0
    assert de_j + loss == pytest.approx(e_in, rel=1e-6)
    # loss ~ (1/7.5)^2 * 0.15 * 3600 = 9.6 J
    assert loss == pytest.approx((1 / 7.5) ** 2 * 0.15 * 3600.0, rel=0.03)


def test_step_full_pack_accepts_nothing(bp_r0):
    res = bat.step(1.0, 2.0, 60.0, bp_r0)
    assert res.feasible
    assert res.limited
    assert res.power_w == 0.0
    assert res.current_a == 0.0
    assert res.soc == 1.0


def test_step_near_vmax_is_cv_limited(bp_r0):
    # SOC 0.99: OCV = 8.02 + 0.9 * 0.18 = 8.182 V. 8 W unlimited would be ~0.97 A and
    # V = 8.182 + 0.97 * 0.15 = 8.33 V > 8.2 -> the CV limit cuts it to
    # ~(8.2 - 8.182) / 0.15 = 0.12 A
    assert _my_ocv(0.99) == pytest.approx(8.182, abs=1e-12)
    res = bat.step(0.99, 8.0, 60.0, bp_r0)
    assert res.feasible
    assert res.limited
    assert res.voltage_v <= 8.2 + 1e-6
    assert 0.0 < res.current_a < 0.13
    assert res.power_w < 8.0
    assert res.power_w == pytest.approx(res.voltage_v * res.current_a, rel=1e-12)
    assert res.soc <= 1.0


def test_step_discharge_empty_pack_infeasible(bp_r0):
    res = bat.step(0.0, -0.5, 60.0, bp_r0)
    assert not res.feasible
    assert res.power_w == 0.0 and res.current_a == 0.0
    assert res.soc == 0.0


def test_step_discharge_beyond_max_power_infeasible(bp_r0):
    # SOC 0.5: OCV 7.46, max deliverable 7.46^2 / (4 * 0.15) = 55.6516 / 0.6 = 92.75 W
    res = bat.step(0.5, -100.0, 1.0, bp_r0)
    assert not res.feasible
    assert res.power_w == 0.0
    assert res.soc == 0.5


def test_step_charge_current_limit(bp_r0):
    # 20 W at SOC 0.5: 0.15 I^2 + 7.46 I = 20 -> I = (-7.46 + sqrt(55.65 + 12)) / 0.3 = 2.55 A
    # V = 7.46 + 2.55 * 0.15 = 7.84 < 8.2 (no CV), so CC cuts it to 1.0 A
    res = bat.step(0.5, 20.0, 60.0, bp_r0)
    assert res.feasible and res.limited
    assert res.current_a == pytest.approx(1.0, rel=1e-12)
    assert res.current_a <= bp_r0.max_charge_current_a + 1e-12
    # V = OCV_mid + 1.0 * 0.15, OCV_mid = OCV(0.5 + 0.5 * 60 / 7200) = 7.46 + 0.0041667 * 1.2
    v = _my_ocv(0.5 + 0.5 * 1.0 * 60.0 / 7200.0) + 0.15
    assert res.voltage_v == pytest.approx(v, rel=1e-12)
    assert res.power_w == pytest.approx(v * 1.0, rel=1e-12)
    # dSOC = 1 A * 60 s / 7200 C
    assert res.soc == pytest.approx(0.5 + 60.0 / 7200.0, rel=1e-12)


# =====================================================================================
# motor
# =====================================================================================
def _motor(mu=0.05, mass=1.5, kp=0.15, ki=4.0):
    return mot.MotorParams(mass_kg=mass, speed_m_s=1.0 / 60.0, friction_coefficient=mu, gear_ratio=28.0,
                           gear_efficiency=0.35, wheel_radius_m=0.02, kt_n_m_a=0.2, resistance_ohm=8.0,
                           no_load_current_a=0.03, inertia_kg_m2=2e-5, pid_kp=kp, pid_ki=ki, pid_kd=0.0,
                           pid_period_s=0.01, rail_v=12.0)


def test_force_flat_wire_is_friction():
    p = _motor()
    # F = 0.05 * 1.5 * 9.80665 = 0.73549875 N, either direction
    f = 0.05 * 1.5 * 9.80665
    assert f == pytest.approx(0.73549875, rel=1e-12)
    assert float(mot.drive_force_n(0.0, 1, p)) == pytest.approx(f, rel=1e-12)
    assert float(mot.drive_force_n(0.0, -1, p)) == pytest.approx(f, rel=1e-12)


def test_force_climbing_adds_weight_component():
    p = _motor()
    # F = mu m g cos40 + m g sin40 = 0.05*1.5*9.80665*0.76604 + 1.5*9.80665*0.64279
    #   = 0.56343 + 9.45539 = 10.01881 N
    c, s = math.cos(math.radians(40.0)), math.sin(math.radians(40.0))
    f = 0.05 * 1.5 * G * c + 1.5 * G * s
    assert f == pytest.approx(10.01881, abs=1e-5)
    assert float(mot.drive_force_n(math.radians(40.0), 1, p)) == pytest.approx(f, rel=1e-12)


def test_force_descending_is_friction_only():
    p = _motor()
    # self-locking worm: gravity does not help; F = mu m g cos40 = 0.56343 N
    f = 0.05 * 1.5 * G * math.cos(math.radians(40.0))
    assert float(mot.drive_force_n(math.radians(40.0), -1, p)) == pytest.approx(f, rel=1e-12)
    assert float(mot.drive_force_n(math.radians(40.0), -1, p)) > 0.0


def test_force_on_a_wire_sloping_down_toward_b():
    # a negative slope: moving toward A (-1) is the climb
    p = _motor()
    th = math.radians(-40.0)
    c, s = math.cos(math.radians(40.0)), math.sin(math.radians(40.0))
    assert float(mot.drive_force_n(th, -1, p)) == pytest.approx(0.05 * 1.5 * G * c + 1.5 * G * s, rel=1e-12)
    assert float(mot.drive_force_n(th, 1, p)) == pytest.approx(0.05 * 1.5 * G * c, rel=1e-12)


def test_motor_electrical_power():
    p = _motor()
    # DC motor at cruise: I = F r / (N eta kt) + I0, V_m = I R + ke omega, P = V_m I
    # level: I = 0.73549875 * 0.02 / (28 * 0.35 * 0.2) + 0.03 = 0.0075051 + 0.03 = 0.0375051 A
    #        V_m = 0.0375051 * 8 + 0.2 * 23.3333 = 0.300041 + 4.666667 = 4.966707 V
    #        P = 4.966707 * 0.0375051 = 0.186277 W
    i = 0.05 * 1.5 * G * 0.02 / (28 * 0.35 * 0.2) + 0.03
    want = (i * 8 + 0.2 * 70.0 / 3.0) * i
    assert want == pytest.approx(0.186277, abs=1e-6)
    assert float(mot.motor_electrical_power_w(0.0, 1, p)) == pytest.approx(want, rel=1e-12)
    # 40 deg climb: F = 0.563427 + 9.455388 = 10.018814 N -> I = 0.1022328 + 0.03 = 0.1322328 A,
    #   V_m = 1.057863 + 4.666667 = 5.724529 V, P = 5.724529 * 0.1322328 = 0.756971 W
    f40 = 0.05 * 1.5 * G * math.cos(math.radians(40)) + 1.5 * G * math.sin(math.radians(40))
    i40 = f40 * 0.02 / (28 * 0.35 * 0.2) + 0.03
    assert float(mot.motor_electrical_power_w(math.radians(40), 1, p)) == pytest.approx(
        (i40 * 8 + 0.2 * 70.0 / 3.0) * i40, rel=1e-12)
    assert float(mot.motor_electrical_power_w(math.radians(40), 1, p)) == pytest.approx(0.756971, abs=1e-6)


def test_motor_shaft_speed_and_torque():
    p = _motor()
    # omega = v / r * N = (1/60) / 0.02 * 28 = 0.8333 * 28 = 23.333 rad/s
    assert mot.motor_shaft_speed_rad_s(p) == pytest.approx(70.0 / 3.0, rel=1e-12)
    # tau = F r / (N eta_g) = 0.73549875 * 0.02 / (28 * 0.35) = 0.01471 / 9.8 = 0.001501 N m
    assert float(mot.motor_torque_n_m(0.0, 1, p)) == pytest.approx(0.05 * 1.5 * G * 0.02 / 9.8, rel=1e-12)
    # consistency: tau * omega = F v / eta_g (shaft power)
    assert float(mot.motor_torque_n_m(0.0, 1, p)) * mot.motor_shaft_speed_rad_s(p) == pytest.approx(
        0.05 * 1.5 * G / 60 / 0.35, rel=1e-12)


def test_move_duration():
    p = _motor()
    # 7.8 m at 1 m/min = 7.8 min = 468 s; direction does not matter
    assert float(mot.move_duration_s(7.8, p)) == pytest.approx(468.0, rel=1e-12)
    assert float(mot.move_duration_s(-7.8, p)) == pytest.approx(468.0, rel=1e-12)
    assert float(mot.move_duration_s(0.0, p)) == 0.0


def test_motor_params_from_scenario():
    r = Scenario().robot
    p = mot.MotorParams.from_scenario(r, rail_v=12.0)
    assert p.mass_kg == 1.5 and p.gear_ratio == 28.0 and p.rail_v == 12.0
    assert p.kt_n_m_a == 0.2 and p.resistance_ohm == 8.0 and p.pid_period_s == 0.01
    assert p.speed_m_s == pytest.approx(1 / 60)
    assert p == _motor()  # the scenario's defaults are the hand-computed tests' numbers


def test_step_energy_balance_exact_across_a_knot(bp_r0):
    # The step-mean OCV is the exact mean of the table over [SOC0, SOC1] (for constant current
    # SOC is linear in time), found by iterating the current to convergence, so the balance
    # P dt = dE_stored + I^2 R0 dt holds to round-off even for one long step across a knot.
    # (The former predictor-midpoint scheme left ~3e-5 here: OCV taken at a mid SOC off by
    # 1.8e-4, and the kink at SOC 0.5 not integrated.) 1 W for 1 h from SOC 0.48: +0.066,
    # across the 0.5 knot where the slope changes from 1.0 to 1.2 V per unit SOC.
    for dt in (3600.0, 1800.0):
        r = bat.step(0.48, 1.0, dt, bp_r0)
        assert r.feasible and not r.limited
        assert r.soc > 0.5  # crossed the knot
        de = (float(bat.stored_energy_wh(r.soc, bp_r0)) - float(bat.stored_energy_wh(0.48, bp_r0))) * 3600.0
        assert de + r.current_a ** 2 * 0.15 * dt == pytest.approx(1.0 * dt, rel=1e-10)


# ---- analytic checks of the canopy against a uniform slab of foliage ------------------------
def _slab(base_m=10.0, top_m=12.0, half_width_m=400.0, cell_m=1.0, lad=1.0, g=0.5):
    n = int(2 * half_width_m / cell_m)
    from raccoonsim.environment.canopy import CanopyRaster

    return CanopyRaster(x0_m=-half_width_m, y0_m=-half_width_m, cell_size_m=cell_m,
                        top_m=np.full((n, n), top_m), base_m=np.full((n, n), base_m),
                        leaf_area_density_m2_m3=lad, extinction_coefficient=g)


@pytest.mark.parametrize("elevation_deg", [90.0, 60.0, 30.0, 15.0])
def test_beam_through_a_slab_follows_beer_lambert_with_the_slant_path(elevation_deg):
    from raccoonsim.environment.canopy import beam_transmittance

    # a 2 m thick slab 2 m above the point: path = 2 / sin(el); tau = G * LAD * path
    raster = _slab()
    pts = np.array([[0.0, 0.0, 8.0]])
    t = beam_transmittance(raster, pts, np.array([135.0]), np.array([elevation_deg]))[0, 0]
    path = 2.0 / np.sin(np.radians(elevation_deg))
    # the ray march counts half-cell (0.5 m) samples: path known to within one sample
    lo, hi = np.exp(-0.5 * (path + 0.5)), np.exp(-0.5 * max(path - 0.5, 0.0))
    assert lo <= t <= hi


def test_sky_view_under_a_slab_matches_the_exponential_integral():
    from scipy.special import expn

    from raccoonsim.environment.canopy import sky_view_fraction

    # cosine-weighted transmittance of an isotropic sky through a slab of optical depth tau:
    # (1/pi) * int exp(-tau / cos t) cos t dOmega = 2 * E3(tau)   (Chandrasekhar 1960, ch. 1)
    raster = _slab(lad=1.0, g=0.5)  # tau = 0.5 * 1.0 * 2 m = 1.0  -> 2 E3(1) = 0.2194
    pts = np.array([[0.0, 0.0, 8.0]])
    fine = sky_view_fraction(raster, pts, n_zenith=32, n_azimuth=16)[0]
    assert fine == pytest.approx(2 * expn(3, 1.0), rel=0.02)
    default = sky_view_fraction(raster, pts)[0]  # the engine's 8 x 24 sampling
    assert default == pytest.approx(2 * expn(3, 1.0), rel=0.06)


def test_charger_inverse_and_loss_by_hand():
    from raccoonsim.hardware import mppt

    # 1.2 W from the panel at 90 %: 1.08 W toward the battery, 0.12 W lost; and back again
    assert mppt.battery_side_w(1.2, 0.9) == pytest.approx(1.08)
    assert mppt.charger_loss_w(1.2, 0.9) == pytest.approx(0.12)
    assert mppt.panel_for_battery_side_w(1.08, 0.9) == pytest.approx(1.2)
    arr = np.array([0.0, 1.2])
    np.testing.assert_allclose(mppt.charger_loss_w(arr, 0.9), [0.0, 0.12])
