"""The canopy against analytic geometry, and canopy height models, seasons, LAI, trunks and the cache.

Every expected number is worked out in the test (arithmetic in the comments), from analytic
geometry, or from an independent pvlib computation, never from a run of the code under test.
Coordinates as in :mod:`raccoonsim.canopy`: x east, y north, z up, origin under anchor A;
raster row i spans y0 + i*c .. y0 + (i+1)*c and column j spans x0 + j*c .. x0 + (j+1)*c.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pvlib
import pytest
import yaml
from scipy.integrate import quad

import raccoonsim
from raccoonsim.environment import canopy as can
from raccoonsim.environment import field as fld
from raccoonsim.cli import main
from raccoonsim.errors import ScenarioError
from raccoonsim.config.loading import load_scenario, scenario_from_dict
from raccoonsim.schema.scenario import Canopy, Scenario, Wire
from _util import one_line_error
from raccoonsim.hardware import panel
from raccoonsim.environment import weather


def _raster(top, base, *, x0=0.0, y0=0.0, cell=1.0, lad=1.0, g=0.5, lad_grid=None, opaque=None):
    return can.CanopyRaster(x0_m=x0, y0_m=y0, cell_size_m=cell, top_m=np.asarray(top, dtype=float),
                            base_m=np.asarray(base, dtype=float), leaf_area_density_m2_m3=lad,
                            extinction_coefficient=g, lad_m2_m3=lad_grid, opaque_top_m=opaque)


def _slab(z1, z2, half_width_m, cell_m, lad=1.0, g=0.5, lad_grid=None):
    """Foliage between z1 and z2 everywhere over a square raster centred on the origin."""
    n = round(2 * half_width_m / cell_m)
    return _raster(np.full((n, n), z2), np.full((n, n), z1), x0=-half_width_m, y0=-half_width_m, cell=cell_m,
                   lad=lad, g=g, lad_grid=lad_grid)


# =====================================================================================
# 1. an opaque wall: the shadow edge from the wall's near and far faces
# =====================================================================================
def _wall_raster(distance_m=10.0, wall_top_m=10.0, cell=0.5):
    """A 40 x 50 m raster with an opaque wall filling the row y in [-D - c, -D] (all columns)."""
    ny, nx = round(50 / cell), round(40 / cell)
    y0 = -30.0
    opaque = np.zeros((ny, nx))
    row = round((-distance_m - cell - y0) / cell)  # (-10 - 0.5 + 30) / 0.5 = row 39: y in [-10.5, -10]
    assert y0 + row * cell == pytest.approx(-distance_m - cell)
    opaque[row, :] = wall_top_m
    zeros = np.zeros((ny, nx))
    return _raster(zeros, zeros, x0=-20.0, y0=y0, cell=cell, opaque=opaque)


def test_opaque_wall_due_south_blocks_exactly_below_its_faces():
    d, wall_top, h, cell = 10.0, 10.0, 2.0, 0.5
    r = _wall_raster(d, wall_top, cell)
    pts = np.array([[0.3, 0.1, h]])
    # Toward the south the ray is at height h + y * tan(el) at horizontal distance y. It is
    # below the wall's top over the whole wall (and so blocked, whatever the sampling) when
    # even the far face y = D + c is passed below H: tan(el) < (H - h) / (D + c) = 8 / 10.5,
    # el < 37.30 deg; it clears the near face y = D when tan(el) > (H - h) / D = 8 / 10,
    # el > 38.66 deg. (Half-cell steps move the ray 0.5 c cos(el) < c horizontally, so a
    # ray through the wall's row always has a sample in it.)
    lo = math.degrees(math.atan((wall_top - h) / (d + cell)))
    hi = math.degrees(math.atan((wall_top - h) / d))
    assert lo == pytest.approx(37.304, abs=1e-3) and hi == pytest.approx(38.660, abs=1e-3)
    els = np.arange(0.5, 90.0, 0.25)
    t = can.beam_transmittance(r, pts, np.full(els.size, 180.0), els)[:, 0]
    below, above = els < lo, els > hi
    assert below.sum() > 100 and above.sum() > 100
    assert np.all(t[below] == 0.0)
    assert np.all(t[above] == 1.0)  # no foliage anywhere: exp(0) = 1 exactly
    # in between: blocked or not, nothing else
    assert set(np.unique(t[~below & ~above])) <= {0.0, 1.0}


def test_opaque_wall_never_blocks_the_sun_from_the_north_or_behind_its_ends():
    r = _wall_raster()
    pts = np.array([[0.3, 0.1, 2.0], [0.3, -2.1, 2.0]])
    els = np.arange(0.5, 90.0, 0.5)
    # the wall lies to the south of both points: toward the north nothing is in the way
    t = can.beam_transmittance(r, pts, np.zeros(els.size), els)
    assert np.all(t == 1.0)
    # toward the east the ray runs along y = 0.1 (or -2.1), never entering the wall's row
    t_east = can.beam_transmittance(r, pts, np.full(els.size, 90.0), els)
    assert np.all(t_east == 1.0)


# =====================================================================================
# 2. a uniform slab of leaves: Beer-Lambert with the slant path
# =====================================================================================
SLAB = {"z1": 4.0, "z2": 10.0, "h": 2.0, "lad": 0.4, "g": 0.5, "cell": 0.25}


@pytest.fixture(scope="module")
def slab_case():
    s = SLAB
    # at 30 deg the ray leaves the slab top (10 - 2) / tan 30 = 13.9 m away: a 40 m square suffices
    return _slab(s["z1"], s["z2"], 20.0, s["cell"], lad=s["lad"], g=s["g"])


SLAB_ELEVATIONS = np.array([30.0, 40.0, 50.0, 60.0, 75.0, 90.0])


def test_slab_optical_depth_is_beer_lambert_with_the_slant_path(slab_case):
    s = SLAB
    pts = np.array([[0.1, 0.05, s["h"]]])
    t = can.beam_transmittance(slab_case, pts, np.full(SLAB_ELEVATIONS.size, 200.0), SLAB_ELEVATIONS)[:, 0]
    # tau = G * LAD * d / sin(el), d = 6 m: 0.5 * 0.4 * 6 = 1.2 at the zenith, 2.4 at 30 deg
    tau = s["g"] * s["lad"] * (s["z2"] - s["z1"]) / np.sin(np.radians(SLAB_ELEVATIONS))
    assert tau[0] == pytest.approx(2.4) and tau[-1] == pytest.approx(1.2)
    got = -np.log(t)
    # samples sit every dt = c / 2 = 0.125 m along the ray, so the number inside the slab is
    # within one of path / dt: the optical depth is known to G * LAD * dt = 0.025, which is
    # at most 0.025 / 1.2 = 2.1 % of tau (the rule of thumb: 5 %)
    dt = s["cell"] / 2.0
    assert np.all(np.abs(got - tau) <= s["g"] * s["lad"] * dt + 1e-9)
    np.testing.assert_allclose(got, tau, rtol=0.05)


def test_slab_per_cell_lad_equal_everywhere_matches_and_doubling_squares(slab_case):
    s = SLAB
    pts = np.array([[0.1, 0.05, s["h"]], [-3.0, 2.0, s["h"]]])
    az = np.full(SLAB_ELEVATIONS.size, 200.0)
    t_scalar = can.beam_transmittance(slab_case, pts, az, SLAB_ELEVATIONS)
    shape = slab_case.top_m.shape
    same = _slab(s["z1"], s["z2"], 20.0, s["cell"], lad=99.0, g=s["g"], lad_grid=np.full(shape, s["lad"]))
    # the per-cell grid wins over the scalar (99 would give T ~ 0)
    np.testing.assert_allclose(can.beam_transmittance(same, pts, az, SLAB_ELEVATIONS), t_scalar, rtol=1e-12)
    double = _slab(s["z1"], s["z2"], 20.0, s["cell"], lad=s["lad"], g=s["g"], lad_grid=np.full(shape, 2 * s["lad"]))
    t_double = can.beam_transmittance(double, pts, az, SLAB_ELEVATIONS)
    # exp(-G * 2 LAD * L) = exp(-G * LAD * L) ** 2
    np.testing.assert_allclose(t_double, t_scalar ** 2, rtol=1e-12)
    assert np.all(t_double < t_scalar)


def test_slab_per_cell_lad_counts_only_the_cells_the_ray_crosses():
    # the northern half (y >= 0) of a slab at LAD 2 L, the southern half at L; a vertical ray
    # sees only its own column (y = -1: L); a ray due north from y = -1 at 45 deg reaches the
    # slab base z = 4 after 2 m horizontally, at y = 1, and its top at y = 7: all at 2 L
    s = SLAB
    r0 = _slab(s["z1"], s["z2"], 20.0, s["cell"], lad=s["lad"], g=s["g"])
    grid = np.full(r0.top_m.shape, s["lad"])
    grid[grid.shape[0] // 2:, :] = 2 * s["lad"]  # rows from y = -20 + 80 * 0.25 = 0
    r = _slab(s["z1"], s["z2"], 20.0, s["cell"], lad=s["lad"], g=s["g"], lad_grid=grid)
    pts = np.array([[0.1, -1.0, s["h"]]])
    t_up = can.beam_transmittance(r, pts, np.array([0.0]), np.array([90.0]))[0, 0]
    t_north = can.beam_transmittance(r, pts, np.array([0.0]), np.array([45.0]))[0, 0]
    dt = s["cell"] / 2.0
    tau_up = s["g"] * s["lad"] * 6.0  # 1.2
    tau_north = s["g"] * 2 * s["lad"] * 6.0 / math.sin(math.radians(45.0))  # 0.4 * 8.485 = 3.394
    assert abs(-math.log(t_up) - tau_up) <= s["g"] * s["lad"] * dt + 1e-9
    assert abs(-math.log(t_north) - tau_north) <= s["g"] * 2 * s["lad"] * dt + 1e-9


# =====================================================================================
# 3. seasons
# =====================================================================================
DECIDUOUS = Canopy(leaf_habit="deciduous")  # fall 10-15 .. 11-30, out 03-25 .. 05-10, off 0.2
# day of year (2001, not a leap year): 10-15 -> 288, 11-30 -> 334, 03-25 -> 84, 05-10 -> 130
FALL_START, FALL_END, OUT_START, OUT_END = 288, 334, 84, 130


def test_leaf_factor_in_summer_winter_and_evergreen():
    assert pd.Timestamp("2001-10-15").dayofyear == FALL_START
    assert pd.Timestamp("2001-11-30").dayofyear == FALL_END
    assert pd.Timestamp("2001-03-25").dayofyear == OUT_START
    assert pd.Timestamp("2001-05-10").dayofyear == OUT_END
    off = DECIDUOUS.leaf_off_fraction
    assert off == 0.2
    for doy in (140, 196, 250, 287):  # full leaf: after leaf-out, before leaf-fall
        assert can.leaf_factor(doy, DECIDUOUS) == pytest.approx(1.0, abs=1e-12)
    for doy in (1, 15, 60, 83, 335, 365):  # bare, across the new year
        assert can.leaf_factor(doy, DECIDUOUS) == pytest.approx(off, abs=1e-12)
    evergreen = Canopy(leaf_habit="evergreen", leaf_off_fraction=0.2)
    for doy in np.arange(1, 366, 7.3):
        assert can.leaf_factor(doy, evergreen) == 1.0


def test_leaf_factor_ramps_are_half_cosines_monotone_and_continuous():
    off = DECIDUOUS.leaf_off_fraction
    # half-way through the fall ramp the half cosine is 1/2: f = 1 - (1 - 0.2) / 2 = 0.6;
    # a quarter of the way: 0.5 - 0.5 cos(pi / 4) = 0.1464 -> 1 - 0.8 * 0.1464 = 0.8828
    assert can.leaf_factor((FALL_START + FALL_END) / 2, DECIDUOUS) == pytest.approx(0.6, abs=1e-12)
    q = 0.5 - 0.5 * math.cos(math.pi / 4)
    assert can.leaf_factor(FALL_START + (FALL_END - FALL_START) / 4, DECIDUOUS) == pytest.approx(1 - 0.8 * q)
    # half-way through leaf-out (84 + 130) / 2 = 107: 0.2 + 0.8 / 2 = 0.6
    assert can.leaf_factor(107.0, DECIDUOUS) == pytest.approx(0.6, abs=1e-12)
    fall = np.linspace(FALL_START, FALL_END, 200)
    f_fall = np.array([can.leaf_factor(d, DECIDUOUS) for d in fall])
    assert np.all(np.diff(f_fall) < 0)  # strictly falling through the ramp
    assert np.all((f_fall[1:-1] > off) & (f_fall[1:-1] < 1.0))
    spring = np.linspace(OUT_START, OUT_END, 200)
    f_spring = np.array([can.leaf_factor(d, DECIDUOUS) for d in spring])
    assert np.all(np.diff(f_spring) > 0)
    # continuous at the four ramp ends: within 1e-6 of a day on either side
    eps = 1e-6
    for d, want in ((FALL_START, 1.0), (FALL_END, off), (OUT_START, off), (OUT_END, 1.0)):
        assert can.leaf_factor(d - eps, DECIDUOUS) == pytest.approx(want, abs=1e-6)
        assert can.leaf_factor(d + eps, DECIDUOUS) == pytest.approx(want, abs=1e-6)


def test_leaf_factor_southern_hemisphere_dates():
    # leaves fall in April-May and come back in September-October
    p = Canopy(leaf_habit="deciduous", leaf_fall_start="04-01", leaf_fall_end="05-15",
               leaf_out_start="09-01", leaf_out_end="10-15", leaf_off_fraction=0.3)
    assert can.leaf_factor(15, p) == pytest.approx(1.0)  # mid-January: summer
    assert can.leaf_factor(196, p) == pytest.approx(0.3)  # mid-July: winter
    # 04-01 = 91, 05-15 = 135: mid-ramp 113 -> 1 - 0.7 / 2 = 0.65
    assert can.leaf_factor(113, p) == pytest.approx(0.65)


def _seasonal_scenario(start, **canopy):
    return Scenario.model_validate({
        "seed": 3,
        "simulation": {"start": start, "duration_days": 1, "step_s": 600, "position_step_m": 1.0},
        "canopy": {"leaf_habit": "deciduous", **canopy},
    })


def test_leaf_off_field_lets_more_light_through_for_the_same_sun():
    jan = fld.PowerField(_seasonal_scenario("2025-01-15"), np.random.default_rng(1))
    jul = fld.PowerField(_seasonal_scenario("2025-07-15"), np.random.default_rng(1))
    # the same stand in both (the canopy does not depend on the date)
    np.testing.assert_array_equal(jan.raster.top_m, jul.raster.top_m)
    f_jan = jan.leaf_factor(jan.day(0).times)
    f_jul = jul.leaf_factor(jul.day(0).times)
    assert f_jan == pytest.approx(0.2) and f_jul == pytest.approx(1.0)
    # the same sun directions, looked up with each season's leaf factor
    az = np.array([120.0, 150.0, 180.0, 200.0, 230.0, 250.0])
    el = np.array([30.0, 50.0, 60.0, 45.0, 35.0, 20.0])
    t_off = jan.shading.lookup(az, el, leaf_factor=f_jan)
    t_on = jul.shading.lookup(az, el, leaf_factor=f_jul)
    assert np.all(t_off >= t_on)
    assert np.any(t_off > t_on + 0.05)
    svf_off, svf_on = jan.views.fraction(f_jan), jul.views.fraction(f_jul)
    assert np.all(svf_off >= svf_on)
    assert svf_off.mean() > svf_on.mean() + 0.05


def test_bare_deciduous_stand_in_january_passes_more_power_than_an_evergreen_one():
    # the same stand, the same January day and sun: only the leaf habit differs
    bare = fld.PowerField(_seasonal_scenario("2025-01-15"), np.random.default_rng(1)).day(0).pv_mpp_w
    green = fld.PowerField(_seasonal_scenario("2025-01-15", leaf_habit="evergreen"),
                           np.random.default_rng(1)).day(0).pv_mpp_w
    assert np.all(bare >= green - 1e-12)
    # daily energy per position [Wh], 10-minute steps
    e_bare, e_green = bare.sum(axis=0) / 6.0, green.sum(axis=0) / 6.0
    assert e_bare.mean() > 1.2 * e_green.mean()


def test_leaf_off_slab_is_leaf_on_to_the_power_f(slab_case):
    s = SLAB
    f = 0.2
    pts = np.array([[0.1, 0.05, s["h"]]])
    az = np.full(SLAB_ELEVATIONS.size, 200.0)
    t_on = can.beam_transmittance(slab_case, pts, az, SLAB_ELEVATIONS)
    # bare crowns keep f of the optical depth: the same slab with LAD f * L
    bare = _slab(s["z1"], s["z2"], 20.0, s["cell"], lad=f * s["lad"], g=s["g"])
    t_bare = can.beam_transmittance(bare, pts, az, SLAB_ELEVATIONS)
    np.testing.assert_allclose(t_bare, t_on ** f, rtol=1e-12)
    # and analytically exp(-f tau): 0.2 * 2.4 = 0.48 at 30 deg -> 0.619
    tau = s["g"] * s["lad"] * (s["z2"] - s["z1"]) / np.sin(np.radians(SLAB_ELEVATIONS))
    np.testing.assert_allclose(-np.log(t_bare[:, 0]), f * tau, rtol=0.05)
    # the shading table applies the leaf factor the same way (at bin centres: the stored float32)
    table = can.ShadingTable(slab_case, pts)
    got = table.lookup(az, SLAB_ELEVATIONS, leaf_factor=f)
    np.testing.assert_allclose(got, t_on.astype(np.float32).astype(float) ** f, rtol=1e-12)


# =====================================================================================
# 4. sky view factor
# =====================================================================================
def test_sky_view_is_one_without_canopy():
    pts = np.array([[0.0, 0.0, 8.0], [5.0, -3.0, 9.0], [10.0, 0.0, 1.0]])
    view = can.sky_view(None, pts)
    np.testing.assert_array_equal(view.fraction(), np.ones(3))
    np.testing.assert_array_equal(view.fraction(0.2), np.ones(3))
    np.testing.assert_array_equal(view.horizon(), np.ones(3))
    np.testing.assert_array_equal(can.sky_view_fraction(None, pts), np.ones(3))


def test_sky_view_falls_as_the_stand_gets_denser():
    wire = Wire()
    pts = can.wire_points_xyz(wire, np.linspace(0.0, 30.0, 31))
    for seed in (0, 1):
        means = []
        for n in (0, 10, 30, 60):
            r = can.synthetic_canopy(Canopy(n_trees=n, lateral_extent_m=12, margin_m=25), wire,
                                    np.random.default_rng(seed))
            means.append(can.sky_view_fraction(r, pts).mean())
        assert means[0] == 1.0  # no trees: open sky
        assert np.all(np.diff(means) < 0), means
        assert means[-1] < 0.5  # 60 crowns of 2.5-5 m radius over 80 x 24 m close the sky


def _svf_slab_exact(tau):
    # (1/pi) int T cos(theta) dOmega = 2 int_0^{pi/2} exp(-tau / cos t) cos t sin t dt
    return 2.0 * quad(lambda t: math.exp(-tau / math.cos(t)) * math.cos(t) * math.sin(t), 0.0, math.pi / 2)[0]


@pytest.mark.parametrize("lad", [0.25, 0.5, 1.0])
@pytest.mark.parametrize("leaf_factor", [1.0, 0.2])
def test_sky_view_under_a_slab_equals_the_cosine_weighted_integral(lad, leaf_factor):
    # slab z in [4, 8] over a 60 m square of 0.2 m cells; the point at z = 2. The lowest
    # sample ring, sin^2(theta) = 7.5 / 8, is at elevation 14.5 deg: it leaves the slab top
    # (8 - 2) / tan(14.5 deg) = 23 m away, inside the 30 m half-width.
    g, d, cell = 0.5, 4.0, 0.2
    r = _slab(4.0, 8.0, 30.0, cell, lad=lad, g=g)
    tau = g * lad * d * leaf_factor  # 0.5 * 0.5 * 4 = 1 for LAD 0.5 in full leaf
    exact = _svf_slab_exact(tau)
    assert _svf_slab_exact(0.0) == pytest.approx(1.0)
    got = can.sky_view(r, np.array([[0.1, 0.05, 2.0]])).fraction(leaf_factor)[0]
    # Tolerance. With u = sin^2(theta) the integral is int_0^1 exp(-tau / sqrt(1 - u)) du, and
    # the sampling takes its 8-point midpoint rule (quadrature error eps_q, worked out here);
    # the ray marching then knows each ray's optical depth to one half-cell sample,
    # delta = f * G * LAD * c / 2, so each T and their mean are within a factor exp(+-delta).
    u = (np.arange(8) + 0.5) / 8
    midpoint = float(np.mean(np.exp(-tau / np.sqrt(1.0 - u))))
    eps_q = abs(midpoint - exact)
    delta = leaf_factor * g * lad * cell / 2.0
    tol = eps_q + midpoint * (math.exp(delta) - 1.0)
    assert tol < 0.03 * exact + 0.005  # i.e. a 2-3 % check, not a vacuous one
    assert abs(got - exact) <= tol, (got, exact, tol)


# =====================================================================================
# 5. canopy height models from files: GeoTIFF, .npy + .yaml, in-memory
# =====================================================================================
CHM_WEST, CHM_NORTH, CHM_CELL, CHM_N = 400000.0, 3700000.0, 0.5, 120  # 60 m x 60 m
ANCHOR_A = (400010.0, 3699950.0)  # 10 m east of the west edge, 10 m north of the south edge
ANCHOR_B = (400040.0, 3699980.0)  # 30 m east and 30 m north of A: a north-east wire
HEIGHT_A, HEIGHT_B = 6.0, 8.0
# crown 1: 1 m south of the wire's point (15, 15) (local, relative to A), 16 m tall, so the
# summer noon sun (elevation ~80 deg, due south) seen from that point passes through it;
# crown 2 well off the wire, at (5, 35), 21 m from the wire's line (|35 - 5| / sqrt 2)
CROWNS = ((15.0, 14.0, 16.0, 3.0), (5.0, 35.0, 12.0, 2.5))  # local x, y, peak height, sigma


def _chm_array():
    """Height [m] per cell, rows north to south, two Gaussian crowns (float32, like a LiDAR CHM)."""
    j = np.arange(CHM_N)
    x = CHM_WEST + (j + 0.5) * CHM_CELL - ANCHOR_A[0]  # cell centres, local coordinates
    y = CHM_NORTH - (j + 0.5) * CHM_CELL - ANCHOR_A[1]  # row r's centre, north to south
    h = np.zeros((CHM_N, CHM_N))
    for cx, cy, peak, sig in CROWNS:
        h = np.maximum(h, peak * np.exp(-((x[None, :] - cx) ** 2 + (y[:, None] - cy) ** 2) / (2 * sig ** 2)))
    return h.astype(np.float32)


def _write_geotiff(path, arr, crs, west, north, cell):
    import rasterio
    from affine import Affine

    north_up = Affine(cell, 0.0, west, 0.0, -cell, north)  # x = west + col * c, y = north - row * c
    with rasterio.open(path, "w", driver="GTiff", height=arr.shape[0], width=arr.shape[1], count=1,
                       dtype=str(arr.dtype), crs=crs, transform=north_up) as dst:
        dst.write(arr, 1)


@pytest.fixture(scope="module")
def chm_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("chm")
    arr = _chm_array()
    tif = d / "chm.tif"
    _write_geotiff(tif, arr, "EPSG:32611", CHM_WEST, CHM_NORTH, CHM_CELL)
    npy = d / "chm.npy"
    np.save(npy, arr)
    (d / "chm.yaml").write_text(yaml.safe_dump({"cell_size_m": CHM_CELL, "origin_xy_m": [CHM_WEST, CHM_NORTH]}))
    # the same heights in degrees (a geographic CRS): must be refused
    geo = d / "chm-4326.tif"
    _write_geotiff(geo, arr, "EPSG:4326", -117.85, 33.58, 5e-6)
    return {"dir": d, "array": arr, "tif": tif, "npy": npy, "geo": geo}


def _file_scenario_dict(path, **wire):
    return {
        "seed": 5,
        "simulation": {"start": "2025-06-21", "duration_days": 1, "step_s": 600, "position_step_m": 0.25},
        "wire": {"anchor_a_xy_m": list(ANCHOR_A), "anchor_b_xy_m": list(ANCHOR_B),
                 "height_a_m": HEIGHT_A, "height_b_m": HEIGHT_B, **wire},
        "canopy": {"source": "file", "path": str(path)},
        "robot": {"start_m": 1.0},
    }


def test_wire_length_and_azimuth_follow_from_the_anchors():
    w = Wire.model_validate({"anchor_a_xy_m": list(ANCHOR_A), "anchor_b_xy_m": list(ANCHOR_B),
                             "height_a_m": HEIGHT_A, "height_b_m": HEIGHT_B})
    # dx = dy = 30 m: horizontal 30 sqrt 2 = 42.426 m; with the 2 m rise sqrt(1800 + 4) = 42.474 m
    assert w.length_m == pytest.approx(math.sqrt(30 ** 2 + 30 ** 2 + 2 ** 2), rel=1e-12)
    assert w.length_m == pytest.approx(42.4735, abs=1e-4)
    assert w.azimuth_deg == pytest.approx(45.0, abs=1e-9)  # north-east
    # B to A points south-west; B due west of A points west
    back = Wire.model_validate({"anchor_a_xy_m": list(ANCHOR_B), "anchor_b_xy_m": list(ANCHOR_A)})
    assert back.azimuth_deg == pytest.approx(225.0, abs=1e-9)
    west = Wire.model_validate({"anchor_a_xy_m": [10.0, 0.0], "anchor_b_xy_m": [-10.0, 0.0]})
    assert west.azimuth_deg == pytest.approx(270.0, abs=1e-9) and west.length_m == pytest.approx(20.0)
    # the wire's far end, computed from length and azimuth, lands on anchor B (local: (30, 30))
    xyz = can.wire_points_xyz(w, np.array([0.0, w.length_m]))
    np.testing.assert_allclose(xyz[0], [0.0, 0.0, HEIGHT_A], atol=1e-12)
    np.testing.assert_allclose(xyz[1], [ANCHOR_B[0] - ANCHOR_A[0], ANCHOR_B[1] - ANCHOR_A[1], HEIGHT_B], atol=1e-9)
    # a length or azimuth that agrees with the anchors is accepted
    Wire.model_validate({"anchor_a_xy_m": [0.0, 0.0], "anchor_b_xy_m": [0.0, 20.0], "length_m": 20.0,
                         "azimuth_deg": 0.0})


def test_relative_canopy_path_resolves_against_the_scenario_file(chm_files, tmp_path, monkeypatch):
    d = _file_scenario_dict("chm.tif")
    (chm_files["dir"] / "rel.yaml").write_text(yaml.safe_dump(d))
    monkeypatch.chdir(tmp_path)  # somewhere else: the path must not resolve against the cwd
    sc = load_scenario(chm_files["dir"] / "rel.yaml")
    assert Path(sc.canopy.path) == chm_files["tif"].resolve()


@pytest.fixture(scope="module")
def chm_fields(chm_files):
    """Day 0 (21 June) of the power field from the GeoTIFF and from the .npy, plus the fields."""
    out = {}
    for kind in ("tif", "npy"):
        sc = scenario_from_dict(_file_scenario_dict(chm_files[kind]))
        pf = fld.PowerField(sc, np.random.default_rng(0))
        out[kind] = (sc, pf, pf.day(0))
    return out


def test_geotiff_and_npy_give_the_same_raster_in_wire_coordinates(chm_files, chm_fields):
    arr = chm_files["array"].astype(float)
    for kind in ("tif", "npy"):
        _, pf, _ = chm_fields[kind]
        r = pf.raster
        # the raster's south-west corner relative to A: (400000 - 400010, 3699940 - 3699950) = (-10, -10)
        assert r.x0_m == pytest.approx(CHM_WEST - ANCHOR_A[0], abs=1e-9)
        assert r.y0_m == pytest.approx(CHM_NORTH - CHM_N * CHM_CELL - ANCHOR_A[1], abs=1e-9)
        assert (r.x0_m, r.y0_m) == pytest.approx((-10.0, -10.0))
        assert r.cell_size_m == CHM_CELL
        # crown 1's centre (15, 14) local: column (15 + 10) / 0.5 = 50, row from the south
        # (14 + 10) / 0.5 = 48, spanning y in [14, 14.5]; the file's north edge is at local
        # y = 3700000 - 3699950 = 50, so in the north-up file it is row (50 - 14.5) / 0.5 = 71
        i, j = 48, 50
        assert r.top_m[i, j] == arr[CHM_N - 1 - i, j] == arr[71, 50]
        assert r.top_m[i, j] > 15.0  # near the 16 m peak
        # foliage from (1 - 0.45) x height to the height; cells below 2 m hold none
        assert r.base_m[i, j] == pytest.approx(0.55 * arr[71, 50], rel=1e-12)
        low = np.flipud(arr) < 2.0
        assert np.all(r.top_m[low] == 0.0)
        assert not np.any(r.top_m[low] > r.base_m[low])
    np.testing.assert_array_equal(chm_fields["tif"][1].raster.top_m, chm_fields["npy"][1].raster.top_m)
    np.testing.assert_array_equal(chm_fields["tif"][1].raster.base_m, chm_fields["npy"][1].raster.base_m)


def test_geotiff_npy_and_in_memory_height_model_give_the_same_field(chm_files, chm_fields, monkeypatch):
    sc, _, day_tif = chm_fields["tif"]
    _, _, day_npy = chm_fields["npy"]
    assert day_tif.n_steps == 144  # 86400 / 600
    np.testing.assert_array_equal(day_tif.pv_mpp_w, day_npy.pv_mpp_w)
    # the same canopy built in memory from the array and its grid
    chm = can.HeightModel(height_m=chm_files["array"].astype(float), cell_size_m=CHM_CELL,
                          west_m=CHM_WEST, north_m=CHM_NORTH)
    assert chm.bounds == (CHM_WEST, CHM_NORTH - 60.0, CHM_WEST + 60.0, CHM_NORTH)
    raster = can.raster_from_height_model(chm, sc.canopy, ANCHOR_A)
    monkeypatch.setattr(can, "canopy_for_scenario", lambda params, wire, rng: raster)
    synth = scenario_from_dict({**_file_scenario_dict(chm_files["tif"]),
                                "canopy": {"source": "synthetic"}})
    pf_mem = fld.PowerField(synth, np.random.default_rng(0))
    assert pf_mem.raster is raster
    np.testing.assert_array_equal(pf_mem.day(0).pv_mpp_w, day_tif.pv_mpp_w)
    # and the field is not trivially uniform: the crown over the wire's middle shades it
    assert day_tif.pv_mpp_w.max() > 1.0
    assert np.ptp(day_tif.pv_mpp_w.sum(axis=0)) > 0.1 * day_tif.pv_mpp_w.sum(axis=0).max()


def test_point_under_a_crown_is_shaded_at_noon_and_a_far_one_is_not(chm_fields):
    sc, pf, _ = chm_fields["tif"]
    # solar noon on 21 June at longitude -117.84: ~12:53 PDT (see test_physics)
    noon = pd.DatetimeIndex([pd.Timestamp("2025-06-21 12:53", tz="America/Los_Angeles")])
    sun = weather.sun_and_clear_sky(sc, noon)
    assert abs(sun.azimuth_deg[0] - 180.0) < 10.0 and sun.elevation_deg[0] > 75.0
    xyz = pf.points_xyz
    # under crown 1: the wire point nearest (15, 15) local, horizontally 15 sqrt 2 = 21.2 m from A
    k_under = int(np.argmin(np.hypot(xyz[:, 0] - 15.0, xyz[:, 1] - 15.0)))
    assert np.hypot(xyz[k_under, 0] - 15.0, xyz[k_under, 1] - 15.0) < 0.2
    # the noon ray climbs from z ~ 7 through the crown centre 1 m south: at the crown's
    # middle height (~12 m) it is only (12 - 7) / tan(80 deg) = 0.9 m south of the point
    k_far = 0  # anchor A, 20 m from crown 1 and 35 m from crown 2 (whose edges are 6 and 5 m out)
    t = pf.shading.lookup(sun.azimuth_deg, sun.elevation_deg)[0]
    assert t[k_far] == 1.0
    assert t[k_under] < 0.1  # >= ~5 m of LAD-1 foliage: exp(-0.5 * 5) = 0.08
    f = pf.field_at(noon).pv_mpp_w[0]
    open_sc = sc.model_copy(update={"canopy": sc.canopy.model_copy(update={"source": "none"})})
    f_open = fld.PowerField(open_sc, np.random.default_rng(0)).field_at(noon).pv_mpp_w[0]
    assert f[k_far] > 0.95 * f_open[k_far]  # only a little sky diffuse is lost
    assert f[k_under] < 0.3 * f_open[k_under]


# =====================================================================================
# 6. raster extent and anchors: one-line errors through the CLI
# =====================================================================================
def _write_scenario(tmp_path, data, name="sc.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def _run_cli_expect_2(tmp_path, capsys, data, *needles):
    p = _write_scenario(tmp_path, data)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "-q", "--no-plot"]) == 2
    line = one_line_error(capsys.readouterr().err, *needles)
    assert not out.exists() and not (tmp_path / "out.partial").exists()
    return line


@pytest.mark.parametrize("which", ["anchor_a_xy_m", "anchor_b_xy_m"])
@pytest.mark.parametrize("where", [[400070.0, 3699960.0], [400030.0, 3700004.0], [399999.0, 3699960.0]])
def test_anchor_outside_the_raster_is_a_one_line_error(chm_files, tmp_path, capsys, which, where):
    d = _file_scenario_dict(chm_files["tif"])
    # the raster spans x 400000..400060, y 3699940..3700000: 10 m beyond its east edge,
    # 4 m beyond its north edge, 1 m beyond its west edge
    d["wire"][which] = where
    line = _run_cli_expect_2(tmp_path, capsys, d, f"wire.{which}", "outside")
    assert "wire.anchor_" + ("b" if which == "anchor_a_xy_m" else "a") not in line


def test_outside_message_gives_the_raster_extent_readably(chm_files, tmp_path, capsys):
    # the message should let the user see where the raster is: with UTM northings of 3.7e6
    # the extent must not print as "y 3.7e+06..3.7e+06"
    d = _file_scenario_dict(chm_files["tif"])
    d["wire"]["anchor_b_xy_m"] = [400030.0, 3700004.0]
    _run_cli_expect_2(tmp_path, capsys, d, "wire.anchor_b_xy_m", "3700004", "3699940", "3700000")


def test_missing_canopy_file_is_a_one_line_error(chm_files, tmp_path, capsys):
    _run_cli_expect_2(tmp_path, capsys, _file_scenario_dict(tmp_path / "nope.tif"), "canopy.path")


def test_geographic_crs_geotiff_is_refused(chm_files, tmp_path, capsys):
    _run_cli_expect_2(tmp_path, capsys, _file_scenario_dict(chm_files["geo"]), "canopy.path", "degrees")


def test_file_canopy_without_anchors_is_a_one_line_error(chm_files, tmp_path, capsys):
    d = _file_scenario_dict(chm_files["tif"])
    d["wire"] = {"length_m": 30.0}
    _run_cli_expect_2(tmp_path, capsys, d, "wire.anchor_a_xy_m")


@pytest.mark.parametrize("missing", ["anchor_a_xy_m", "anchor_b_xy_m"])
def test_one_anchor_only_is_a_one_line_error(chm_files, tmp_path, capsys, missing):
    d = _file_scenario_dict(chm_files["tif"])
    del d["wire"][missing]
    _run_cli_expect_2(tmp_path, capsys, d, "wire", missing)


@pytest.mark.parametrize("key, value", [("length_m", 30.0), ("azimuth_deg", 90.0)])
def test_length_or_azimuth_disagreeing_with_the_anchors_is_a_one_line_error(chm_files, tmp_path, capsys,
                                                                              key, value):
    # the anchors give 42.47 m and 45 deg
    d = _file_scenario_dict(chm_files["tif"], **{key: value})
    line = _run_cli_expect_2(tmp_path, capsys, d, "wire", key)
    assert ": wire:" in line or ": wire." in line


def test_disagreeing_length_message_states_the_anchors_length(chm_files, tmp_path, capsys):
    # the anchors give sqrt(30^2 + 30^2 + 2^2) = 42.47 m: the message should say so (and
    # not show a raw format template such as "{v:.2f}")
    d = _file_scenario_dict(chm_files["tif"], length_m=30.0)
    line = _run_cli_expect_2(tmp_path, capsys, d, "wire", "length_m", "42.47")
    assert "{" not in line


# =====================================================================================
# 7. trunks
# =====================================================================================
def test_synthetic_trunks_stand_under_every_tree():
    p = Canopy(n_trees=30, trunk_diameter_m=0.5)
    r = can.synthetic_canopy(p, Wire(), np.random.default_rng(11))
    assert r.opaque_top_m is not None
    trunk = r.opaque_top_m > 0
    # at least the cell holding each tree's centre (two trees in one 0.5 m cell: unlikely)
    assert trunk.sum() >= p.n_trees
    # a trunk reaches the crown's middle: H - depth_fraction * H / 2 = 0.775 H, with H in
    # [14, 22] m: 10.85 .. 17.05 m
    assert np.all(r.opaque_top_m[trunk] >= 0.775 * p.tree_height_min_m - 1e-9)
    assert np.all(r.opaque_top_m[trunk] <= 0.775 * p.tree_height_max_m + 1e-9)
    # ... and stands under its crown, whose top there is the tree's top
    assert np.all(r.top_m[trunk] > r.opaque_top_m[trunk])
    assert r.max_top_m <= p.tree_height_max_m + 1e-12
    from scipy import ndimage

    # and every connected patch of trunk is one (or a few touching) tree(s): 30 trees give
    # between 25 and 30 patches unless trunks coincide a lot
    n_patches = ndimage.label(trunk)[1]
    assert 25 <= n_patches <= p.n_trees
    none = can.synthetic_canopy(Canopy(n_trees=30, trunk_diameter_m=0.0), Wire(), np.random.default_rng(11))
    assert none.opaque_top_m is None or not np.any(none.opaque_top_m > 0)
    np.testing.assert_array_equal(none.top_m, r.top_m)  # trunks do not move crowns


def test_a_ray_through_a_synthetic_trunk_is_blocked_exactly():
    p = Canopy(n_trees=30, trunk_diameter_m=0.5)
    r = can.synthetic_canopy(p, Wire(), np.random.default_rng(11))
    i, j = np.argwhere(r.opaque_top_m > 0)[0]
    c = r.cell_size_m
    cx, cy = r.x0_m + (j + 0.5) * c, r.y0_m + (i + 0.5) * c
    # from 3 m west of the trunk cell's centre at 1 m height, toward the east at 5 deg: at
    # the trunk the ray is at 1 + 3 tan 5 = 1.26 m, far below the trunk top (>= 10.85 m)
    pts = np.array([[cx - 3.0, cy, 1.0]])
    t = can.beam_transmittance(r, pts, np.array([90.0]), np.array([5.0]))
    assert t[0, 0] == 0.0
    no_trunk = can.CanopyRaster(r.x0_m, r.y0_m, r.cell_size_m, r.top_m, r.base_m, r.leaf_area_density_m2_m3,
                                r.extinction_coefficient, r.lad_m2_m3, None)
    assert can.beam_transmittance(no_trunk, pts, np.array([90.0]), np.array([5.0]))[0, 0] > 0.0


@pytest.mark.parametrize("leaf_factor", [0.2, 0.0])
def test_a_trunk_stays_opaque_when_the_crowns_are_bare(leaf_factor):
    # A trunk is wood, not leaves: bare crowns (any leaf_off_fraction, which may be 0) must
    # not make it transparent. One trunk cell 0.5 m wide, 10 m tall, 3 m east of the point.
    n = 20
    opaque = np.zeros((n, n))
    opaque[10, 13] = 10.0  # x in [6.5, 7], y in [5, 5.5] with 0.5 m cells
    zeros = np.zeros((n, n))
    r = _raster(zeros, zeros, cell=0.5, opaque=opaque)
    pts = np.array([[3.75, 5.25, 2.0]])
    # toward the east at 5 deg the ray reaches x = 6.5 at z = 2 + 2.75 tan 5 = 2.24 < 10
    assert can.beam_transmittance(r, pts, np.array([90.0]), np.array([5.0]))[0, 0] == 0.0
    table = can.ShadingTable(r, pts)
    assert table.lookup(np.array([90.0]), np.array([5.0]), leaf_factor=leaf_factor)[0, 0] == 0.0
    # and with the sun below the horizon nothing arrives, leaves or not
    assert table.lookup(np.array([90.0]), np.array([-5.0]), leaf_factor=leaf_factor)[0, 0] == 0.0


def test_bare_crowns_with_no_woody_area_still_see_the_trunks_in_the_sky_view():
    # The same trunk; a point right beside it at 1 m: the horizon ring direction toward the
    # trunk (east) is blocked whatever the leaves do, so the horizon view is below 1.
    n = 20
    opaque = np.zeros((n, n))
    opaque[10, 13] = 10.0
    zeros = np.zeros((n, n))
    r = _raster(zeros, zeros, cell=0.5, opaque=opaque)
    view = can.sky_view(r, np.array([[6.25, 5.25, 1.0]]))
    assert view.horizon(1.0)[0] < 1.0
    assert view.horizon(0.0)[0] < 1.0


# =====================================================================================
# 8. leaf area index and LAD spread
# =====================================================================================
def _my_lai(r):
    depth = np.maximum(r.top_m - r.base_m, 0.0)
    lad = r.lad_m2_m3 if r.lad_m2_m3 is not None else np.full(depth.shape, r.leaf_area_density_m2_m3)
    return float((lad * depth).sum() / depth.size)


@pytest.mark.parametrize("spread", [0.0, 0.5])
@pytest.mark.parametrize("lai", [0.5, 2.0])
def test_leaf_area_index_sets_the_lad(spread, lai):
    wire = Wire()
    base_p = Canopy(leaf_area_density_spread=spread)
    raw = can.canopy_for_scenario(base_p, wire, np.random.default_rng(4))
    r = can.canopy_for_scenario(Canopy(leaf_area_index=lai, leaf_area_density_spread=spread), wire,
                                np.random.default_rng(4))
    assert _my_lai(r) == pytest.approx(lai, rel=1e-9)
    assert r.leaf_area_index() == pytest.approx(lai, rel=1e-9)
    # the crowns stay; only the LAD scales, by lai / LAI(raw)
    np.testing.assert_array_equal(r.top_m, raw.top_m)
    np.testing.assert_array_equal(r.base_m, raw.base_m)
    scale = lai / _my_lai(raw)
    assert r.leaf_area_density_m2_m3 == pytest.approx(base_p.leaf_area_density_m2_m3 * scale, rel=1e-12)
    if spread > 0:
        np.testing.assert_allclose(r.lad_m2_m3, raw.lad_m2_m3 * scale, rtol=1e-12)


def test_leaf_area_index_of_a_file_canopy(chm_files):
    sc = scenario_from_dict({**_file_scenario_dict(chm_files["tif"]),
                             "canopy": {"source": "file", "path": str(chm_files["tif"]), "leaf_area_index": 1.5}})
    r = can.canopy_for_scenario(sc.canopy, sc.wire, np.random.default_rng(0))
    assert _my_lai(r) == pytest.approx(1.5, rel=1e-9)


def test_leaf_area_index_and_density_together_is_an_error():
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict({"canopy": {"leaf_area_index": 2.0, "leaf_area_density_m2_m3": 0.8}})
    assert e.value.key == "canopy.leaf_area_index"
    # either alone is fine
    scenario_from_dict({"canopy": {"leaf_area_index": 2.0}})
    scenario_from_dict({"canopy": {"leaf_area_density_m2_m3": 0.8}})


def test_lad_spread_per_tree_within_bounds_and_crowns_unchanged():
    wire = Wire()
    lad0 = 0.8
    r0 = can.synthetic_canopy(Canopy(leaf_area_density_m2_m3=lad0), wire, np.random.default_rng(9))
    r5 = can.synthetic_canopy(Canopy(leaf_area_density_m2_m3=lad0, leaf_area_density_spread=0.5), wire,
                              np.random.default_rng(9))
    np.testing.assert_array_equal(r5.top_m, r0.top_m)
    np.testing.assert_array_equal(r5.base_m, r0.base_m)
    assert r0.lad_m2_m3 is None or np.all(r0.lad_m2_m3[r0.top_m > r0.base_m] == lad0)
    leafy = r5.top_m > r5.base_m
    vals = r5.lad_m2_m3[leafy]
    # each tree's LAD uniform in [(1 - 0.5) 0.8, (1 + 0.5) 0.8] = [0.4, 1.2]
    assert np.all(vals >= 0.5 * lad0 - 1e-12) and np.all(vals <= 1.5 * lad0 + 1e-12)
    assert np.unique(vals).size >= 10  # one value per tree (30 trees, some hidden by overlaps)
    assert np.ptp(vals) > 0.3 * lad0


# =====================================================================================
# 9. the shading cache
# =====================================================================================
def _cache_raster(top=10.0):
    n = 20
    t = np.zeros((n, n))
    b = np.zeros((n, n))
    t[8:12, 8:12] = top
    b[8:12, 8:12] = 6.0
    return _raster(t, b, cell=1.0, lad=0.8)


CACHE_PTS = np.array([[10.0, 10.0, 2.0], [6.0, 10.0, 2.0], [2.0, 2.0, 2.0]])
CACHE_AZ = np.array([91.0, 0.0, 270.0, 135.5, 200.0])
CACHE_EL = np.array([45.5, 89.0, 30.0, 60.2, 12.7])


def test_shading_cache_round_trip(tmp_path, monkeypatch):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    r = _cache_raster()
    first = can.ShadingTable.cached(r, CACHE_PTS)
    assert first.bins_loaded == 0
    want = first.lookup(CACHE_AZ, CACHE_EL)
    assert want.min() < 0.9  # some rays cross the box
    n_bins = first.bins_computed
    assert 5 <= n_bins <= 20  # four bins around each of five suns
    assert first.save() is True
    files = list(tmp_path.glob("shading-*.npz"))
    assert len(files) == 1
    assert first.save() is False  # nothing new since

    def boom(*a, **k):
        raise AssertionError("beam_transmittance called although the bins were cached")

    monkeypatch.setattr(can, "beam_transmittance", boom)
    second = can.ShadingTable.cached(r, CACHE_PTS)
    assert second.bins_loaded == n_bins
    assert second.bins_computed == second.bins_loaded
    np.testing.assert_array_equal(second.lookup(CACHE_AZ, CACHE_EL), want)
    assert second.save() is False
    monkeypatch.undo()


def test_shading_cache_keys_on_the_raster_and_the_points(tmp_path, monkeypatch):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    for raster, pts in ((_cache_raster(10.0), CACHE_PTS), (_cache_raster(11.0), CACHE_PTS),
                        (_cache_raster(10.0), CACHE_PTS + [0.0, 0.0, 0.5])):
        t = can.ShadingTable.cached(raster, pts)
        assert t.bins_loaded == 0  # nothing cached for this one yet
        t.lookup(CACHE_AZ, CACHE_EL)
        assert t.save()
    assert len(list(tmp_path.glob("shading-*.npz"))) == 3


def test_shading_cache_off_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", "off")
    monkeypatch.chdir(tmp_path)
    t = can.ShadingTable.cached(_cache_raster(), CACHE_PTS)
    assert t.cache_path is None
    t.lookup(CACHE_AZ, CACHE_EL)
    assert t.save() is False
    assert list(tmp_path.rglob("*")) == []


def test_corrupt_cache_file_is_ignored(tmp_path, monkeypatch):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    r = _cache_raster()
    want = can.ShadingTable(r, CACHE_PTS).lookup(CACHE_AZ, CACHE_EL)  # no cache at all
    t = can.ShadingTable.cached(r, CACHE_PTS)
    t.cache_path.write_bytes(b"PK\x03\x04 this is not an npz file")
    bad = can.ShadingTable.cached(r, CACHE_PTS)
    assert bad.bins_loaded == 0
    np.testing.assert_array_equal(bad.lookup(CACHE_AZ, CACHE_EL), want)
    assert bad.save() is True  # replaces the damaged file with a good one
    again = can.ShadingTable.cached(r, CACHE_PTS)
    assert again.bins_loaded == bad.bins_computed > 0
    # a file of the right format but another table's shape is ignored too
    np.savez(t.cache_path, table=np.zeros((3, 3, 3), dtype=np.float32), done=np.ones((3, 3), dtype=bool))
    assert can.ShadingTable.cached(r, CACHE_PTS).bins_loaded == 0


def test_second_run_computes_no_new_shading_bins(tmp_path, monkeypatch):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    sc = Scenario.model_validate({
        "seed": 2, "simulation": {"duration_days": 1, "step_s": 600, "position_step_m": 1.0, "warmup_days": 0},
        "canopy": {"n_trees": 15},
    })
    first = raccoonsim.run(sc)
    files = list(tmp_path.glob("shading-*.npz"))
    assert len(files) == 1
    with np.load(files[0]) as z:
        done1 = int(z["done"].sum())
    assert done1 > 0
    assert first.bus.field.shading.bins_loaded == 0
    stamp = files[0].stat().st_mtime_ns
    second = raccoonsim.run(sc)
    table = second.bus.field.shading
    assert table.bins_loaded == done1
    assert table.bins_computed == done1  # nothing new
    with np.load(files[0]) as z:
        assert int(z["done"].sum()) == done1
    assert files[0].stat().st_mtime_ns == stamp  # not rewritten
    assert second.summary["harvested_wh"] == pytest.approx(first.summary["harvested_wh"], rel=1e-12)


# =====================================================================================
# 10. open sky: the field is pvlib's own chain
# =====================================================================================
SITE = {"latitude_deg": 33.574, "longitude_deg": -117.840, "altitude_m": 50.0, "timezone": "America/Los_Angeles"}


#: the panel keys of the linear, reflection-free panel (the chain before the cover and low-light models)
BARE_PANEL = {"iam_model": "none", "low_light": "none"}


def _open_sky_scenario(transposition, panel=BARE_PANEL):
    return Scenario.model_validate({
        "site": SITE,
        "simulation": {"start": "2025-06-01", "duration_days": 1, "step_s": 600, "position_step_m": 5.0},
        "weather": {"model": "clearsky", "linke_turbidity": 3.0, "air_temperature_c": 20.0,
                    "wind_speed_m_s": 1.0, "albedo": 0.2, "transposition": transposition},
        "canopy": {"source": "none"},
        "panel": {"model": "pvwatts", "peak_power_w": 2.0, "gamma_per_c": -0.004, "tilt_deg": 30.0,
                  "azimuth_deg": 180.0, **panel},
    })


def _relative_efficiency_lumeta(e):
    """The Lumeta module's single-diode MPP power at 25 degC over E/1000 times its STC power (pvlib, by Lambert W)."""
    m = pvlib.pvsystem.retrieve_sam("CECMod")["Lumeta_LEF028B"]
    e = np.maximum(np.asarray(e, dtype=float), 0.5)

    def pmp(x):
        il, io, rs, rsh, nv = pvlib.pvsystem.calcparams_cec(x, 25.0, m["alpha_sc"], m["a_ref"], m["I_L_ref"],
                                                            m["I_o_ref"], m["R_sh_ref"], m["R_s"], m["Adjust"])
        return np.asarray(pvlib.pvsystem.singlediode(il, io, rs, rsh, nv, method="lambertw")["p_mp"], dtype=float)

    return pmp(e) / (e / 1000.0 * pmp(np.array([1000.0]))[0])


