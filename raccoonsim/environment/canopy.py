"""The tree canopy over the wire: a raster of crowns, beam transmittance and sky view.

Coordinates: x east, y north, z up, metres; the origin is the ground point under anchor A.
The wire runs from A along ``wire.azimuth_deg``; position ``s`` (metres along the wire) is
the point of :class:`raccoonsim.wire.WireGeometry` at arc length ``s`` (a straight line, or
a catenary when the wire sags).

Canopy raster
    Two rasters on the same grid: crown top height and crown base height per cell
    (``top <= base`` means no foliage). Synthetic stands place ``n_trees`` ellipsoidal
    crowns at random (seeded) around the wire; where crowns overlap the column between the
    lowest base and the highest top counts as foliage (a slight overestimate, documented).

Beam transmittance (Beer-Lambert, Monsi & Saeki 1953; Campbell & Norman 1998, ch. 15)
    T(s, sun) = exp(-G * LAD * L(s, sun))
    with G the leaf projection function (0.5 for a spherical leaf angle distribution), LAD the
    leaf area density [m2/m3] and L the path length [m] of the ray from the wire point toward
    the sun inside foliage, found by marching along the ray in half-cell steps.
    No library does ray-marched path lengths through a raster canopy, hence by hand.

    Leaf area density may vary per cell (``lad_m2_m3``), so the optical depth is the sum of
    G * LAD * dl along the ray. Trunks are opaque: a ray that meets a cell below its
    ``opaque_top_m`` is blocked (T = 0).

Seasons
    Deciduous crowns scale their optical depth by a leaf factor f(day of year): 1 in full
    leaf, ``leaf_off_fraction`` when bare, with half-cosine ramps between the leaf-fall and
    leaf-out dates. Since T = exp(-tau), the seasonal transmittance is T_leaf_on ** f, so
    one leaf-on table serves the whole year.

Sky view (diffuse)
    For an isotropic sky on a horizontal panel, the fraction of sky diffuse that arrives is
    SVF(s) = (1/pi) * integral over the hemisphere of T(s, dir) * cos(theta) dOmega,
    sampled with cosine-weighted stratified directions (equal weights). The horizon band of
    Perez's model is seen through a ring of directions 3 deg above the horizon.

Cache
    The leaf-on beam transmittance table depends only on the raster, the wire points and
    the table's resolution; it is saved under the user cache directory
    (``RACCOONSIM_CACHE_DIR``, else the platform's, e.g. ``~/.cache/raccoonsim``) keyed by a
    hash of those, so the next run of the same canopy and wire reads it instead of
    recomputing. ``RACCOONSIM_CACHE_DIR=off`` disables it.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..cache import cache_dir
from ..errors import ScenarioError
from ..schema.scenario import Canopy, Wire
from ..hardware.wire import WireGeometry

#: Bump when the ray marching changes, so cached tables from older code are not reused.
SHADING_ALGORITHM_VERSION = 2


@dataclass(frozen=True)
class CanopyRaster:
    """Crown top and base heights on a regular grid; cell (i, j) spans y0+i*c .. , x0+j*c .."""

    x0_m: float
    y0_m: float
    cell_size_m: float
    top_m: np.ndarray  # (ny, nx)
    base_m: np.ndarray  # (ny, nx)
    leaf_area_density_m2_m3: float
    extinction_coefficient: float
    lad_m2_m3: np.ndarray | None = None  # (ny, nx) per-cell LAD; None: leaf_area_density_m2_m3 everywhere
    opaque_top_m: np.ndarray | None = None  # (ny, nx) opaque (trunk) from the ground to this height; 0: none

    @property
    def max_top_m(self) -> float:
        tops = [float(self.top_m.max()) if self.top_m.size else 0.0]
        if self.opaque_top_m is not None and self.opaque_top_m.size:
            tops.append(float(self.opaque_top_m.max()))
        return max(tops)

    def lad_grid(self) -> np.ndarray:
        if self.lad_m2_m3 is not None:
            return self.lad_m2_m3
        return np.full(self.top_m.shape, float(self.leaf_area_density_m2_m3))

    def leaf_area_index(self) -> float:
        """Leaf area per ground area over the raster: sum(LAD * crown depth) / n_cells."""
        depth = np.maximum(self.top_m - self.base_m, 0.0)
        return float((self.lad_grid() * depth).sum() / max(depth.size, 1))

    def digest(self) -> str:
        """A hash of everything the beam transmittance depends on."""
        h = hashlib.sha256()
        for v in (self.x0_m, self.y0_m, self.cell_size_m, self.extinction_coefficient):
            h.update(np.float64(v).tobytes())
        for a in (self.top_m, self.base_m, self.lad_grid(),
                  self.opaque_top_m if self.opaque_top_m is not None else np.zeros(0)):
            a = np.ascontiguousarray(a, dtype=np.float64)
            h.update(str(a.shape).encode())
            h.update(a.tobytes())
        return h.hexdigest()


def wire_slope_rad(wire: Wire) -> float:
    """Slope of the chord from A to B: atan((h_b - h_a) / span) (the wire's own slope varies if it sags)."""
    g = WireGeometry.from_wire(wire)
    return float(np.arctan2(wire.height_b_m - wire.height_a_m, g.span_m))


def wire_points_xyz(wire: Wire, positions_m: np.ndarray) -> np.ndarray:
    """(n, 3) coordinates of the wire points at ``positions_m`` (arc length from A; a catenary if it sags)."""
    return WireGeometry.from_wire(wire).points_xyz(np.asarray(positions_m, dtype=float))


def synthetic_canopy(params: Canopy, wire: Wire, rng: np.random.Generator) -> CanopyRaster:
    """A stand of ``n_trees`` ellipsoidal crowns around the wire, drawn from ``rng``.

    Trees stand uniformly in a band ``lateral_extent_m`` either side of the wire's line and
    from ``margin_m`` before A to ``margin_m`` past B; heights and crown radii are uniform
    in their ranges; the crown is an ellipsoid of horizontal radius r and vertical
    half-depth ``crown_depth_fraction * H / 2`` whose top is the tree top H.
    """
    n = params.n_trees
    length_h = WireGeometry.from_wire(wire).span_m
    along = rng.uniform(-params.margin_m, length_h + params.margin_m, n)
    lateral = rng.uniform(-params.lateral_extent_m, params.lateral_extent_m, n)
    height = rng.uniform(params.tree_height_min_m, params.tree_height_max_m, n)
    radius = rng.uniform(params.crown_radius_min_m, params.crown_radius_max_m, n)
    half_depth = params.crown_depth_fraction * height / 2.0
    centre_z = height - half_depth

    az = np.radians(wire.azimuth_deg)
    ux, uy = np.sin(az), np.cos(az)  # along the wire
    vx, vy = np.cos(az), -np.sin(az)  # to its right
    cx = along * ux + lateral * vx
    cy = along * uy + lateral * vy

    pad = params.margin_m + params.lateral_extent_m + params.crown_radius_max_m
    ends_x = np.array([0.0, length_h * ux])
    ends_y = np.array([0.0, length_h * uy])
    c = params.cell_size_m
    x0, x1 = ends_x.min() - pad, ends_x.max() + pad
    y0, y1 = ends_y.min() - pad, ends_y.max() + pad
    nx, ny = int(np.ceil((x1 - x0) / c)), int(np.ceil((y1 - y0) / c))
    xs = x0 + (np.arange(nx) + 0.5) * c
    ys = y0 + (np.arange(ny) + 0.5) * c

    # drawn after the stand so that the spread never moves a tree
    lad_tree = params.leaf_area_density_m2_m3 * rng.uniform(1.0 - params.leaf_area_density_spread,
                                                           1.0 + params.leaf_area_density_spread, n)
    top = np.zeros((ny, nx))
    base = np.full((ny, nx), np.inf)
    lad = np.zeros((ny, nx))
    trunk = np.zeros((ny, nx))
    r_trunk = params.trunk_diameter_m / 2.0
    for k in range(n):  # a loop over trees, each step vectorised over the raster
        dist2 = (xs[None, :] - cx[k]) ** 2 + (ys[:, None] - cy[k]) ** 2
        d2 = dist2 / radius[k] ** 2
        inside = d2 < 1.0
        h = half_depth[k] * np.sqrt(np.where(inside, 1.0 - d2, 0.0))
        top = np.where(inside, np.maximum(top, centre_z[k] + h), top)
        base = np.where(inside, np.minimum(base, centre_z[k] - h), base)
        lad = np.where(inside, np.maximum(lad, lad_tree[k]), lad)
        if r_trunk > 0:
            # the trunk: cells within its radius, and always the cell holding its centre
            stem = dist2 <= r_trunk ** 2
            i, j = int((cy[k] - y0) // c), int((cx[k] - x0) // c)
            if 0 <= i < ny and 0 <= j < nx:
                stem[i, j] = True
            trunk = np.where(stem, np.maximum(trunk, centre_z[k]), trunk)
    base = np.where(np.isfinite(base), base, 0.0)
    return CanopyRaster(x0_m=float(x0), y0_m=float(y0), cell_size_m=c, top_m=top, base_m=base,
                        leaf_area_density_m2_m3=params.leaf_area_density_m2_m3,
                        extinction_coefficient=params.extinction_coefficient,
                        lad_m2_m3=lad if params.leaf_area_density_spread > 0 else None,
                        opaque_top_m=trunk if r_trunk > 0 else None)


def _with_leaf_area_index(raster: CanopyRaster, lai: float | None) -> CanopyRaster:
    """The raster with its LAD scaled so that its leaf area index is ``lai`` (None: unchanged)."""
    if lai is None:
        return raster
    now = raster.leaf_area_index()
    if now <= 0:
        return raster
    scale = lai / now
    lad = raster.lad_m2_m3 * scale if raster.lad_m2_m3 is not None else None
    return CanopyRaster(raster.x0_m, raster.y0_m, raster.cell_size_m, raster.top_m, raster.base_m,
                        raster.leaf_area_density_m2_m3 * scale, raster.extinction_coefficient, lad,
                        raster.opaque_top_m)


# ---- canopy height models from files ----------------------------------------------------------
@dataclass(frozen=True)
class HeightModel:
    """A canopy height model as read: heights [m], rows north to south, and its grid."""

    height_m: np.ndarray  # (ny, nx), row 0 is the northern edge
    cell_size_m: float
    west_m: float  # x of the western edge
    north_m: float  # y of the northern edge

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        ny, nx = self.height_m.shape
        return (self.west_m, self.north_m - ny * self.cell_size_m, self.west_m + nx * self.cell_size_m,
                self.north_m)


def read_height_model(path: str | Path) -> HeightModel:
    """Read a GeoTIFF (with rasterio) or a ``.npy`` with a ``.yaml`` sidecar. Raises ValueError."""
    path = Path(path)
    if path.suffix.lower() == ".npy":
        import yaml

        side = path.with_suffix(".yaml")
        if not side.is_file():
            raise ValueError(f"a .npy canopy needs {side.name} beside it (cell_size_m, origin_xy_m)")
        meta = yaml.safe_load(side.read_text()) or {}
        try:
            cell = float(meta["cell_size_m"])
            west, north = (float(v) for v in meta["origin_xy_m"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"{side.name} must give cell_size_m and origin_xy_m: [x_west, y_north]") from None
        arr = np.load(path, allow_pickle=False)
    else:
        import rasterio

        with rasterio.open(path) as src:
            t = src.transform
            if t.b != 0 or t.d != 0:
                raise ValueError("rotated rasters are not supported")
            if t.e >= 0:
                raise ValueError("the raster must be north-up (negative y pixel size)")
            if abs(abs(t.a) - abs(t.e)) > 1e-6 * abs(t.a):
                raise ValueError(f"cells must be square (got {t.a:g} x {-t.e:g})")
            if src.crs is not None and src.crs.is_geographic:
                raise ValueError("the raster is in degrees; reproject it to a metric CRS (e.g. UTM)")
            band = src.read(1, masked=True)
            arr = np.ma.filled(band.astype(float), 0.0)
            cell, west, north = float(t.a), float(t.c), float(t.f)
    arr = np.asarray(arr, dtype=float)
    if arr.ndim != 2 or min(arr.shape) < 2:
        raise ValueError(f"expected a 2-D height raster, got shape {arr.shape}")
    if not np.isfinite(cell) or cell <= 0:
        raise ValueError("the cell size must be positive")
    arr = np.where(np.isfinite(arr), arr, 0.0)
    if arr.max() > 150:
        raise ValueError(f"heights up to {arr.max():g} m: is the raster a canopy height model in metres?")
    return HeightModel(height_m=arr, cell_size_m=cell, west_m=west, north_m=north)


def raster_from_height_model(chm: HeightModel, params: Canopy, anchor_a_xy_m: tuple[float, float]) -> CanopyRaster:
    """Crowns from a canopy height model, in coordinates whose origin is under anchor A.

    Each cell at least ``min_height_m`` tall holds foliage from ``(1 - crown_depth_fraction)``
    times its height up to its height (a CHM sees only the top of the canopy).
    """
    top = np.flipud(chm.height_m)  # row 0 south, as CanopyRaster wants
    leafy = top >= params.min_height_m
    base = np.where(leafy, top * (1.0 - params.crown_depth_fraction), 0.0)
    top = np.where(leafy, top, 0.0)
    ny = top.shape[0]
    south = chm.north_m - ny * chm.cell_size_m
    return CanopyRaster(x0_m=chm.west_m - anchor_a_xy_m[0], y0_m=south - anchor_a_xy_m[1],
                        cell_size_m=chm.cell_size_m, top_m=top, base_m=base,
                        leaf_area_density_m2_m3=params.leaf_area_density_m2_m3,
                        extinction_coefficient=params.extinction_coefficient)


def load_height_model(path: str | Path | None) -> HeightModel:
    """Read ``canopy.path``, or a one-line :class:`ScenarioError` naming it."""
    if not path or not Path(path).is_file():
        raise ScenarioError(str(path), "canopy.path", "no such canopy height model")
    try:
        return read_height_model(path)
    except Exception as exc:  # rasterio and numpy raise many types for a bad file
        msg = " ".join(str(exc).split()) or exc.__class__.__name__
        raise ScenarioError(str(path), "canopy.path", f"cannot read the canopy height model: {msg}") from None


def check_wire_on_raster(chm: HeightModel, wire: Wire, path: str) -> None:
    """Both anchors must lie inside the raster's extent."""
    x0, y0, x1, y1 = chm.bounds
    for key in ("anchor_a_xy_m", "anchor_b_xy_m"):
        x, y = getattr(wire, key)
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            raise ScenarioError(path, f"wire.{key}", f"({x:.2f}, {y:.2f}) lies outside the raster's extent "
                                                      f"x {x0:.2f}..{x1:.2f}, y {y0:.2f}..{y1:.2f}")


def canopy_for_scenario(params: Canopy, wire: Wire, rng: np.random.Generator) -> CanopyRaster | None:
    """The scenario's canopy raster (None for open sky), its LAD set by the leaf area index if given."""
    if params.source == "none":
        return None
    if params.source == "synthetic":
        raster = synthetic_canopy(params, wire, rng)
    else:
        chm = load_height_model(params.path)
        check_wire_on_raster(chm, wire, str(params.path))
        raster = raster_from_height_model(chm, params, wire.anchor_a_xy_m)
    return _with_leaf_area_index(raster, params.leaf_area_index)


# ---- seasons ---------------------------------------------------------------------------------
def _doy(month_day: str) -> float:
    return float(pd.Timestamp(f"2001-{month_day}").dayofyear)


def leaf_factor(day_of_year: float, params: Canopy) -> float:
    """Fraction of the leaf-on optical depth on ``day_of_year`` (1 evergreen; see module doc)."""
    if params.leaf_habit == "evergreen":
        return 1.0
    off = params.leaf_off_fraction

    def ramp(d: float, start: float, end: float) -> float | None:
        """Progress 0..1 through [start, end] (dates may wrap the year), None outside."""
        length = (end - start) % 365.0
        into = (d - start) % 365.0
        if length == 0 or into > length:
            return None
        return 0.5 - 0.5 * np.cos(np.pi * into / length)

    d = float(day_of_year)
    fs, fe = _doy(params.leaf_fall_start), _doy(params.leaf_fall_end)
    os_, oe = _doy(params.leaf_out_start), _doy(params.leaf_out_end)
    fall = ramp(d, fs, fe)
    if fall is not None:
        return float(1.0 - (1.0 - off) * fall)
    out = ramp(d, os_, oe)
    if out is not None:
        return float(off + (1.0 - off) * out)
    # between the ramps: bare from leaf-fall end to leaf-out start, else in leaf
    bare = (d - fe) % 365.0 < (os_ - fe) % 365.0
    return float(off if bare else 1.0)


def _directions(azimuth_deg: np.ndarray, elevation_deg: np.ndarray) -> np.ndarray:
    az = np.radians(np.asarray(azimuth_deg, dtype=float))
    el = np.radians(np.asarray(elevation_deg, dtype=float))
    return np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], axis=-1)


def _march(raster: CanopyRaster, points_xyz: np.ndarray, azimuth_deg: np.ndarray,
           elevation_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays from each point toward each direction, marched in half-cell steps.

    Returns (path length in foliage [m], integral of LAD along it [m2/m2], blocked by a
    trunk), each (n_directions, n_points). Rays stop once above the highest crown or outside
    the raster (beyond it: open sky).
    """
    pts = np.asarray(points_xyz, dtype=float)
    d = _directions(np.atleast_1d(azimuth_deg), np.atleast_1d(elevation_deg))  # (nd, 3)
    nd = d.shape[0]
    path = np.zeros((nd, pts.shape[0]))
    lad_path = np.zeros((nd, pts.shape[0]))
    blocked = np.zeros((nd, pts.shape[0]), dtype=bool)
    if raster.top_m.size == 0 or raster.max_top_m <= 0:
        return path, lad_path, blocked
    ny, nx = raster.top_m.shape
    c = raster.cell_size_m
    dt = 0.5 * c
    extent = np.hypot(nx * c, ny * c)
    zmax = raster.max_top_m
    lad = raster.lad_grid()
    opaque = raster.opaque_top_m
    # the grids with a ring of cells outside the raster around them (never foliage, never a
    # trunk: base +inf, top and trunk -inf, no leaves), read by flat index: a sample outside is
    # clipped into the ring, where nothing counts
    def ring(a, value):
        out = np.full((ny + 2, nx + 2), value, dtype=float)
        out[1:-1, 1:-1] = a
        return out.ravel()

    base_flat, top_flat, lad_flat = ring(raster.base_m, np.inf), ring(raster.top_m, -np.inf), ring(lad, 0.0)
    opaque_flat = ring(opaque, -np.inf) if opaque is not None else None
    x_lo, y_lo = raster.x0_m, raster.y0_m
    x_hi, y_hi = x_lo + nx * c, y_lo + ny * c
    for i in range(nd):  # one direction at a time keeps memory at n_points x n_samples
        dz = d[i, 2]
        if dz <= 1e-9:
            t_max = extent
        else:
            t_max = min(extent, max(0.0, (zmax - pts[:, 2].min()) / dz))
        # where the last ray leaves the raster's square (beyond it every sample is outside:
        # open sky), plus two samples against round-off; the sums lose only trailing zeros
        # (numpy's pairwise summation may then round the LAD integral an ulp differently)
        t_out = np.full(pts.shape[0], np.inf)
        for k, lo_k, hi_k in ((0, x_lo, x_hi), (1, y_lo, y_hi)):
            if d[i, k] > 1e-12:
                t_out = np.minimum(t_out, (hi_k - pts[:, k]) / d[i, k])
            elif d[i, k] < -1e-12:
                t_out = np.minimum(t_out, (lo_k - pts[:, k]) / d[i, k])
        t_max = min(t_max, max(0.0, float(t_out.max())) + 2.0 * dt)
        n = int(np.ceil(t_max / dt))
        if n == 0:
            continue
        t = (np.arange(n) + 0.5) * dt  # (ns,)
        x = pts[:, 0:1] + t[None, :] * d[i, 0]
        y = pts[:, 1:2] + t[None, :] * d[i, 1]
        z = pts[:, 2:3] + t[None, :] * dz
        col = np.floor((x - raster.x0_m) / c).astype(np.int64)
        row = np.floor((y - raster.y0_m) / c).astype(np.int64)
        np.clip(col, -1, nx, out=col)
        np.clip(row, -1, ny, out=row)
        cell = (row + 1) * (nx + 2) + (col + 1)
        inside = (z >= np.take(base_flat, cell)) & (z <= np.take(top_flat, cell))
        path[i] = inside.sum(axis=1) * dt
        lad_path[i] = np.where(inside, np.take(lad_flat, cell), 0.0).sum(axis=1) * dt
        if opaque is not None:
            blocked[i] = (z <= np.take(opaque_flat, cell)).any(axis=1)
    return path, lad_path, blocked


def foliage_path_length_m(raster: CanopyRaster, points_xyz: np.ndarray, azimuth_deg: np.ndarray,
                          elevation_deg: np.ndarray) -> np.ndarray:
    """Path length [m] inside foliage of rays from each point toward each direction.

    Returns an array (n_directions, n_points). Rays march in steps of half a cell until they
    rise above the highest crown or leave the raster (beyond it: open sky).
    """
    return _march(raster, points_xyz, azimuth_deg, elevation_deg)[0]


def beam_transmittance(raster: CanopyRaster | None, points_xyz: np.ndarray, azimuth_deg: np.ndarray,
                       elevation_deg: np.ndarray) -> np.ndarray:
    """Beer-Lambert beam transmittance T = exp(-G * integral of LAD dl), zero through a trunk.

    Shape (n_directions, n_points); leaf-on.
    """
    az = np.atleast_1d(azimuth_deg)
    if raster is None:
        return np.ones((az.size, np.asarray(points_xyz).shape[0]))
    _, lad_path, blocked = _march(raster, points_xyz, az, elevation_deg)
    return np.where(blocked, 0.0, np.exp(-raster.extinction_coefficient * lad_path))


def _seasonal(t_leaf_on: np.ndarray, leaf_factor: float) -> np.ndarray:
    """T ** f, keeping T = 0 (a trunk, the sun below the horizon) at 0 even for f = 0."""
    if leaf_factor == 1.0:
        return t_leaf_on
    return np.where(t_leaf_on > 0, t_leaf_on ** leaf_factor, 0.0)


def _hemisphere(n_zenith: int, n_azimuth: int) -> tuple[np.ndarray, np.ndarray]:
    i = np.arange(n_zenith)
    theta = np.arcsin(np.sqrt((i + 0.5) / n_zenith))
    el = 90.0 - np.degrees(theta)
    az = (np.arange(n_azimuth)[None, :] + 0.5 * (i[:, None] % 2)) * (360.0 / n_azimuth)
    return az.ravel(), np.repeat(el, n_azimuth)


@dataclass(frozen=True)
class SkyView:
    """Leaf-on transmittance toward the sky-view and horizon sample directions, per point.

    ``fraction(f)`` and ``horizon(f)`` apply a leaf factor f (T ** f) before averaging.
    """

    hemisphere_t: np.ndarray  # (n_dir, n_points), cosine-weighted samples
    horizon_t: np.ndarray  # (n_azimuth, n_points), 3 deg above the horizon

    def fraction(self, leaf_factor: float = 1.0) -> np.ndarray:
        return _seasonal(self.hemisphere_t, leaf_factor).mean(axis=0)

    def horizon(self, leaf_factor: float = 1.0) -> np.ndarray:
        return _seasonal(self.horizon_t, leaf_factor).mean(axis=0)


def sky_view(raster: CanopyRaster | None, points_xyz: np.ndarray, n_zenith: int = 8,
             n_azimuth: int = 24) -> SkyView:
    az, el = _hemisphere(n_zenith, n_azimuth)
    ring = np.arange(36) * 10.0
    return SkyView(hemisphere_t=beam_transmittance(raster, points_xyz, az, el),
                   horizon_t=beam_transmittance(raster, points_xyz, ring, np.full(ring.size, 3.0)))


def sky_view_fraction(raster: CanopyRaster | None, points_xyz: np.ndarray, n_zenith: int = 8,
                      n_azimuth: int = 24) -> np.ndarray:
    """Cosine-weighted fraction of the isotropic sky seen through the canopy, per point.

    Stratified cosine-weighted sampling: sin^2(theta_i) = (i + 1/2) / n_zenith, azimuths
    evenly spaced (offset by half a step on alternate rings); all samples weigh the same.
    Open sky gives exactly 1.
    """
    n_pts = np.asarray(points_xyz).shape[0]
    if raster is None:
        return np.ones(n_pts)
    az, el = _hemisphere(n_zenith, n_azimuth)
    return beam_transmittance(raster, points_xyz, az, el).mean(axis=0)


def table_key(raster: CanopyRaster | None, points_xyz: np.ndarray, az_step_deg: float, el_step_deg: float) -> str:
    """Hash of what a shading table depends on: raster, points, resolution, algorithm version."""
    h = hashlib.sha256()
    h.update(raster.digest().encode() if raster is not None else b"open")
    h.update(np.ascontiguousarray(points_xyz, dtype=np.float64).tobytes())
    h.update(np.array([az_step_deg, el_step_deg, SHADING_ALGORITHM_VERSION], dtype=np.float64).tobytes())
    return h.hexdigest()[:32]


def sky_view_cached(raster: CanopyRaster | None, points_xyz: np.ndarray) -> SkyView:
    """:func:`sky_view`, read from the shading cache directory if an earlier run saved it
    (keyed like the shading table; written atomically; a damaged or unwritable cache only
    costs the computation, ~0.2 s for the default canopy)."""
    where = cache_dir()
    if raster is None or where is None:
        return sky_view(raster, points_xyz)
    path = where / f"skyview-{table_key(raster, points_xyz, 0.0, 0.0)}.npz"
    try:
        with np.load(path, allow_pickle=False) as z:
            view = SkyView(hemisphere_t=z["hemisphere_t"], horizon_t=z["horizon_t"])
        if view.hemisphere_t.shape[1] == view.horizon_t.shape[1] == np.asarray(points_xyz).shape[0]:
            return view
    except Exception:  # absent or damaged: compute it
        pass
    view = sky_view(raster, points_xyz)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".skyview-", suffix=".npz")
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, hemisphere_t=view.hemisphere_t, horizon_t=view.horizon_t)
        os.replace(tmp, path)
    except OSError:
        pass
    return view


@dataclass
class ShadingTable:
    """Leaf-on beam transmittance over (sun azimuth, sun elevation, wire position), filled lazily.

    Bins every ``az_step_deg`` and ``el_step_deg``; a lookup interpolates bilinearly
    between the four bins around the sun and computes only the bins not yet seen. With a
    ``cache_path`` the bins computed by earlier runs are read at the start and :meth:`save`
    writes back any new ones (atomically, merging with what another process saved).
    """

    raster: CanopyRaster | None
    points_xyz: np.ndarray
    az_step_deg: float = 2.0
    el_step_deg: float = 1.0
    cache_path: Path | None = None
    _table: np.ndarray = field(init=False, repr=False)
    _done: np.ndarray = field(init=False, repr=False)
    _dirty: bool = field(init=False, default=False, repr=False)

    def __post_init__(self) -> None:
        n_az = int(round(360.0 / self.az_step_deg))
        n_el = int(round(90.0 / self.el_step_deg)) + 1
        self._table = np.ones((n_az, n_el, self.points_xyz.shape[0]), dtype=np.float32)
        self._done = np.zeros((n_az, n_el), dtype=bool)
        if self.raster is None:
            self._done[:] = True
            self.cache_path = None
        self.bins_loaded = self._merge_cache()

    def key(self) -> str:
        return table_key(self.raster, self.points_xyz, self.az_step_deg, self.el_step_deg)

    @classmethod
    def cached(cls, raster: CanopyRaster | None, points_xyz: np.ndarray) -> "ShadingTable":
        """A table backed by the user cache directory (see module doc)."""
        where = cache_dir()
        if raster is None or where is None:
            return cls(raster, points_xyz)
        key = table_key(raster, points_xyz, 2.0, 1.0)
        return cls(raster, points_xyz, cache_path=where / f"shading-{key}.npz")

    def _merge_cache(self) -> int:
        if self.cache_path is None or not self.cache_path.is_file():
            return 0
        try:
            with np.load(self.cache_path, allow_pickle=False) as z:
                table, done = z["table"], z["done"]
        except Exception:  # a damaged cache file is only a lost speed-up
            return 0
        if table.shape != self._table.shape or done.shape != self._done.shape:
            return 0
        new = done & ~self._done
        self._table[new] = table[new]
        self._done |= new
        return int(new.sum())

    def save(self) -> bool:
        """Write the computed bins to the cache file if any are new; returns whether it wrote."""
        if self.cache_path is None or not self._dirty:
            return False
        try:
            self.cache_path.parent.mkdir(parents=True, exist_ok=True)
            self._merge_cache()  # keep what a concurrent run saved meanwhile
            fd, tmp = tempfile.mkstemp(dir=self.cache_path.parent, prefix=".shading-", suffix=".npz")
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, table=self._table, done=self._done)
            os.replace(tmp, self.cache_path)
        except OSError:  # a read-only or full cache is only a lost speed-up
            return False
        self._dirty = False
        return True

    @property
    def bins_computed(self) -> int:
        return int(self._done.sum())

    def _fill(self, ia: np.ndarray, ie: np.ndarray) -> None:
        need = ~self._done[ia, ie]
        if not need.any():
            return
        pairs = np.unique(np.stack([ia[need], ie[need]], axis=1), axis=0)
        az = pairs[:, 0] * self.az_step_deg
        el = pairs[:, 1] * self.el_step_deg
        self._table[pairs[:, 0], pairs[:, 1]] = beam_transmittance(self.raster, self.points_xyz, az, el)
        self._done[pairs[:, 0], pairs[:, 1]] = True
        self._dirty = True

    def lookup(self, azimuth_deg: np.ndarray, elevation_deg: np.ndarray, leaf_factor: float = 1.0) -> np.ndarray:
        """Transmittance (n_times, n_points), leaf-on to the power ``leaf_factor``; zero below the horizon."""
        az = np.mod(np.asarray(azimuth_deg, dtype=float), 360.0)
        el = np.asarray(elevation_deg, dtype=float)
        up = el > 0
        out = np.zeros((az.size, self.points_xyz.shape[0]))
        if not up.any():
            return out
        n_az, n_el = self._done.shape
        fa = az[up] / self.az_step_deg
        fe = np.clip(el[up], 0.0, 90.0) / self.el_step_deg
        a0 = np.floor(fa).astype(np.int64) % n_az
        a1 = (a0 + 1) % n_az
        e0 = np.minimum(np.floor(fe).astype(np.int64), n_el - 1)
        e1 = np.minimum(e0 + 1, n_el - 1)
        wa = (fa - np.floor(fa))[:, None]
        we = (fe - np.floor(fe))[:, None]
        for ia, ie in ((a0, e0), (a1, e0), (a0, e1), (a1, e1)):
            self._fill(ia, ie)
        tb = self._table
        # the bilinear sum (1-wa)(1-we) T00 + wa (1-we) T10 + (1-wa) we T01 + wa we T11, in that
        # order, accumulated in place (fresh (rows, points) temporaries cost more than the sums)
        acc = tb[a0, e0].astype(float)
        acc *= (1 - wa) * (1 - we)
        part = np.empty_like(acc)
        for ia, ie, c in ((a1, e0, wa * (1 - we)), (a0, e1, (1 - wa) * we), (a1, e1, wa * we)):
            part[...] = tb[ia, ie]
            part *= c
            acc += part
        if acc.shape[0] == az.size:
            out = acc
        else:
            out[up] = acc
        return _seasonal(out, leaf_factor)
