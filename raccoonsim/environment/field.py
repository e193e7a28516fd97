"""The power field: available panel MPP power on a time x wire-position grid, a day at a time.

    E_poa(t, s) = E_beam(t) T(sun(t), s)^f + E_iso(t) SVF_f(s) + E_circ(t) T(sun(t), s)^f
                  + E_hor(t) H_f(s) + E_ground(t, canopy)
    T_cell(t, s) = Faiman(E_poa, T_air(t), wind(t))
    pv_mpp_w(t, s) = PVWatts(E_poa, T_cell, P_stc, gamma)   or the CEC single-diode model

The sky (clear, clouds, file) comes from :mod:`raccoonsim.environment.weather`, the open-sky plane of
array from :mod:`raccoonsim.environment.solar`, the canopy factors from :mod:`raccoonsim.environment.canopy`: T the
leaf-on beam transmittance, SVF the sky view, H the horizon view, and f the day's leaf
factor (deciduous seasons; 1 for evergreens, taken at the day's middle). With
``canopy.transmittance_correction`` every T, SVF and H of a position is multiplied by its wire
segment's factor (clipped at 1; :mod:`raccoonsim.environment.transmittance_correction`). Perez's
circumsolar diffuse comes from around the sun and is shaded like the beam; the isotropic
model has none. Ground-reflected light is ``albedo (1 - cos tilt) / 2`` times the light
reaching the ground, approximated by the wire's mean beam transmittance and sky view (it is
zero on a horizontal panel). Values on the grid are evaluated at interval centres, so
``pv_mpp_w[k]`` stands for the mean over ``[t_k, t_k + step)``.

Scattering leaves, the cover and the spectrum (any leaf absorptivity or clumping index below 1,
or ``panel.iam_model`` other than none): per band b (PAR, NIR) with the panel's weight w_b
(:func:`raccoonsim.hardware.optics.band_weights`) and p_b = Omega sqrt(a_b)
(:mod:`raccoonsim.environment.leaf_optics`),

    E_eff = (E_beam + E_circ) IAM(aoi) T^Omega
            + sum_b w_b [ E_src (T^p_b - T^Omega) (1 + cos tilt) / 2 IAM_sky
                          + E_iso SVF_b IAM_sky + E_hor H_b IAM_hor + E_ground,b IAM_ground ]

with T^Omega the unscattered beam, E_src = DNI cos(zenith) + E_circ the beam that the leaves
scatter (its part T^p_b - T^Omega arrives as isotropic diffuse), SVF_b and H_b the sky and
horizon views through leaves of band b (the mean of T^p_b), and the IAMs of
:mod:`raccoonsim.hardware.optics`. Black leaves (a = 1, Omega = 1) without a cover model take
the expression above, the same numbers to the bit.

With ``panel.spectral_modifier: airmass`` the cells convert M(zenith) E_eff
(:func:`raccoonsim.hardware.panel.air_mass_modifier`); with ``panel.temperature_model:
noct_sam`` the cell temperature takes the light incident on the panel (the expression with every
IAM 1) and M E_eff (:func:`raccoonsim.hardware.panel.noct_sam_c`). A ``sam_desoto`` cover gives
the circumsolar light the sky's IAM, as SAM does. With neither option the panel is evaluated as
before, operation for operation.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import logging
import os
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import canopy as canopy_mod
from . import leaf_optics
from . import transmittance_correction as correction_mod
from ..cache import cache_dir, load_npz, package_version, prune, save_npz
from ..hardware import optics as optics_mod
from ..hardware import panel as panel_mod
from . import solar
from ..schema.scenario import Scenario

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DayField:
    """One day of the power field. ``t0_s`` is the day's start in seconds since the run's start."""

    day: int
    t0_s: float
    step_s: float
    times: pd.DatetimeIndex  # interval starts, tz-aware
    positions_m: np.ndarray  # (n_x,)
    pv_mpp_w: np.ndarray  # (n_t, n_x)
    sun_elevation_deg: np.ndarray  # (n_t,)

    @property
    def n_steps(self) -> int:
        return self.pv_mpp_w.shape[0]


def wire_positions_m(length_m: float, spacing_m: float) -> np.ndarray:
    """Positions from 0 to ``length_m`` inclusive, at most ``spacing_m`` apart, evenly spaced.

    n = ceil(length_m / spacing_m) + 1 points (a ratio within 1e-9 of an integer counts as it).

    Parameters
    ----------
    length_m : float
        The wire's length [m].
    spacing_m : float
        The largest spacing [m].

    Returns
    -------
    numpy.ndarray
        The positions [m], ascending.
    """
    n = int(np.ceil(length_m / spacing_m - 1e-9)) + 1
    return np.linspace(0.0, length_m, n)


def _rows(obj, sl: slice):
    """A dataclass of per-step arrays (``SunSky``, ``PlaneOfArray``) cut to the steps ``sl``."""
    return dataclasses.replace(obj, **{f.name: getattr(obj, f.name)[sl] for f in dataclasses.fields(obj)
                                       if getattr(obj, f.name) is not None})


class PowerField:
    """Builds the canopy once, then yields the field one day at a time.

    The sky and the open-sky plane of array are computed for several days at once (up to
    ``CHUNK_ROWS`` steps: pvlib's calls cost ~5 ms each whatever their length, a third of a
    day's field at one-minute steps), the canopy and the panel a day at a time.
    """

    CHUNK_ROWS = 16384

    def __init__(self, sc: Scenario, canopy_rng: np.random.Generator,
                 weather_seed: np.random.SeedSequence | None = None):
        self.sc = sc
        self.start = sc.start_timestamp()
        self.step_s = sc.simulation.step_s
        self.steps_per_day = int(round(86400.0 / self.step_s))
        self.positions_m = wire_positions_m(sc.wire.length_m, sc.simulation.position_step_m)
        self.points_xyz = canopy_mod.wire_points_xyz(sc.wire, self.positions_m)
        self.raster = _canopy(sc, canopy_rng)
        self.views = canopy_mod.sky_view_cached(self.raster, self.points_xyz)
        self.shading = canopy_mod.ShadingTable.cached(self.raster, self.points_xyz)
        self._weather_seed = weather_seed
        self._sky = None  # the sky model, made on first use (a run whose sky is all cached needs none)
        self.leaves = leaf_optics.LeafOptics.from_canopy(sc.canopy)
        p = sc.panel
        self._iam = None  # the beam's IAM function, made on first use (pvlib's; a cached sky needs none)
        self.iam_diffuse = optics_mod.diffuse_iam(p.iam_model, p.tilt_deg, p.iam_refractive_index,
                                                  p.iam_ar_refractive_index, p.iam_martin_ruiz_a_r, p.iam_diffuse)
        #: circumsolar light through the cover at the sky's IAM (SAM's cover) rather than the beam's
        self.circumsolar_diffuse = p.iam_model != "none" and optics_mod.circumsolar_as_diffuse(p.iam_model)
        #: the spectral modifier or the NOCT model: the panel's general path (:meth:`_panel_general_w`)
        self.general_panel = p.spectral_modifier != "none" or p.temperature_model != "faiman"
        self.band_weights = optics_mod.band_weights(p.spectral_response)
        #: black leaves and no cover model: the black-leaf expression (module doc)
        self.black = self.leaves.is_black and p.iam_model == "none"
        factors = sc.canopy.transmittance_correction
        #: the correction factor at each position (``canopy.transmittance_correction``), None without one
        self.correction: np.ndarray | None = None if factors is None else correction_mod.factors_at(
            np.asarray(factors, dtype=float), sc.canopy.transmittance_correction_segment_m, self.positions_m)
        self._chunk: dict[int, tuple] = {}  # day -> (sun, poa, beam IAM, starts, centres) of the chunk handed out

    @property
    def iam(self):
        """The cover's IAM as a function of the angle of incidence [deg], or None (``iam_model: none``)."""
        if self._iam is None and self.sc.panel.iam_model != "none":
            p = self.sc.panel
            self._iam = optics_mod.iam_function(p.iam_model, p.iam_refractive_index, p.iam_ar_refractive_index,
                                                p.iam_martin_ruiz_a_r)
        return self._iam

    def beam_iam(self, sun: solar.SunSky) -> np.ndarray:
        """The cover's IAM of the beam at each step of ``sun`` [-] (0 with the sun behind the panel)."""
        p = self.sc.panel
        aoi = np.asarray(solar_aoi_deg(p.tilt_deg, p.azimuth_deg, sun.zenith_deg, sun.azimuth_deg), dtype=float)
        return optics_mod.beam_iam(self.iam, aoi)

    @property
    def sky(self):
        """The scenario's :class:`raccoonsim.environment.weather.Sky` (made, and pvlib imported, on first use)."""
        if self._sky is None:
            from . import weather as weather_mod

            self._sky = weather_mod.Sky(self.sc, self._weather_seed)
        return self._sky

    def close(self) -> None:
        """Save newly computed shading bins to the cache."""
        self.shading.save()

    def with_correction(self, factors: np.ndarray | None) -> "PowerField":
        """The same stand and sky with another ``canopy.transmittance_correction`` (its segments'
        factors, the scenario's segment length; None: none), without building the canopy again."""
        return self._variant(correction=None if factors is None else correction_mod.factors_at(
            np.asarray(factors, dtype=float), self.sc.canopy.transmittance_correction_segment_m, self.positions_m))

    def _variant(self, **changes) -> "PowerField":
        """A shallow copy with ``changes`` to its attributes and no sky chunk handed out yet."""
        other = copy.copy(self)
        vars(other).update(changes, _chunk={})
        return other

    def with_sky(self, sc: Scenario) -> "PowerField":
        """The same stand under the sky of ``sc`` (its ``weather`` section; the same wire, canopy and
        grid), without building the canopy again."""
        from . import weather as weather_mod

        return self._variant(sc=sc, _sky=weather_mod.Sky(sc, self._weather_seed))

    def _corrected(self, t: np.ndarray, exponent: float = 1.0) -> np.ndarray:
        """A transmittance or view with the correction (module :mod:`.transmittance_correction`)."""
        return t if self.correction is None else correction_mod.corrected(t, self.correction, exponent)

    @property
    def total_steps(self) -> int:
        """Grid steps in the run: the duration rounded down to whole steps."""
        return int(np.floor(self.sc.simulation.duration_days * 86400.0 / self.step_s + 1e-9))

    @property
    def end_s(self) -> float:
        return self.total_steps * self.step_s

    def n_days(self) -> int:
        return -(-self.total_steps // self.steps_per_day)

    def _day_steps(self, day: int) -> tuple[int, int]:
        k0 = day * self.steps_per_day
        return k0, min(self.steps_per_day, self.total_steps - k0)

    def day(self, day: int) -> DayField:
        """The field for simulated day ``day`` (0-based), truncated at the run's end."""
        k0, n = self._day_steps(day)
        if day not in self._chunk:
            self._sky_chunk(day)
        sun, poa, iam_beam, starts, centres = self._chunk.pop(day)
        return self._field(sun, poa, centres, day, float(k0 * self.step_s), starts, iam_beam)

    def _sky_chunk(self, day: int) -> None:
        """Sky and open-sky plane of array for the days from ``day`` on, a chunk at a time."""
        n_days = max(1, self.CHUNK_ROWS // self.steps_per_day)
        days = range(day, min(day + n_days, self.n_days()))
        k0, _ = self._day_steps(day)
        k_end = sum(self._day_steps(d)[1] for d in days) + k0
        centres = pd.DatetimeIndex(self.start + pd.to_timedelta((np.arange(k0, k_end) + 0.5) * self.step_s, unit="s"))
        splits = [self._day_steps(d)[0] - k0 for d in days]
        sun, poa, iam_beam = self._cached_sky(day, centres, splits)
        # the days' interval starts and centres as index slices of the chunk's (the same
        # values as built per day; pandas costs ~0.4 ms a call whatever the length)
        starts = pd.DatetimeIndex(self.start + pd.to_timedelta(np.arange(k0, k_end) * self.step_s, unit="s"))
        mids = pd.DatetimeIndex(starts + pd.Timedelta(seconds=self.step_s / 2.0))
        self._chunk = {}
        for d, a in zip(days, splits):
            sl = slice(a, a + self._day_steps(d)[1])
            self._chunk[d] = (_rows(sun, sl), _rows(poa, sl), None if iam_beam is None else iam_beam[sl],
                              starts[sl], mids[sl])

    def _cached_sky(self, day: int, centres: pd.DatetimeIndex, splits: list[int]
                    ) -> tuple[solar.SunSky, solar.PlaneOfArray, np.ndarray | None]:
        """The sun, the open-sky plane of array and the beam's IAM (None for black leaves without a
        cover model, which do not use it) of the chunk at ``centres`` from simulated day ``day``:
        read from the sky cache (:func:`sky_cache_key`), or computed (pvlib) and cached."""
        path = self._sky_cache_path(day, len(centres))
        names = SKY_ARRAYS if self.black else SKY_ARRAYS + ("beam_iam",)
        found = load_npz(path, names) if path is not None else None
        if found is not None:
            log.info("sky: cache hit (%s)", path)
            _touch(path)
            sun = solar.SunSky(times=centres, **{f: found[f] for f in SUN_FIELDS if f != "times"})
            poa = solar.PlaneOfArray(**{f: found[f] for f in POA_FIELDS})
            return sun, poa, None if self.black else found["beam_iam"]
        sun = self.sky.day(centres, self.step_s, splits)
        poa = self._poa(sun)
        iam_beam = None if self.black else self.beam_iam(sun)
        arrays = {**{f: getattr(sun, f) for f in SUN_FIELDS if f != "times"},
                  **{f: getattr(poa, f) for f in POA_FIELDS}}
        if iam_beam is not None:
            arrays["beam_iam"] = iam_beam
        if path is not None and all(isinstance(a, np.ndarray) for a in arrays.values()):
            log.info("sky: computed, then cached in %s", path)
            if save_npz(path, **arrays):
                prune("sky", SKY_CACHE_BYTES, keep=path)
        return sun, poa, iam_beam

    def _sky_cache_path(self, day: int, n: int) -> Path | None:
        """The sky cache's file for the chunk of ``n`` steps from ``day`` on, or None (cache off, or
        a weather file that cannot be read: computed, and the error raised, as without a cache)."""
        where = cache_dir()
        if where is None:
            return None
        key = sky_cache_key(self.sc, self._weather_seed, day, n, self.black)
        if key is None:
            return None
        digest = hashlib.sha256(json.dumps(key).encode()).hexdigest()[:32]
        return where / f"sky-{digest}.npz"

    def _poa(self, sun: solar.SunSky) -> solar.PlaneOfArray:
        sc = self.sc
        return solar.plane_of_array(sun, sc.panel.tilt_deg, sc.panel.azimuth_deg, sc.weather.albedo,
                                    model=sc.weather.transposition)

    def leaf_factor(self, times: pd.DatetimeIndex) -> float:
        """The canopy's leaf factor at the middle of ``times`` (local day of year)."""
        mid = times[len(times) // 2]
        return canopy_mod.leaf_factor(mid.tz_convert(self.sc.site.timezone).dayofyear, self.sc.canopy)

    def field_at(self, centres: pd.DatetimeIndex, day: int = 0, t0_s: float = 0.0,
                 starts: pd.DatetimeIndex | None = None) -> DayField:
        """The field at any step centres (one day's worth: one leaf factor)."""
        sun = self.sky.day(centres, self.step_s)
        return self._field(sun, self._poa(sun), centres, day, t0_s, starts, None if self.black else self.beam_iam(sun))

    #: rows of the canopy and panel models evaluated together (bounds the temporaries: at
    #: one-second steps a day is 86,400 rows x the wire's positions)
    BLOCK_ROWS = 8192

    def _field(self, sun: solar.SunSky, poa: solar.PlaneOfArray, centres: pd.DatetimeIndex, day: int,
               t0_s: float, starts: pd.DatetimeIndex | None, iam_beam: np.ndarray | None) -> DayField:
        sc = self.sc
        f = self.leaf_factor(centres)
        svf = self._corrected(self.views.fraction(f))
        hor = self._corrected(self.views.horizon(f))
        ground = sc.panel.tilt_deg > 0 and sc.weather.albedo > 0
        n_t, n_x = len(centres), self.positions_m.size
        # rows with no light at all (night): the panel model at zero irradiance, computed once
        lit_w = poa.beam_w_m2 + poa.circumsolar_w_m2 + poa.isotropic_w_m2 + poa.horizon_w_m2
        if ground:
            lit_w = lit_w + poa.ground_diffuse_w_m2
        lit = np.flatnonzero(lit_w > 0)
        pv = np.empty((n_t, n_x))
        dark = np.flatnonzero(~(lit_w > 0))
        pvwatts = sc.panel.model != "cec"
        low_light = pvwatts and sc.panel.low_light == "single_diode"
        if dark.size:  # the same for every position: computed on one column, then spread
            zero = np.zeros((dark.size, 1))
            if pvwatts:  # the in-place PVWatts of the lit rows: pvlib's operations, the same numbers
                pv[dark] = self._panel_w(zero, sun, dark, np.empty_like(zero), pvwatts, low_light)
            else:
                pv[dark] = panel_mod.pv_power_w(sc.panel, zero, panel_mod.cell_temperature_c(
                    zero, sun.air_temperature_c[dark, None], sun.wind_speed_m_s[dark, None]))
        if not self.black:
            bands = self._bands(f)
        for b in range(0, lit.size, self.BLOCK_ROWS):
            rows = lit[b:b + self.BLOCK_ROWS]
            t_beam = self.shading.lookup(sun.azimuth_deg[rows], sun.elevation_deg[rows], f)  # (rows, n_x)
            t_beam = self._corrected(t_beam)
            if not self.black:
                e_poa = self._scattering_poa(sun, poa, rows, t_beam, iam_beam, bands, ground)
                if self.general_panel:
                    incident = (self._scattering_poa(sun, poa, rows, t_beam, iam_beam, bands, ground, cover=False)
                                if sc.panel.temperature_model == "noct_sam" else e_poa)
                    pv[rows] = self._panel_general_w(e_poa, incident, sun, rows)
                    continue
                tmp = np.empty_like(e_poa)
                pv[rows] = self._panel_w(e_poa, sun, rows, tmp, pvwatts, low_light)
                continue
            # (beam + circ) T + iso SVF + hor H, summed in that order; in place (the block's
            # temporaries are large: fresh ones cost more in page faults than in arithmetic)
            e_poa = np.multiply((poa.beam_w_m2[rows] + poa.circumsolar_w_m2[rows])[:, None], t_beam)
            tmp = np.multiply(poa.isotropic_w_m2[rows, None], svf[None, :])
            e_poa += tmp
            e_poa += np.multiply(poa.horizon_w_m2[rows, None], hor[None, :], out=tmp)
            if ground:
                # ground-reflected: the open-sky value scaled by the light that reaches the ground
                beam_h = sun.dni_w_m2[rows] * np.maximum(np.cos(np.radians(sun.zenith_deg[rows])), 0.0)
                ground_light = beam_h * t_beam.mean(axis=1) + sun.dhi_w_m2[rows] * svf.mean()
                ghi = sun.ghi_w_m2[rows]
                with np.errstate(divide="ignore", invalid="ignore"):
                    scale = np.where(ghi > 0, ground_light / ghi, 0.0)
                e_poa += (poa.ground_diffuse_w_m2[rows] * scale)[:, None]
            if self.general_panel:
                pv[rows] = self._panel_general_w(e_poa, e_poa, sun, rows)
                continue
            pv[rows] = self._panel_w(e_poa, sun, rows, tmp, pvwatts, low_light)
        return DayField(day=day, t0_s=t0_s, step_s=self.step_s,
                        times=starts if starts is not None else centres,
                        positions_m=self.positions_m, pv_mpp_w=pv, sun_elevation_deg=sun.elevation_deg)


    def _panel_w(self, e_poa: np.ndarray, sun: solar.SunSky, rows: np.ndarray, tmp: np.ndarray, pvwatts: bool,
                 low_light: bool) -> np.ndarray:
        """The panel's MPP power [W] at irradiance ``e_poa`` [W/m2] (overwritten), ``tmp`` a scratch array."""
        sc = self.sc
        np.maximum(e_poa, 0.0, out=e_poa)
        if pvwatts:  # panel_mod.cell_temperature_c and solar.pv_dc_power_w in place, the same operations
            factor = panel_mod.low_light_factor(e_poa, sc.panel.cec_module) if low_light else None
            t_cell = panel_mod.faiman_c(e_poa, sun.air_temperature_c[rows, None], sun.wind_speed_m_s[rows, None],
                                        out=tmp)
            out = panel_mod.pvwatts_w(e_poa, t_cell, sc.panel.peak_power_w, sc.panel.gamma_per_c, out=e_poa)
            if factor is not None:
                out *= factor
            return out
        t_cell = panel_mod.cell_temperature_c(e_poa, sun.air_temperature_c[rows, None],
                                              sun.wind_speed_m_s[rows, None])
        return panel_mod.pv_power_w(sc.panel, e_poa, t_cell)

    def _panel_general_w(self, covered: np.ndarray, incident: np.ndarray, sun: solar.SunSky,
                         rows: np.ndarray) -> np.ndarray:
        """The panel's MPP power [W] with a spectral modifier or the NOCT cell temperature.

        ``covered``: the light through the cover [W/m2], ``incident``: the light on the panel
        (the same without a cover model); the cells convert ``covered`` times the spectral
        modifier M(zenith) (:func:`raccoonsim.hardware.panel.spectral_factor`), at the cell
        temperature of ``panel.temperature_model``
        (:func:`raccoonsim.hardware.panel.cell_temperature_for`).
        """
        sc = self.sc
        covered = np.maximum(covered, 0.0)
        incident = np.maximum(incident, 0.0)
        m = panel_mod.spectral_factor(sc.panel, sun.zenith_deg[rows], sc.site.altitude_m)
        converted = covered if m is None else covered * m[:, None]
        t_cell = panel_mod.cell_temperature_for(sc.panel, incident, covered, converted,
                                                sun.air_temperature_c[rows, None], sun.wind_speed_m_s[rows, None])
        return panel_mod.pv_power_w(sc.panel, converted, t_cell)

    def _direct_w(self, poa: solar.PlaneOfArray, rows, iam_beam: np.ndarray, cover: bool = True) -> np.ndarray:
        """Beam and circumsolar light on the panel through the cover [W/m2], before the canopy;
        ``iam_beam`` the beam's IAM at every step (:meth:`beam_iam`)."""
        if not cover:
            return poa.beam_w_m2[rows] + poa.circumsolar_w_m2[rows]
        if self.circumsolar_diffuse:
            return poa.beam_w_m2[rows] * iam_beam[rows] + poa.circumsolar_w_m2[rows] * self.iam_diffuse[0]
        return (poa.beam_w_m2[rows] + poa.circumsolar_w_m2[rows]) * iam_beam[rows]

    def light(self, day: int, weights: tuple[float, ...] | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The light reaching the panel's cells on simulated day ``day``, for the light statistics.

        Parameters
        ----------
        day : int
            The simulated day, 0-based.
        weights : tuple of float, optional
            The bands' weights (default the panel's; ``(1, 0)``: PAR alone).

        Returns
        -------
        total, direct, open_sky, beam_t : numpy.ndarray
            E_eff under the canopy, its unscattered-beam part (sunflecks), both (n_t, n_x), the
            open-sky E_eff (n_t,) [W/m2], by the module doc's expression (also for black
            leaves), and the unscattered beam's transmittance T^Omega (n_t, n_x) [-].
        """
        k0, n = self._day_steps(day)
        centres = pd.DatetimeIndex(self.start + pd.to_timedelta((np.arange(k0, k0 + n) + 0.5) * self.step_s,
                                                                unit="s"))
        sun = self.sky.day(centres, self.step_s)
        poa = self._poa(sun)
        f = self.leaf_factor(centres)
        rows = np.arange(n)
        iam_beam = self.beam_iam(sun)
        saved = self.band_weights
        try:
            if weights is not None:
                self.band_weights = tuple(weights)
            ground = self.sc.panel.tilt_deg > 0 and self.sc.weather.albedo > 0
            t_black = self._corrected(self.shading.lookup(sun.azimuth_deg, sun.elevation_deg, f))
            total = self._scattering_poa(sun, poa, rows, t_black, iam_beam, self._bands(f), ground)
            beam = self._direct_w(poa, rows, iam_beam)
            beam_t = leaf_optics.power_transmittance(t_black, self.leaves.direct_exponent)
            direct = beam[:, None] * beam_t
            ones = np.ones((n, 1))
            view = np.ones(1)
            open_sky = self._scattering_poa(sun, poa, rows, ones, iam_beam,
                                            [(w, p, view, view) for w, p, _, _ in self._bands(f)], ground)[:, 0]
        finally:
            self.band_weights = saved
        return np.maximum(total, 0.0), direct, np.maximum(open_sky, 0.0), beam_t

    def _bands(self, f: float) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
        """Per band: (weight, exponent p_b, sky view SVF_b, horizon view H_b) with leaf factor ``f``."""
        out = []
        for w, p in zip(self.band_weights, self.leaves.exponents):
            out.append((w, p, self._corrected(self.views.fraction(f * p), p),
                        self._corrected(self.views.horizon(f * p), p)))
        return out

    def _scattering_poa(self, sun: solar.SunSky, poa: solar.PlaneOfArray, rows: np.ndarray, t_black: np.ndarray,
                        iam_beam: np.ndarray, bands, ground: bool, cover: bool = True) -> np.ndarray:
        """E_eff [W/m2] on the rows ``rows`` (the module doc's expression), (rows, n_x); ``iam_beam``
        the beam's IAM at every step of ``sun`` (:meth:`beam_iam`); with ``cover`` False every IAM is 1
        (the light incident on the panel)."""
        sc = self.sc
        iam_sky, iam_hor, iam_gnd = self.iam_diffuse if cover else (1.0, 1.0, 1.0)
        t_dir = leaf_optics.power_transmittance(t_black, self.leaves.direct_exponent)
        beam = self._direct_w(poa, rows, iam_beam, cover)
        e = beam[:, None] * t_dir
        cos_z = np.maximum(np.cos(np.radians(sun.zenith_deg[rows])), 0.0)
        beam_h = sun.dni_w_m2[rows] * cos_z
        source = (beam_h + poa.circumsolar_w_m2[rows]) * (0.5 * (1.0 + np.cos(np.radians(sc.panel.tilt_deg)))) * iam_sky
        ghi = sun.ghi_w_m2[rows]
        for w, p, svf, hor in bands:
            t_band = leaf_optics.power_transmittance(t_black, p)
            part = source[:, None] * (t_band - t_dir)
            part += (poa.isotropic_w_m2[rows] * iam_sky)[:, None] * svf[None, :]
            part += (poa.horizon_w_m2[rows] * iam_hor)[:, None] * hor[None, :]
            if ground:
                ground_light = beam_h * t_band.mean(axis=1) + sun.dhi_w_m2[rows] * svf.mean()
                with np.errstate(divide="ignore", invalid="ignore"):
                    scale = np.where(ghi > 0, ground_light / ghi, 0.0)
                part += (poa.ground_diffuse_w_m2[rows] * scale * iam_gnd)[:, None]
            part *= w
            e += part
        return e


#: synthetic stands already drawn in this process: (canopy section, wire section, the generator's
#: state before) -> (the raster, the generator's state after); a run's warm-up and a sweep over the
#: weather draw the same stand again (~0.8 s each for the default's 120 crowns)
_STANDS: dict[tuple[str, str, str], tuple[object, dict]] = {}


def _canopy(sc: Scenario, rng: np.random.Generator):
    """:func:`raccoonsim.environment.canopy.canopy_for_scenario`, a synthetic stand memoised by every
    input it reads (the sections and the generator's state): the same raster object, and the
    generator left in the state the drawing leaves it in."""
    if sc.canopy.source != "synthetic":
        return canopy_mod.canopy_for_scenario(sc.canopy, sc.wire, rng)
    import json

    key = (sc.canopy.model_dump_json(), sc.wire.model_dump_json(),
           json.dumps(rng.bit_generator.state, sort_keys=True, default=str))
    hit = _STANDS.get(key)
    if hit is not None:
        rng.bit_generator.state = hit[1]
        return hit[0]
    raster = canopy_mod.canopy_for_scenario(sc.canopy, sc.wire, rng)
    if len(_STANDS) >= 4:
        _STANDS.pop(next(iter(_STANDS)))
    _STANDS[key] = (raster, rng.bit_generator.state)
    return raster


def solar_aoi_deg(tilt_deg: float, surface_azimuth_deg: float, zenith_deg: np.ndarray,
                  azimuth_deg: np.ndarray) -> np.ndarray:
    """The sun's angle of incidence on the panel [deg]: ``pvlib.irradiance.aoi`` (90 where undefined)."""
    import pvlib

    return np.nan_to_num(np.asarray(pvlib.irradiance.aoi(tilt_deg, surface_azimuth_deg, zenith_deg, azimuth_deg),
                                    dtype=float), nan=90.0)


# ---- the sky's cache ---------------------------------------------------------------------------
#: the fields of a chunk's sun (``times`` aside: the chunk's own stamps) and plane of array kept in
#: the sky cache
SUN_FIELDS = tuple(f.name for f in dataclasses.fields(solar.SunSky))
POA_FIELDS = tuple(f.name for f in dataclasses.fields(solar.PlaneOfArray))
SKY_ARRAYS = tuple(f"{f}" for f in SUN_FIELDS if f != "times") + POA_FIELDS

#: [bytes] the sky cache's files are pruned, least recently used first, beyond this total (a
#: year at one-minute steps is ~63 MB)
SKY_CACHE_BYTES = 512 * 2**20

#: the modules whose code makes the sky (in this folder): a digest of their source is part of
#: the sky cache's key, so a change to any of them computes the sky again
SKY_MODULES = ("field", "solar", "weather", "clear_sky", "cloud_processes", "cloud_calibration", "faults",
               "weather_files", "weather_records", "weather_resample", "weather_sources")

_source_digest: str | None = None


def sky_source_digest() -> str:
    """CRC-32 of the source of :data:`SKY_MODULES` (a part of the sky cache's key), as hex."""
    global _source_digest
    if _source_digest is None:
        crc = 0
        here = Path(__file__).resolve().parent
        for name in SKY_MODULES:
            crc = zlib.crc32((here / f"{name}.py").read_bytes(), crc)
        _source_digest = f"{crc:08x}"
    return _source_digest


def sky_cache_key(sc: Scenario, weather_seed: np.random.SeedSequence | None, day: int, n: int,
                  black: bool) -> list | None:
    """Every input of a chunk of the sky (the sun, the open-sky irradiance and plane of array of the
    ``n`` steps from simulated day ``day``, and the beam's IAM unless ``black``), as JSON-ready
    values; None where one cannot be told (a weather file that cannot be read).

    The sections the sky reads (site, simulation, weather, faults; the panel's orientation and cover),
    the scenario's seed and the weather's seed sequence, the weather files' size and modification
    time, the versions of pvlib, numpy and pandas and a digest of the code that computes it."""
    files = []
    if sc.weather.model == "file":
        from .weather_files import weather_paths

        for p in weather_paths(sc):
            try:
                st = os.stat(p)
            except OSError:
                return None
            files.append([str(p), st.st_size, st.st_mtime_ns])
    seed = None
    if weather_seed is not None:
        entropy = weather_seed.entropy
        seed = [list(entropy) if isinstance(entropy, (list, tuple)) else entropy, list(weather_seed.spawn_key),
                weather_seed.pool_size, weather_seed.n_children_spawned]
    dump = sc.model_dump(mode="json", include={"site", "simulation", "weather", "faults"})
    panel = sc.panel.model_dump(mode="json", include={"tilt_deg", "azimuth_deg", "iam_model", "iam_refractive_index",
                                                      "iam_ar_refractive_index", "iam_martin_ruiz_a_r"})
    return ["sky", day, n, PowerField.CHUNK_ROWS, sc.seed, seed, dump, panel, black, files, package_version("pvlib"), package_version("numpy"), package_version("pandas"),
            sky_source_digest()]


def _touch(path: Path) -> None:
    """Mark a cache file used (its modification time: :func:`raccoonsim.cache.prune` keeps the newest)."""
    try:
        os.utime(path)
    except OSError:
        pass


#: the run's random components, in the order their seeds are spawned from the scenario's
#: seed: a component added at the end never changes the others' draws
COMPONENTS = ("canopy", "weather", "sensors", "policy")


def component_seeds(seed: int, weather_seed: int | None = None) -> dict[str, np.random.SeedSequence]:
    """One independent seed per random component of a run, spawned from the scenario's seed.

    ``numpy.random.SeedSequence(seed).spawn(n)`` gives the children in :data:`COMPONENTS`'
    order (NumPy's recommended way to seed parallel streams: the children's states are
    statistically independent).

    Parameters
    ----------
    seed : int
        The scenario's ``seed``.
    weather_seed : int, optional
        The scenario's ``weather.seed``: when given, the weather's seed is
        ``SeedSequence(weather_seed)`` and the other components keep theirs, so one stand (and one
        sensor noise) sees many weather realisations.

    Returns
    -------
    dict
        Component name -> its :class:`numpy.random.SeedSequence`.
    """
    seeds = dict(zip(COMPONENTS, np.random.SeedSequence(seed).spawn(len(COMPONENTS))))
    if weather_seed is not None:
        seeds["weather"] = np.random.SeedSequence(weather_seed)
    return seeds


def power_field(scenario: Scenario, seeds: dict[str, np.random.SeedSequence] | None = None) -> PowerField:
    """The scenario's power field, with the canopy's and the weather's seeds a run uses.

    The stand is drawn with ``numpy.random.default_rng(seeds["canopy"])`` and the clouds
    from ``seeds["weather"]``, so the field is the one the engine simulates: the same stand,
    clouds and values, to the bit. Call :meth:`PowerField.close` when done (it saves the
    shading bins computed).

    Parameters
    ----------
    scenario : raccoonsim.schema.scenario.Scenario
        The validated scenario.
    seeds : dict, optional
        The run's :func:`component_seeds` (default: spawned from ``scenario.seed``).

    Returns
    -------
    PowerField
    """
    seeds = component_seeds(scenario.seed, scenario.weather.seed) if seeds is None else seeds
    return PowerField(scenario, np.random.default_rng(seeds["canopy"]), seeds["weather"])


def field_of_day(scenario: Scenario, day: int = 0) -> DayField:
    """One simulated day of the scenario's power field (:func:`power_field`), its shading saved.

    Parameters
    ----------
    scenario : raccoonsim.schema.scenario.Scenario
        The validated scenario.
    day : int
        The simulated day, 0-based from the run's start.

    Returns
    -------
    DayField
        Available panel MPP power [W] on the day's time x wire-position grid.
    """
    pf = power_field(scenario)
    try:
        return pf.day(day)
    finally:
        pf.close()