def _pvlib_chain(times, transposition, cover=False):
    """pvlib's chain; with ``cover`` the glass's IAM (beam and circumsolar at the angle of incidence, sky,
    horizon and ground by Marion's integral) and the CEC module's low-light efficiency."""
    loc = pvlib.location.Location(SITE["latitude_deg"], SITE["longitude_deg"], tz=SITE["timezone"],
                                  altitude=SITE["altitude_m"])
    sp = loc.get_solarposition(times, temperature=20.0)  # refraction at the site's air temperature
    cs = loc.get_clearsky(times, model="ineichen", solar_position=sp, linke_turbidity=3.0)
    kw = {}
    if transposition == "perez":
        kw = {"dni_extra": pvlib.irradiance.get_extra_radiation(times),
              "airmass": pvlib.atmosphere.get_relative_airmass(sp["apparent_zenith"])}
    poa = pvlib.irradiance.get_total_irradiance(30.0, 180.0, sp["apparent_zenith"], sp["azimuth"], cs["dni"],
                                                cs["ghi"], cs["dhi"], albedo=0.2, model=transposition, **kw)
    e = np.clip(np.nan_to_num(poa["poa_global"].to_numpy(dtype=float)), 0.0, None)
    if cover:
        aoi = pvlib.irradiance.aoi(30.0, 180.0, sp["apparent_zenith"], sp["azimuth"]).to_numpy()
        iam = np.where(aoi < 90, np.nan_to_num(pvlib.iam.physical(np.minimum(aoi, 90.0))), 0.0)
        m = {r: pvlib.iam.marion_integrate(pvlib.iam.physical, 30.0, r) for r in ("sky", "horizon", "ground")}
        beam = np.nan_to_num(poa["poa_direct"].to_numpy(dtype=float))
        ground = np.nan_to_num(poa["poa_ground_diffuse"].to_numpy(dtype=float))
        sky = np.nan_to_num(poa["poa_sky_diffuse"].to_numpy(dtype=float))
        iso, circ, hor = sky, 0.0 * sky, 0.0 * sky
        if transposition == "perez":
            parts = pvlib.irradiance.perez(30.0, 180.0, cs["dhi"], cs["dni"], kw["dni_extra"], sp["apparent_zenith"],
                                           sp["azimuth"], kw["airmass"], return_components=True)
            iso, circ, hor = (np.nan_to_num(parts[k].to_numpy(dtype=float))
                              for k in ("poa_isotropic", "poa_circumsolar", "poa_horizon"))
        e = np.clip((beam + circ) * iam + iso * m["sky"] + hor * m["horizon"] + ground * m["ground"], 0.0, None)
    tc = pvlib.temperature.faiman(e, 20.0, 1.0)
    p = np.clip(np.asarray(pvlib.pvsystem.pvwatts_dc(e, tc, 2.0, -0.004), dtype=float), 0.0, None)
    return p * _relative_efficiency_lumeta(e) if cover else p


