"""The tree canopy over the wire: a raster of crowns, beam transmittance and sky view.

Coordinates: x east, y north, z up, metres; the origin is the ground point under anchor A.
The wire runs from A along ``wire.azimuth_deg``; position ``s`` (metres along the wire) is
the point ``s * cos(slope)`` horizontally from A, at height ``h_a + s * sin(slope)``.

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

Sky view (diffuse)
    For an isotropic sky on a horizontal panel, the fraction of sky diffuse that arrives is
    SVF(s) = (1/pi) * integral over the hemisphere of T(s, dir) * cos(theta) dOmega,
    sampled with cosine-weighted stratified directions (equal weights).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .scenario import Canopy, Wire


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

    @property
    def max_top_m(self) -> float:
        return float(self.top_m.max()) if self.top_m.size else 0.0


def wire_slope_rad(wire: Wire) -> float:
    """Slope of a straight wire from its anchors: asin((h_b - h_a) / length)."""
    return float(np.arcsin((wire.height_b_m - wire.height_a_m) / wire.length_m))


def wire_points_xyz(wire: Wire, positions_m: np.ndarray) -> np.ndarray:
    """(n, 3) coordinates of the wire points at ``positions_m`` along the wire from A."""
    s = np.asarray(positions_m, dtype=float)
    slope = wire_slope_rad(wire)
    az = np.radians(wire.azimuth_deg)
    horiz = s * np.cos(slope)
    return np.stack([horiz * np.sin(az), horiz * np.cos(az), wire.height_a_m + s * np.sin(slope)], axis=-1)


def synthetic_canopy(params: Canopy, wire: Wire, rng: np.random.Generator) -> CanopyRaster:
    """A stand of ``n_trees`` ellipsoidal crowns around the wire, drawn from ``rng``.

    Trees stand uniformly in a band ``lateral_extent_m`` either side of the wire's line and
    from ``margin_m`` before A to ``margin_m`` past B; heights and crown radii are uniform
    in their ranges; the crown is an ellipsoid of horizontal radius r and vertical
    half-depth ``crown_depth_fraction * H / 2`` whose top is the tree top H.
    """
    n = params.n_trees
    length_h = wire.length_m * np.cos(wire_slope_rad(wire))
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

    top = np.zeros((ny, nx))
    base = np.full((ny, nx), np.inf)
    for k in range(n):  # a loop over trees, each step vectorised over the raster
        d2 = ((xs[None, :] - cx[k]) ** 2 + (ys[:, None] - cy[k]) ** 2) / radius[k] ** 2
        inside = d2 < 1.0
        h = half_depth[k] * np.sqrt(np.where(inside, 1.0 - d2, 0.0))
        top = np.where(inside, np.maximum(top, centre_z[k] + h), top)
        base = np.where(inside, np.minimum(base, centre_z[k] - h), base)
    base = np.where(np.isfinite(base), base, 0.0)
    return CanopyRaster(x0_m=float(x0), y0_m=float(y0), cell_size_m=c, top_m=top, base_m=base,
                        leaf_area_density_m2_m3=params.leaf_area_density_m2_m3,
                        extinction_coefficient=params.extinction_coefficient)


def _directions(azimuth_deg: np.ndarray, elevation_deg: np.ndarray) -> np.ndarray:
    az = np.radians(np.asarray(azimuth_deg, dtype=float))
    el = np.radians(np.asarray(elevation_deg, dtype=float))
    return np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], axis=-1)


def foliage_path_length_m(raster: CanopyRaster, points_xyz: np.ndarray, azimuth_deg: np.ndarray,
                          elevation_deg: np.ndarray) -> np.ndarray:
    """Path length [m] inside foliage of rays from each point toward each direction.

    Returns an array (n_directions, n_points). Rays march in steps of half a cell until they
    rise above the highest crown or leave the raster (beyond it: open sky).
    """
    pts = np.asarray(points_xyz, dtype=float)
    d = _directions(np.atleast_1d(azimuth_deg), np.atleast_1d(elevation_deg))  # (nd, 3)
    nd = d.shape[0]
    out = np.zeros((nd, pts.shape[0]))
    if raster.top_m.size == 0 or raster.max_top_m <= 0:
        return out
    ny, nx = raster.top_m.shape
    c = raster.cell_size_m
    dt = 0.5 * c
    extent = np.hypot(nx * c, ny * c)
    zmax = raster.max_top_m
    for i in range(nd):  # one direction at a time keeps memory at n_points x n_samples
        dz = d[i, 2]
        if dz <= 1e-9:
            t_max = extent
        else:
            t_max = min(extent, max(0.0, (zmax - pts[:, 2].min()) / dz))
        n = int(np.ceil(t_max / dt))
        if n == 0:
            continue
        t = (np.arange(n) + 0.5) * dt  # (ns,)
        x = pts[:, 0:1] + t[None, :] * d[i, 0]
        y = pts[:, 1:2] + t[None, :] * d[i, 1]
        z = pts[:, 2:3] + t[None, :] * dz
        col = np.floor((x - raster.x0_m) / c).astype(np.int64)
        row = np.floor((y - raster.y0_m) / c).astype(np.int64)
        valid = (col >= 0) & (col < nx) & (row >= 0) & (row < ny)
        colc = np.clip(col, 0, nx - 1)
        rowc = np.clip(row, 0, ny - 1)
        inside = valid & (z >= raster.base_m[rowc, colc]) & (z <= raster.top_m[rowc, colc])
        out[i] = inside.sum(axis=1) * dt
    return out


def beam_transmittance(raster: CanopyRaster | None, points_xyz: np.ndarray, azimuth_deg: np.ndarray,
                       elevation_deg: np.ndarray) -> np.ndarray:
    """Beer-Lambert beam transmittance T = exp(-G * LAD * L), shape (n_directions, n_points)."""
    az = np.atleast_1d(azimuth_deg)
    if raster is None:
        return np.ones((az.size, np.asarray(points_xyz).shape[0]))
    path = foliage_path_length_m(raster, points_xyz, az, elevation_deg)
    return np.exp(-raster.extinction_coefficient * raster.leaf_area_density_m2_m3 * path)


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
    i = np.arange(n_zenith)
    theta = np.arcsin(np.sqrt((i + 0.5) / n_zenith))
    el = 90.0 - np.degrees(theta)
    az = (np.arange(n_azimuth)[None, :] + 0.5 * (i[:, None] % 2)) * (360.0 / n_azimuth)
    el_all = np.repeat(el, n_azimuth)
    t = beam_transmittance(raster, points_xyz, az.ravel(), el_all)
    return t.mean(axis=0)


@dataclass
class ShadingTable:
    """Beam transmittance over (sun azimuth, sun elevation, wire position), filled lazily.

    Bins every ``az_step_deg`` and ``el_step_deg``; a lookup interpolates bilinearly
    between the four bins around the sun and computes only the bins not yet seen.
    """

    raster: CanopyRaster | None
    points_xyz: np.ndarray
    az_step_deg: float = 2.0
    el_step_deg: float = 1.0
    _table: np.ndarray = field(init=False, repr=False)
    _done: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n_az = int(round(360.0 / self.az_step_deg))
        n_el = int(round(90.0 / self.el_step_deg)) + 1
        self._table = np.ones((n_az, n_el, self.points_xyz.shape[0]), dtype=np.float32)
        self._done = np.zeros((n_az, n_el), dtype=bool)
        if self.raster is None:
            self._done[:] = True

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

    def lookup(self, azimuth_deg: np.ndarray, elevation_deg: np.ndarray) -> np.ndarray:
        """Transmittance (n_times, n_points); zero where the sun is below the horizon."""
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
        out[up] = ((1 - wa) * (1 - we) * tb[a0, e0] + wa * (1 - we) * tb[a1, e0]
                   + (1 - wa) * we * tb[a0, e1] + wa * we * tb[a1, e1])
        return out
