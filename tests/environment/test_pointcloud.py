"""Trees from a LiDAR point cloud: the contact-frequency inversion by hand, the voxel march against
analytic slabs, a simulated scan of a known stand recovered, and the one-line errors.

Hand and analytic values are worked out in the comments. The recovery tests scan the
project's synthetic stand (trunks off: an airborne scan cannot see stems under crowns, see
docs/model.md) with vertical pulses and compare what the inversion recovers with the stand.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from raccoonsim.cli import main
from raccoonsim.environment import canopy as can
from raccoonsim.environment import pointcloud as pc
from raccoonsim.environment.lidar_simulation import simulate_airborne_scan
from raccoonsim.environment.voxel_canopy import VoxelCanopy, optical_depth
from raccoonsim.errors import ScenarioError
from raccoonsim.schema.scenario import Canopy, Scenario, Wire
from _util import one_line_error

ROOT = Path(__file__).resolve().parents[2]
SHIPPED_LAZ = ROOT / "scenarios" / "data" / "harvard-forest-lidar.laz"
LIDAR_SCENARIO = ROOT / "scenarios" / "harvard-forest-lidar-28d.yaml"


# =====================================================================================
# 1. the inversion, by hand
# =====================================================================================
def test_contact_frequency_by_hand():
    # one column, three 1 m layers (0 at the ground), G = 0.5; 100 pulses: 50 return from the top
    # layer, 25 from the middle, none from the bottom, 25 from the ground.
    counts = np.array([0.0, 25.0, 50.0]).reshape(3, 1, 1)
    ground = np.array([[25.0]])
    lad = pc.contact_frequency_lad(counts, ground, 1.0, 0.5, min_pulses=1)
    # top: S_in 100, S_out 50 -> ln 2 / 0.5; middle: S_in 50, S_out 25 -> ln 2 / 0.5; bottom: no returns: 0
    assert lad[:, 0, 0] == pytest.approx([0.0, 2 * math.log(2), 2 * math.log(2)])
    # dz = 0.5 m doubles the density for the same counts
    assert pc.contact_frequency_lad(counts, ground, 0.5, 0.5, min_pulses=1)[2, 0, 0] == pytest.approx(4 * math.log(2))


def test_contact_frequency_agrees_with_pyforestscan():
    # pyforestscan's calculate_pad (Kamoske et al. 2019) on the same counts, an independent
    # implementation. It is installed without its dependencies (pip install --no-deps
    # pyforestscan): its calculate module needs only numpy and scipy, the package itself PDAL.
    pfs = pytest.importorskip("pyforestscan.calculate")
    rng = np.random.default_rng(3)
    counts = rng.poisson(4.0, (12, 5, 7)).astype(float)  # (layers, ny, nx), layer 0 at the ground
    counts[0] = 0.0  # no vegetation returns in the ground layer
    ground = rng.poisson(6.0, (5, 7)).astype(float)
    ours = pc.contact_frequency_lad(counts, ground, 0.5, 0.5, min_pulses=1, max_lad_m2_m3=1e9)
    # pyforestscan counts every return (ground ones in the lowest layer) in an (x, y, z) array
    theirs_in = counts.copy()
    theirs_in[0] += ground
    theirs = pfs.calculate_pad(np.transpose(theirs_in, (2, 1, 0)), voxel_height=0.5, beer_lambert_constant=0.5)
    theirs = np.transpose(theirs, (2, 1, 0))
    finite = np.isfinite(theirs)  # it leaves the ground layer and voxels stopping every pulse NaN
    assert finite[1:].sum() > 0.9 * counts[1:].size
    assert ours[finite] == pytest.approx(theirs[finite], rel=1e-12, abs=1e-12)


def test_contact_frequency_caps_a_voxel_that_stops_every_pulse_and_leaves_occluded_ones_empty():
    # 10 pulses, all stopped in the top layer: it holds the cap; nothing enters the layer below
    counts = np.array([0.0, 10.0]).reshape(2, 1, 1)
    lad = pc.contact_frequency_lad(counts, np.zeros((1, 1)), 1.0, 0.5, min_pulses=5, max_lad_m2_m3=3.0)
    assert lad[:, 0, 0] == pytest.approx([0.0, 3.0])
    # fewer than min_pulses entering the top layer: unobserved, empty
    lad = pc.contact_frequency_lad(np.array([0.0, 3.0]).reshape(2, 1, 1), np.ones((1, 1)), 1.0, 0.5, min_pulses=5)
    assert lad.max() == 0.0


def test_an_occluded_voxel_takes_its_neighbours_pooled_inversion():
    # 3 x 3 columns with 4 pulses each entering the bottom layer (2 return there, 2 reach the
    # ground): 4 < min_pulses = 5, so each takes the pooled 3 x 3 inversion at the centre: S_in 36,
    # S_out 18 -> ln 2 / (0.5 * 1)
    counts = np.zeros((2, 3, 3))
    counts[0] = 2.0
    counts[1] = 6.0  # the top layer: 10 enter, 6 return
    ground = np.full((3, 3), 2.0)
    lad = pc.pooled_contact_frequency_lad(counts, ground, 1.0, 0.5, min_pulses=5)
    assert lad[0, 1, 1] == pytest.approx(2 * math.log(2))
    assert lad[1, 1, 1] == pytest.approx(math.log(10 / 4) / 0.5)  # observed on its own


def test_terrain_of_a_plane_is_recovered_and_heights_are_above_it():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 40, 4000), rng.uniform(0, 30, 4000)
    z = 100.0 + 0.05 * x - 0.02 * y
    qx, qy = rng.uniform(1, 39, 500), rng.uniform(1, 29, 500)
    got = pc.terrain_elevation_m(x, y, z, qx, qy, 1.0)
    # the lowest return of a 1 m square lies at most one square's rise (0.05 + 0.02 m) below the plane
    assert np.abs(got - (100.0 + 0.05 * qx - 0.02 * qy)).max() < 0.07


def test_noise_returns_do_not_raise_the_canopy():
    # a flat 10 m x 10 m stand: ground at 50 m, leaves at 60 m; a bird at 400 m (class 1), a
    # classified high-noise return (class 18) at 90 m and a low-noise one (class 7) 5 m under ground
    rng = np.random.default_rng(4)
    n = 2000
    x, y = rng.uniform(0, 10, n), rng.uniform(0, 10, n)
    leaf = rng.random(n) < 0.3
    z = np.where(leaf, 60.0, 50.0)
    cls = np.where(leaf, 5, 2)
    x, y = np.r_[x, 5.0, 5.0, 5.0], np.r_[y, 5.0, 5.0, 5.0]
    z, cls = np.r_[z, 400.0, 90.0, 45.0], np.r_[cls, 1, 18, 7]
    grid = pc.voxel_canopy_from_cloud(pc.PointCloud(x, y, z, cls.astype(np.uint8)), 1.0, 0.5)
    assert grid.top_m.max() == pytest.approx(10.0) and grid.shape[0] == 11
    # 30 % of the pulses stop in the 10 m layer: LAD = ln(1 / 0.7) / 0.5 over the stand
    assert grid.leaf_area_index() == pytest.approx(math.log(1 / 0.7) / 0.5, rel=0.1)


# =====================================================================================
# 2. the voxel march against analytic slabs, and against the raster's for the same slab
# =====================================================================================
def _voxel_slab(z1_layer, z2_layer, half_width_m=60.0, cell_m=1.0, lad=1.0, g=0.5):
    n = round(2 * half_width_m / cell_m)
    grid = np.zeros((z2_layer, n, n))
    grid[z1_layer:z2_layer] = lad
    return VoxelCanopy(x0_m=-half_width_m, y0_m=-half_width_m, voxel_size_m=cell_m, voxel_height_m=cell_m,
                       lad_m2_m3=grid, extinction_coefficient=g, top_m=np.full((n, n), float(z2_layer)))


@pytest.mark.parametrize("elevation_deg", [90.0, 60.0, 35.0])
def test_voxel_slab_optical_depth_is_g_lad_times_the_slant_path(elevation_deg):
    # foliage 10..14 m, LAD 0.8, G 0.5, from (0, 0, 8): tau = 0.5 * 0.8 * 4 / sin(el); the midpoint
    # samples 0.5 m apart miss at most one step, G * LAD * 0.5 = 0.2 (the raster's march is as exact)
    v = _voxel_slab(10, 14, lad=0.8)
    expected = 0.5 * 0.8 * 4 / math.sin(math.radians(elevation_deg))
    pts = np.array([[0.0, 0.0, 8.0], [3.3, -2.1, 8.0], [-7.1, 4.4, 9.3]])
    tau = v.optical_depth(pts, np.array([150.0, 20.0]), np.array([elevation_deg] * 2))
    assert np.abs(tau - expected).max() <= 0.5 * 0.8 * 0.5 + 1e-9
    # vertical rays cross whole voxels: exact
    if elevation_deg == 90.0:
        assert tau == pytest.approx(np.full(tau.shape, expected), rel=1e-12)
    t = can.beam_transmittance(v, pts, np.array([150.0]), np.array([elevation_deg]))
    assert t == pytest.approx(np.exp(-v.optical_depth(pts, np.array([150.0]), np.array([elevation_deg]))))


def test_voxel_and_raster_slabs_shade_alike():
    v = _voxel_slab(10, 14, lad=0.8)
    n = 120
    r = can.CanopyRaster(x0_m=-60.0, y0_m=-60.0, cell_size_m=1.0, top_m=np.full((n, n), 14.0),
                         base_m=np.full((n, n), 10.0), leaf_area_density_m2_m3=0.8, extinction_coefficient=0.5)
    pts = np.array([[x, 0.0, 8.0] for x in np.linspace(-5, 5, 6)])
    az, el = np.array([90.0, 180.0, 250.0]), np.array([70.0, 45.0, 30.0])
    assert can.beam_transmittance(v, pts, az, el) == pytest.approx(can.beam_transmittance(r, pts, az, el), abs=0.01)
    assert can.sky_view_fraction(v, pts) == pytest.approx(can.sky_view_fraction(r, pts), abs=0.01)


def test_rays_outside_or_above_the_grid_see_open_sky():
    v = _voxel_slab(10, 14, half_width_m=5.0)
    # from above the foliage, and from beside the grid looking away from it
    pts = np.array([[0.0, 0.0, 15.0], [20.0, 0.0, 8.0]])
    assert optical_depth(v.lad_m2_m3, v.x0_m, v.y0_m, 1.0, 1.0, 0.5, pts, np.array([90.0]), np.array([40.0])) \
        == pytest.approx(np.zeros((1, 2)))


def test_leaf_area_index_of_a_voxel_grid_and_its_scaling():
    v = _voxel_slab(10, 14, lad=0.8)  # 4 layers of 1 m at 0.8: LAI 3.2
    assert v.leaf_area_index() == pytest.approx(3.2)
    assert v.with_leaf_area_index(1.6).leaf_area_index() == pytest.approx(1.6)
    assert v.max_top_m == 14.0


def test_shading_cache_key_covers_the_voxel_grid():
    pts = np.zeros((3, 3))
    a = _voxel_slab(10, 14, half_width_m=5.0, lad=0.8)
    b = _voxel_slab(10, 14, half_width_m=5.0, lad=0.8)
    grid = b.lad_m2_m3.copy()
    grid[12 - 1, 3, 4] = 0.9  # one voxel changed
    c = VoxelCanopy(b.x0_m, b.y0_m, 1.0, 1.0, grid, 0.5, b.top_m)
    assert can.table_key(a, pts, 2.0, 1.0) == can.table_key(b, pts, 2.0, 1.0)
    assert can.table_key(a, pts, 2.0, 1.0) != can.table_key(c, pts, 2.0, 1.0)


# =====================================================================================
# 3. a simulated scan of a known stand, recovered
# =====================================================================================
ORIGIN = (500_000.0, 4_000_000.0)


@pytest.fixture(scope="module")
def known_stand():
    """A synthetic stand (the former default's: 120 trees within 12 m of the wire) without trunks,
    LAD 0.5, and its scan at 50 pulses/m2 (a UAV scan) over terrain rising 5 % east and falling 2 %
    north from 100 m."""
    sc = Scenario.model_validate({"canopy": {"n_trees": 120, "lateral_extent_m": 12.0, "margin_m": 25.0,
                                             "leaf_area_density_m2_m3": 0.5, "trunk_diameter_m": 0.0}})
    raster = can.synthetic_canopy(sc.canopy, sc.wire, np.random.default_rng(1))
    cloud = simulate_airborne_scan(raster, 50.0, np.random.default_rng(2), origin_xy_m=ORIGIN,
                                   ground_elevation_m=100.0, ground_slope=(0.05, -0.02))
    grid = pc.voxel_canopy_from_cloud(cloud, 1.0, 0.5, origin_xy_m=ORIGIN, min_height_m=sc.canopy.min_height_m)
    return sc, raster, cloud, grid


def test_scan_simulation_follows_beer_lambert():
    # one uniform column 4 m deep, LAD 1, G 0.5: a fraction exp(-2) of pulses reaches the ground
    r = can.CanopyRaster(0.0, 0.0, 1.0, np.full((20, 20), 14.0), np.full((20, 20), 10.0), 1.0, 0.5)
    cloud = simulate_airborne_scan(r, 100.0, np.random.default_rng(5))
    assert cloud.is_ground.mean() == pytest.approx(math.exp(-2.0), abs=0.01)  # 40,000 pulses: sd 0.0017
    veg = ~cloud.is_ground
    assert cloud.z_m[veg].min() >= 10.0 and cloud.z_m[veg].max() <= 14.0


def test_recovered_grid_sits_on_the_stand(known_stand):
    _, raster, _, grid = known_stand
    # the grid covers the scanned raster: same south-west corner (both on whole metres)
    assert (grid.x0_m, grid.y0_m) == pytest.approx((raster.x0_m, raster.y0_m), abs=1e-6)


def test_recovered_height_model_matches_the_stands(known_stand):
    _, raster, _, grid = known_stand
    ny, nx = grid.top_m.shape
    known = raster.top_m[: 2 * ny, : 2 * nx].reshape(ny, 2, nx, 2).max(axis=(1, 3))  # 0.5 m cells -> 1 m
    crowned = known > 2.0
    err = grid.top_m[crowned] - known[crowned]
    # the highest return of ~50 pulses lies a little under the column's highest crown top: stated
    # tolerance, a median under 0.3 m low, 95 % of columns within 1 m, none above the crown
    assert np.median(err) == pytest.approx(0.0, abs=0.3)
    assert np.quantile(np.abs(err), 0.95) < 1.0
    assert err.max() < 0.05  # in memory, unrounded: no return above its crown
    # and the gaps: no column outside the crowns holds a return above 2 m
    assert grid.top_m[known == 0].max() < 2.0


def test_recovered_leaf_area_matches_the_stands(known_stand):
    _, raster, _, grid = known_stand
    # stated tolerance: the leaf area index within 5 %
    assert grid.leaf_area_index() == pytest.approx(raster.leaf_area_index(), rel=0.05)
    # and its profile: the leaf area per 1 m layer over the stand, within 5 % of the total in L1
    nz = grid.shape[0]
    edges = np.arange(nz + 1.0)
    depth = np.clip(np.minimum(raster.top_m[None], edges[1:, None, None])
                    - np.maximum(raster.base_m[None], edges[:-1, None, None]), 0.0, None)
    known_profile = (depth * raster.lad_grid()[None]).sum(axis=(1, 2)) * raster.cell_size_m ** 2
    got_profile = grid.lad_m2_m3.sum(axis=(1, 2)) * grid.voxel_size_m ** 2 * grid.voxel_height_m
    assert np.abs(got_profile - known_profile).sum() < 0.05 * known_profile.sum()


def test_shading_through_the_recovered_grid_matches_the_stands(known_stand):
    sc, raster, _, grid = known_stand
    pts = can.wire_points_xyz(sc.wire, np.linspace(0.0, sc.wire.length_m, 61))
    # sky view along the wire: stated tolerance 0.06 at every point, 0.02 on average
    svf_known, svf_got = can.sky_view_fraction(raster, pts), can.sky_view_fraction(grid, pts)
    assert np.abs(svf_got - svf_known).max() < 0.06
    assert abs(svf_got.mean() - svf_known.mean()) < 0.02
    # beam transmittance along the wire over a day's sun path (every 10 deg of azimuth, the sun's
    # elevation a dome 15..65 deg): the day's mean per point within 0.06, the wire's within 0.02
    az = np.arange(90.0, 271.0, 10.0)
    el = 15.0 + 50.0 * np.sin(np.radians(az - 90.0))
    t_known, t_got = can.beam_transmittance(raster, pts, az, el), can.beam_transmittance(grid, pts, az, el)
    assert np.abs(t_got.mean(axis=0) - t_known.mean(axis=0)).max() < 0.06
    assert abs(t_got.mean() - t_known.mean()) < 0.02


# =====================================================================================
# 4. files: LAS/LAZ round trip, the scenario's edge, one-line errors
# =====================================================================================
@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_point_cloud_round_trip(tmp_path, suffix):
    cloud = pc.PointCloud(x_m=np.array([500000.0, 500001.25]), y_m=np.array([4e6, 4e6 + 3.5]),
                          z_m=np.array([101.0, 118.37]), classification=np.array([2, 5], dtype=np.uint8))
    path = tmp_path / f"c{suffix}"
    pc.write_point_cloud(path, cloud)
    back = pc.read_point_cloud(path)
    for a, b in zip((back.x_m, back.y_m, back.z_m), (cloud.x_m, cloud.y_m, cloud.z_m)):
        assert a == pytest.approx(b, abs=0.005)
    assert list(back.classification) == [2, 5]


def _lidar_dict(laz: Path) -> dict:
    data = yaml.safe_load(LIDAR_SCENARIO.read_text())
    data["canopy"]["path"] = str(laz)
    data["simulation"]["duration_days"] = 1
    return data


def _run_cli_expect_2(tmp_path, capsys, data, *needles):
    p = tmp_path / "sc.yaml"
    p.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "-q", "--no-plot"]) == 2
    line = one_line_error(capsys.readouterr().err, *needles)
    assert not out.exists()
    return line


def test_a_las_without_ground_returns_is_a_one_line_error(tmp_path, capsys):
    cloud = pc.read_point_cloud(SHIPPED_LAZ)
    veg = ~cloud.is_ground
    bad = tmp_path / "no-ground.las"
    pc.write_point_cloud(bad, pc.PointCloud(cloud.x_m[veg], cloud.y_m[veg], cloud.z_m[veg],
                                            cloud.classification[veg]))
    _run_cli_expect_2(tmp_path, capsys, _lidar_dict(bad), "no-ground.las", "canopy.path", "no ground returns")


def test_a_file_that_is_not_a_point_cloud_is_a_one_line_error(tmp_path, capsys):
    bad = tmp_path / "junk.laz"
    bad.write_bytes(b"not a LAS file at all")
    _run_cli_expect_2(tmp_path, capsys, _lidar_dict(bad), "canopy.path", "cannot read the point cloud")


def test_an_anchor_outside_the_scan_is_a_one_line_error(tmp_path, capsys):
    data = _lidar_dict(SHIPPED_LAZ)
    data["wire"]["anchor_b_xy_m"] = [732130.0, 4713300.0]  # 100 m north: beyond the scan
    data["wire"]["height_b_m"] = 9
    _run_cli_expect_2(tmp_path, capsys, data, "wire.anchor_b_xy_m", "outside the point cloud")


def test_pointcloud_without_a_path_or_anchors_is_refused(tmp_path, capsys):
    data = _lidar_dict(SHIPPED_LAZ)
    del data["canopy"]["path"]
    _run_cli_expect_2(tmp_path, capsys, data, "canopy.path", "pointcloud")


def test_load_point_cloud_names_the_file_and_key(tmp_path):
    with pytest.raises(ScenarioError) as exc:
        pc.load_point_cloud(tmp_path / "absent.laz")
    assert exc.value.key == "canopy.path" and "absent.laz" in exc.value.one_line()


def test_shipped_laz_is_small_and_recovers_its_stand():
    import sys

    assert SHIPPED_LAZ.stat().st_size < 400_000
    sys.path.insert(0, str(SHIPPED_LAZ.parent))
    try:
        import make_lidar
    finally:
        sys.path.pop(0)
    raster = can.synthetic_canopy(make_lidar.STAND, make_lidar.WIRE, np.random.default_rng(23))
    grid = pc.voxel_canopy_for_scenario(Canopy(source="pointcloud", path=str(SHIPPED_LAZ), margin_m=40),
                                        Wire(anchor_a_xy_m=make_lidar.ANCHOR_A,
                                             anchor_b_xy_m=(make_lidar.ANCHOR_A[0] + 30.0, make_lidar.ANCHOR_A[1]),
                                             height_a_m=9, height_b_m=9))
    # 12 pulses/m2 under LAD up to 1 m2/m3 and opaque trunks: the occlusion the docs state (leaf
    # area 10-20 % low, the sky view a few hundredths brighter); stated tolerance: LAI within 20 %
    assert grid.leaf_area_index() == pytest.approx(raster.leaf_area_index(), rel=0.2)
    pts = can.wire_points_xyz(make_lidar.WIRE, np.linspace(0.0, 30.0, 31))
    assert can.sky_view_fraction(grid, pts).mean() == pytest.approx(can.sky_view_fraction(raster, pts).mean(),
                                                                     abs=0.06)


def test_the_voxel_canopy_itself_refuses_an_anchor_off_the_scan():
    # the run's own check, not only the loader's
    with pytest.raises(ScenarioError) as exc:
        pc.voxel_canopy_for_scenario(Canopy(source="pointcloud", path=str(SHIPPED_LAZ)),
                                     Wire(anchor_a_xy_m=(0.0, 0.0), anchor_b_xy_m=(30.0, 0.0)))
    assert exc.value.key == "wire.anchor_a_xy_m" and "outside the point cloud" in exc.value.message


def test_the_scan_is_cropped_to_the_margin_around_the_anchors():
    wire = Wire(anchor_a_xy_m=(732_100.0, 4_713_200.0), anchor_b_xy_m=(732_130.0, 4_713_200.0))
    cloud = pc.read_point_cloud(SHIPPED_LAZ)
    kept = pc.crop(cloud, wire, 10.0)
    assert kept.x_m.min() >= 732_090.0 and kept.x_m.max() <= 732_140.0
    assert kept.y_m.min() >= 4_713_190.0 and kept.y_m.max() <= 4_713_210.0
    assert 0 < kept.x_m.size < cloud.x_m.size
    # the grid covers the cropped box only: 50 m x 20 m of 1 m voxels (whole voxels from the first return)
    grid = pc.voxel_canopy_for_scenario(Canopy(source="pointcloud", path=str(SHIPPED_LAZ), margin_m=10.0), wire)
    assert grid.shape[1:] in ((20, 50), (21, 51), (20, 51), (21, 50))


def test_the_shipped_lidar_scenario_runs_through_the_cli(tmp_path, monkeypatch):
    import json

    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "out"
    assert main(["run", str(LIDAR_SCENARIO), "--days", "1", "--out", str(out), "-q", "--no-plot"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["harvested_wh"] > 0
    files = summary["provenance"]["input_files"]
    assert Path(files["canopy.path"]["path"]).name == "harvard-forest-lidar.laz"
    assert len(files["canopy.path"]["sha256"]) == 64
    # the shading table and the sky view of the voxel grid were cached for the next run
    assert {"shading", "skyview"} <= {p.name.split("-")[0] for p in (tmp_path / "cache").glob("*.npz")}


def test_reading_within_bounds_keeps_what_cropping_keeps():
    wire = Wire(anchor_a_xy_m=(732_100.0, 4_713_200.0), anchor_b_xy_m=(732_130.0, 4_713_200.0))
    whole = pc.read_point_cloud(SHIPPED_LAZ)
    part = pc.read_point_cloud(SHIPPED_LAZ, pc.crop_box(wire, 5.0))
    cut = pc.crop(whole, wire, 5.0)
    assert part.x_m.size == cut.x_m.size < whole.x_m.size
    assert np.array_equal(part.z_m, cut.z_m) and np.array_equal(part.classification, cut.classification)
    west, south, east, north = pc.header_bounds(SHIPPED_LAZ)
    assert (west, south, east, north) == pytest.approx(whole.bounds, abs=0.01)


def test_pointcloud_without_anchors_is_refused(tmp_path, capsys):
    data = _lidar_dict(SHIPPED_LAZ)
    del data["wire"]["anchor_a_xy_m"], data["wire"]["anchor_b_xy_m"]
    _run_cli_expect_2(tmp_path, capsys, data, "wire.anchor_a_xy_m", "canopy.source is pointcloud")


def _flat_stand(angle_deg=None):
    """Ground at 50 m, leaves at 60 m stopping 30 % of 2,000 pulses over 10 m x 10 m."""
    rng = np.random.default_rng(4)
    n = 2000
    x, y = rng.uniform(0, 10, n), rng.uniform(0, 10, n)
    leaf = rng.random(n) < 0.3
    angle = None if angle_deg is None else np.full(n, angle_deg)
    return pc.PointCloud(x, y, np.where(leaf, 60.0, 50.0), np.where(leaf, 5, 2).astype(np.uint8), angle)


def test_slanted_pulses_scale_the_density_by_the_cosine_of_their_scan_angle(tmp_path):
    # a pulse 20 deg off nadir crosses the 1 m layer along 1 / cos 20 m: the same penetration means
    # cos 20 times the LAD; the angle survives a LAZ round trip (steps of 0.006 deg)
    vertical = pc.voxel_canopy_from_cloud(_flat_stand(), 1.0, 0.5)
    path = tmp_path / "slanted.laz"
    pc.write_point_cloud(path, _flat_stand(20.0))
    back = pc.read_point_cloud(path)
    assert back.scan_angle_deg == pytest.approx(np.full(2000, 20.0), abs=0.003)
    slanted = pc.voxel_canopy_from_cloud(back, 1.0, 0.5)
    assert slanted.leaf_area_index() == pytest.approx(vertical.leaf_area_index() * math.cos(math.radians(20.0)),
                                                      rel=1e-3)
    # a file without angles (all zero) reads as vertical pulses
    pc.write_point_cloud(tmp_path / "v.laz", _flat_stand())
    assert pc.read_point_cloud(tmp_path / "v.laz").scan_angle_deg is None


def test_withheld_returns_are_not_read(tmp_path):
    import laspy

    path = tmp_path / "w.las"
    pc.write_point_cloud(path, _flat_stand())
    las = laspy.read(str(path))
    withheld = np.zeros(len(las.x), dtype=bool)
    withheld[:500] = True
    las.withheld = withheld
    las.write(str(path))
    assert pc.read_point_cloud(path).x_m.size == 1500