@pytest.mark.parametrize("transposition", ["isotropic", "perez"])
def test_open_sky_field_is_pvlibs_chain_at_step_centres(transposition):
    sc = _open_sky_scenario(transposition)
    pf = fld.PowerField(sc, np.random.default_rng(0))
    day = pf.day(0)
    assert day.n_steps == 144 and day.pv_mpp_w.shape[1] == 7  # 0, 5, ..., 30 m
    assert np.all(day.pv_mpp_w == day.pv_mpp_w[:, :1])  # the same at every position
    centres = pd.DatetimeIndex(day.times) + pd.Timedelta(seconds=300)
    assert centres[0] == pd.Timestamp("2025-06-01 00:05", tz="America/Los_Angeles")
    want = _pvlib_chain(centres, transposition)
    got = day.pv_mpp_w[:, 0]
    lit = want > 0.02  # above 1 % of the peak: compare relatively
    assert lit.sum() > 60  # ~14 h of June daylight at 10 min steps
    np.testing.assert_allclose(got[lit], want[lit], rtol=0.005)
    np.testing.assert_allclose(got[~lit], want[~lit], atol=0.002)
    assert got.max() == pytest.approx(want.max(), rel=0.005)
    assert 1.6 < want.max() < 2.2
    # the comparison can tell a half step: at the interval starts pvlib's chain differs
    at_starts = _pvlib_chain(pd.DatetimeIndex(day.times), transposition)
    assert np.max(np.abs(at_starts[lit] / got[lit] - 1.0)) > 0.02


@pytest.mark.parametrize("transposition", ["isotropic", "perez"])
def test_open_sky_field_with_the_cover_and_low_light_is_pvlibs_chain(transposition):
    # the default panel: pvlib.iam.physical on the beam (and Perez's circumsolar), Marion's integral on the
    # diffuse, the CEC module's relative efficiency; the spectral weights sum to one, so in the open they
    # change nothing
    sc = _open_sky_scenario(transposition, panel={})
    assert sc.panel.iam_model == "physical" and sc.panel.low_light == "single_diode"
    day = fld.PowerField(sc, np.random.default_rng(0)).day(0)
    centres = pd.DatetimeIndex(day.times) + pd.Timedelta(seconds=300)
    want = _pvlib_chain(centres, transposition, cover=True)
    got = day.pv_mpp_w[:, 0]
    lit = want > 0.02
    np.testing.assert_allclose(got[lit], want[lit], rtol=0.002)
    np.testing.assert_allclose(got[~lit], want[~lit], atol=0.001)
    # and the bare chain is measurably above it: the cover and the low light cost several per cent
    bare = _pvlib_chain(centres, transposition)
    assert 0.02 < 1.0 - got.sum() / bare.sum() < 0.15


def test_perez_differs_from_isotropic_on_a_tilted_panel():
    iso = fld.PowerField(_open_sky_scenario("isotropic"), np.random.default_rng(0)).day(0).pv_mpp_w[:, 0]
    per = fld.PowerField(_open_sky_scenario("perez"), np.random.default_rng(0)).day(0).pv_mpp_w[:, 0]
    # Perez puts diffuse light near the sun (circumsolar): a sun-facing tilted panel gets more
    assert per.sum() > iso.sum() * 1.005


# =====================================================================================
# 11. the CEC single-diode panel
# =====================================================================================
MODULE = "Lumeta_LEF028B"


def _pvlib_cec_pmp(e, t):
    m = pvlib.pvsystem.retrieve_sam("CECMod")[MODULE]
    il, io, rs, rsh, nvth = pvlib.pvsystem.calcparams_cec(
        np.asarray(e, dtype=float), np.asarray(t, dtype=float), m["alpha_sc"], m["a_ref"], m["I_L_ref"],
        m["I_o_ref"], m["R_sh_ref"], m["R_s"], m["Adjust"])
    return np.asarray(pvlib.pvsystem.singlediode(il, io, rs, rsh, nvth, method="lambertw")["p_mp"], dtype=float)


def test_cec_panel_at_stc_and_hotter():
    p_stc = panel.pv_cec_power_w(np.array([1000.0]), np.array([25.0]), 2.0, MODULE)[0]
    assert p_stc == pytest.approx(2.0, rel=1e-6)
    e = np.array([1000.0, 1000.0, 800.0, 400.0, 100.0])
    t = np.array([25.0, 55.0, 45.0, 30.0, 20.0])
    got = panel.pv_cec_power_w(e, t, 2.0, MODULE)
    # pvlib's single-diode model (Lambert W, not the code's Newton), scaled to 2 W at STC
    want = 2.0 * _pvlib_cec_pmp(e, t) / _pvlib_cec_pmp([1000.0], [25.0])[0]
    np.testing.assert_allclose(got, want, rtol=1e-4)
    assert got[1] < 2.0 * 0.95  # 30 K hotter: a few tenths of a percent per kelvin lost
    assert np.all(np.diff(panel.pv_cec_power_w(np.full(4, 900.0), np.array([10.0, 25.0, 40.0, 60.0]), 2.0,
                                               MODULE)) < 0)
    assert panel.pv_cec_power_w(np.array([0.0]), np.array([25.0]), 2.0, MODULE)[0] == 0.0


def test_cec_open_sky_day_close_to_pvwatts():
    def energy_wh(model):
        d = _open_sky_scenario("isotropic").to_dict()
        d["panel"]["model"] = model
        pf = fld.PowerField(Scenario.model_validate(d), np.random.default_rng(0))
        return float(pf.day(0).pv_mpp_w[:, 0].sum() * 600.0 / 3600.0)

    pvw, cec = energy_wh("pvwatts"), energy_wh("cec")
    # both 2 W at STC; a clear June day on a 30 deg panel: ~ 2 W x 7-8 peak sun hours
    assert 10.0 < pvw < 18.0
    assert cec == pytest.approx(pvw, rel=0.10)
    assert cec != pvw


def test_unknown_cec_module_is_a_validation_error():
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict({"panel": {"model": "cec", "cec_module": "No_Such_Module_123"}})
    assert e.value.key == "panel.cec_module"


def test_the_sky_view_is_cached_beside_the_shading_table(tmp_path, monkeypatch):
    from raccoonsim.environment import canopy as cm

    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    from raccoonsim.schema.scenario import Scenario

    sc = Scenario()
    raster = cm.canopy_for_scenario(sc.canopy, sc.wire, np.random.default_rng(2))
    pts = np.array([[5.0, 0.0, 10.0], [15.0, 0.0, 10.0], [25.0, 0.0, 10.0]])
    first = cm.sky_view_cached(raster, pts)
    assert list(tmp_path.glob("skyview-*.npz"))
    ref = cm.sky_view(raster, pts)
    np.testing.assert_array_equal(first.hemisphere_t, ref.hemisphere_t)
    calls = []
    monkeypatch.setattr(cm, "sky_view", lambda *a, **k: calls.append(1))
    second = cm.sky_view_cached(raster, pts)
    assert not calls  # read, not recomputed
    np.testing.assert_array_equal(second.horizon_t, ref.horizon_t)
    # a damaged file is recomputed, not an error
    for f in tmp_path.glob("skyview-*.npz"):
        f.write_bytes(b"not a zip")
    monkeypatch.setattr(cm, "sky_view", lambda *a, **k: ref)
    assert cm.sky_view_cached(raster, pts) is ref


def _march_reference(raster, pts, azimuth_deg, elevation_deg):
    """The ray-march written plainly (every sample to the raster's diagonal, 2-D indexing)."""
    d = can._directions(np.atleast_1d(azimuth_deg), np.atleast_1d(elevation_deg))
    ny, nx = raster.top_m.shape
    c = raster.cell_size_m
    dt = 0.5 * c
    extent = np.hypot(nx * c, ny * c)
    lad, opaque = raster.lad_grid(), raster.opaque_top_m
    out = [np.zeros((d.shape[0], pts.shape[0])) for _ in range(2)] + [np.zeros((d.shape[0], pts.shape[0]), bool)]
    for i in range(d.shape[0]):
        dz = d[i, 2]
        t_max = extent if dz <= 1e-9 else min(extent, max(0.0, (raster.max_top_m - pts[:, 2].min()) / dz))
        n = int(np.ceil(t_max / dt))
        t = (np.arange(n) + 0.5) * dt
        x, y, z = (pts[:, k:k + 1] + t[None, :] * d[i, k] for k in range(3))
        col = np.floor((x - raster.x0_m) / c).astype(np.int64)
        row = np.floor((y - raster.y0_m) / c).astype(np.int64)
        valid = (col >= 0) & (col < nx) & (row >= 0) & (row < ny)
        colc, rowc = np.clip(col, 0, nx - 1), np.clip(row, 0, ny - 1)
        inside = valid & (z >= raster.base_m[rowc, colc]) & (z <= raster.top_m[rowc, colc])
        out[0][i] = inside.sum(axis=1) * dt
        out[1][i] = np.where(inside, lad[rowc, colc], 0.0).sum(axis=1) * dt
        if opaque is not None:
            out[2][i] = (valid & (z <= opaque[rowc, colc])).any(axis=1)
    return out


def test_the_ray_march_equals_the_plain_march_inside_and_outside_the_raster():
    """_march stops rays where the last one leaves the raster and reads the grids by flat
    index through a ring of empty cells: the same path lengths, LAD integrals (to round-off)
    and trunk hits as the plain march (points inside, on the edge and outside the raster)."""
    rng = np.random.default_rng(11)
    ny, nx = 14, 20
    top = rng.uniform(0.0, 9.0, (ny, nx))
    top[rng.random((ny, nx)) < 0.3] = 0.0
    base = np.minimum(top, rng.uniform(2.0, 5.0, (ny, nx)))
    opaque = np.where(rng.random((ny, nx)) < 0.05, rng.uniform(1.0, 6.0, (ny, nx)), 0.0)
    raster = can.CanopyRaster(x0_m=-3.0, y0_m=-2.0, cell_size_m=0.5, top_m=top, base_m=base,
                              leaf_area_density_m2_m3=0.8, extinction_coefficient=0.5,
                              lad_m2_m3=rng.uniform(0.2, 1.5, (ny, nx)), opaque_top_m=opaque)
    pts = np.column_stack([rng.uniform(-4.0, 8.0, 25), rng.uniform(-3.0, 6.0, 25), rng.uniform(0.5, 3.0, 25)])
    pts[0, :2] = (-3.0, -2.0)  # on a corner
    az = np.concatenate([rng.uniform(0.0, 360.0, 40), [0.0, 90.0, 180.0, 270.0]])
    el = np.concatenate([rng.uniform(1.0, 89.0, 40), [5.0, 30.0, 60.0, 89.0]])
    got = can._march(raster, pts, az, el)
    ref = _march_reference(raster, pts, az, el)
    np.testing.assert_array_equal(got[0], ref[0])  # samples in foliage: the same count
    np.testing.assert_array_equal(got[2], ref[2])
    # the LAD sums over fewer trailing zeros: numpy's pairwise summation may round differently
    np.testing.assert_allclose(got[1], ref[1], rtol=1e-14, atol=0.0)
