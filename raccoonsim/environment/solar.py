"""Sun geometry and plane-of-array irradiance, from pvlib (the panel's power: :mod:`raccoonsim.hardware.panel`).

pvlib's names (``ghi``, ``dni``, ``dhi``, ``apparent_elevation``) stay inside this module and
:mod:`raccoonsim.environment.weather` (which makes the sky: clear, cloudy or from a file); what leaves
them carries our unit suffixes.

Sources
-------
- Solar position: Reda & Andreas (2004), *Solar position algorithm for solar radiation
  applications*, Solar Energy 76(5), doi:10.1016/j.solener.2003.12.003 (pvlib ``nrel_numpy``).
- Clear sky: Ineichen & Perez (2002), Solar Energy 73(3), doi:10.1016/S0038-092X(02)00045-2.
- Plane of array: isotropic sky (Liu & Jordan 1963) or Perez et al. (1990), Solar Energy
  44(5), doi:10.1016/0038-092X(90)90055-H, via ``pvlib.irradiance``. Perez's sky diffuse
  splits into an isotropic part, a circumsolar part (light from around the sun's disc) and a
  horizon band; :mod:`raccoonsim.environment.field` shades each through the canopy as it should.
- Cell temperature: Faiman (2008), doi:10.1002/pip.813, via ``pvlib.temperature.faiman``.
- DC power: PVWatts (Dobos 2014, NREL/TP-6A20-62641) via ``pvlib.pvsystem.pvwatts_dc``, or
  the CEC single-diode model (De Soto et al. 2006, Solar Energy 80(1),
  doi:10.1016/j.solener.2005.06.010) via ``pvlib.pvsystem.calcparams_cec`` and
  ``pvlib.pvsystem.max_power_point``, scaled so that the STC power is the panel's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd


# ---- solar position at many timestamps ---------------------------------------------------------
#: [s] knot spacing of :func:`solar_position`'s interpolation (aligned to the Unix epoch)
SUN_KNOT_S = 900.0


def solar_position(times: pd.DatetimeIndex, latitude_deg: float, longitude_deg: float, altitude_m: float,
                   temperature_c: float = 12.0, knot_s: float = SUN_KNOT_S) -> pd.DataFrame:
    """pvlib's NREL SPA (``spa_python``, numpy), evaluated on knots ``knot_s`` apart and
    interpolated to ``times``: the same columns as ``pvlib.solarposition.get_solarposition``
    (``apparent_zenith``, ``zenith``, ``apparent_elevation``, ``elevation``, ``azimuth``).

    SPA costs ~5 us per timestamp, mostly the heliocentric and nutation series, which vary
    over days; the sun's direction varies smoothly over hours. So the *unrefracted*
    topocentric direction is taken as a unit vector (east, north, up) at the knots and
    interpolated with the 4-point (cubic) Lagrange formula, renormalised, and the refraction
    is then applied per timestamp with SPA's own formula
    (``pvlib.spa.atmospheric_refraction_correction``, which has a kink near the horizon that
    must not be interpolated across). For a direction that turns at most at the Earth's rate
    (omega = 7.3e-5 rad/s), the cubic's error is of order (omega h)^4 * 3/128: ~2e-7 deg for
    15-minute knots. ``tests/test_solar.py`` checks <= 0.001 deg against SPA at three
    latitudes; ``benchmarks/bench_run.py`` reports the maximum over a year. pvlib has no such
    interpolating mode (its ``nrel_numba`` needs numba; ``ephemeris`` is ~0.01 deg off),
    hence this function. Fewer than 64 timestamps: SPA directly.
    """
    import pvlib  # here, not at the top: a run whose sky is cached never imports it (~1.5 s)

    times = pd.DatetimeIndex(times)
    pressure = pvlib.atmosphere.alt2pres(altitude_m)
    if len(times) < 64:
        sp = pvlib.solarposition.spa_python(times, latitude_deg, longitude_deg, altitude_m, pressure=pressure,
                                            temperature=temperature_c)
        return sp[["apparent_zenith", "zenith", "apparent_elevation", "elevation", "azimuth"]]
    t = times.as_unit("ns").asi8.astype(np.float64) / 1e9 if times.tz is not None else \
        times.tz_localize("UTC").as_unit("ns").asi8.astype(np.float64) / 1e9
    i0 = int(np.floor(t.min() / knot_s)) - 1
    i1 = int(np.floor(t.max() / knot_s)) + 3
    knots_s = np.arange(i0, i1 + 1) * knot_s
    knots = pd.DatetimeIndex(pd.to_datetime(knots_s, unit="s", utc=True))
    sp = pvlib.solarposition.spa_python(knots, latitude_deg, longitude_deg, altitude_m, pressure=pressure,
                                        temperature=temperature_c)
    el = np.radians(sp["elevation"].to_numpy(dtype=float))
    az = np.radians(sp["azimuth"].to_numpy(dtype=float))
    vec = np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])  # (3, n_knots)
    u = t / knot_s - i0
    k = np.floor(u).astype(np.int64)
    f = u - k  # in [0, 1): between knots k and k + 1 (k >= 1 and k + 2 < n_knots by construction)
    w_m1 = -f * (f - 1.0) * (f - 2.0) / 6.0
    w_0 = (f + 1.0) * (f - 1.0) * (f - 2.0) / 2.0
    w_1 = -(f + 1.0) * f * (f - 2.0) / 2.0
    w_2 = (f + 1.0) * f * (f - 1.0) / 6.0
    v = vec[:, k - 1] * w_m1 + vec[:, k] * w_0 + vec[:, k + 1] * w_1 + vec[:, k + 2] * w_2
    v /= np.sqrt((v * v).sum(axis=0))
    elevation = np.degrees(np.arcsin(np.clip(v[2], -1.0, 1.0)))
    azimuth = np.degrees(np.arctan2(v[0], v[1])) % 360.0
    refraction = pvlib.spa.atmospheric_refraction_correction(pressure / 100.0, temperature_c, elevation, 0.5667)
    apparent = elevation + refraction
    return pd.DataFrame({"apparent_zenith": 90.0 - apparent, "zenith": 90.0 - elevation,
                         "apparent_elevation": apparent, "elevation": elevation, "azimuth": azimuth},
                        index=times)


@dataclass(frozen=True)
class SunSky:
    """Sun geometry, open-sky irradiance on a horizontal plane and the air, per time step."""

    times: pd.DatetimeIndex
    azimuth_deg: np.ndarray  # compass, 0 north, 90 east
    elevation_deg: np.ndarray  # apparent (refracted) elevation
    zenith_deg: np.ndarray  # apparent zenith
    ghi_w_m2: np.ndarray
    dni_w_m2: np.ndarray
    dhi_w_m2: np.ndarray
    dni_extra_w_m2: np.ndarray | None = None  # for Perez
    air_temperature_c: np.ndarray | None = None
    wind_speed_m_s: np.ndarray | None = None


@dataclass(frozen=True)
class PlaneOfArray:
    """Irradiance components on the panel's plane, open sky (before any canopy).

    ``sky_diffuse_w_m2`` is the sum of ``isotropic_w_m2``, ``circumsolar_w_m2`` and
    ``horizon_w_m2`` (the last two are zero for the isotropic model).
    """

    beam_w_m2: np.ndarray
    sky_diffuse_w_m2: np.ndarray
    ground_diffuse_w_m2: np.ndarray
    isotropic_w_m2: np.ndarray
    circumsolar_w_m2: np.ndarray
    horizon_w_m2: np.ndarray


def plane_of_array(sun: SunSky, tilt_deg: float, surface_azimuth_deg: float, albedo: float,
                   model: str = "isotropic") -> PlaneOfArray:
    """Beam, sky-diffuse (with its parts) and ground-reflected irradiance on the panel.

    ``pvlib.irradiance.get_total_irradiance`` (beam and ground: E_b cos(AOI) and
    GHI albedo (1 - cos tilt) / 2), the sky's diffuse isotropic (Liu & Jordan 1963) or split
    by ``pvlib.irradiance.perez`` (Perez et al. 1990) into its isotropic, circumsolar and
    horizon parts. The beam is zero with the sun down; NaNs (the sun below the horizon) are 0.

    Parameters
    ----------
    sun : SunSky
        The sun and the open-sky irradiance per step.
    tilt_deg : float
        The panel's tilt from horizontal [deg].
    surface_azimuth_deg : float
        The direction the panel faces [deg, compass].
    albedo : float
        The ground's reflectance [-].
    model : str
        ``"isotropic"`` or ``"perez"``.

    Returns
    -------
    PlaneOfArray
        The components [W/m2].
    """
    import pvlib

    kw = dict(surface_tilt=tilt_deg, surface_azimuth=surface_azimuth_deg, solar_zenith=sun.zenith_deg,
              solar_azimuth=sun.azimuth_deg)
    poa = pvlib.irradiance.get_total_irradiance(dni=sun.dni_w_m2, ghi=sun.ghi_w_m2, dhi=sun.dhi_w_m2,
                                                albedo=albedo, model="isotropic", **kw)
    beam = np.nan_to_num(np.asarray(poa["poa_direct"], dtype=float), nan=0.0)
    ground = np.maximum(np.nan_to_num(np.asarray(poa["poa_ground_diffuse"], dtype=float), nan=0.0), 0.0)
    beam = np.where(sun.elevation_deg > 0, np.maximum(beam, 0.0), 0.0)
    zeros = np.zeros_like(beam)
    if model == "perez":
        if sun.dni_extra_w_m2 is None:
            raise ValueError("the Perez model needs the extraterrestrial DNI")
        airmass = pvlib.atmosphere.get_relative_airmass(sun.zenith_deg)
        parts = pvlib.irradiance.perez(tilt_deg, surface_azimuth_deg, sun.dhi_w_m2, sun.dni_w_m2,
                                       sun.dni_extra_w_m2, sun.zenith_deg, sun.azimuth_deg, airmass,
                                       return_components=True)
        iso = np.maximum(np.nan_to_num(np.asarray(parts["poa_isotropic"], dtype=float)), 0.0)
        circ = np.maximum(np.nan_to_num(np.asarray(parts["poa_circumsolar"], dtype=float)), 0.0)
        hor = np.nan_to_num(np.asarray(parts["poa_horizon"], dtype=float))
        return PlaneOfArray(beam_w_m2=beam, sky_diffuse_w_m2=np.maximum(iso + circ + hor, 0.0),
                            ground_diffuse_w_m2=ground, isotropic_w_m2=iso, circumsolar_w_m2=circ,
                            horizon_w_m2=hor)
    sky = np.maximum(np.nan_to_num(np.asarray(poa["poa_sky_diffuse"], dtype=float), nan=0.0), 0.0)
    return PlaneOfArray(beam_w_m2=beam, sky_diffuse_w_m2=sky, ground_diffuse_w_m2=ground,
                        isotropic_w_m2=sky, circumsolar_w_m2=zeros, horizon_w_m2=zeros)




# ---- the computed sun of a run, tabulated ---------------------------------------------------
def first_time_above(times_s: np.ndarray, elevation_deg: np.ndarray, now_s: float, threshold_deg: float) -> float:
    """The first tabulated time at or after ``now_s`` with the sun above ``threshold_deg``.

    Parameters
    ----------
    times_s : numpy.ndarray
        Times of the table, ascending [s since the run's start].
    elevation_deg : numpy.ndarray
        The sun's elevation at ``times_s`` [deg].
    now_s : float
        Where the search starts [s]; the first entry at or after it is the first looked at.
    threshold_deg : float
        The elevation the sun must exceed (strictly) [deg].

    Returns
    -------
    float
        That time [s], or ``inf`` if the table has none.
    """
    i = int(np.searchsorted(times_s, now_s, side="left"))
    up = np.flatnonzero(elevation_deg[i:] > threshold_deg)
    return float(times_s[i + up[0]]) if up.size else math.inf


@dataclass(frozen=True, eq=False)
class SunTable:
    """The computed sun of a run every ``step_s``: what a robot that knows its site would tabulate.

    Built once for the run by :meth:`for_run` (:func:`solar_position`'s apparent elevation
    and azimuth); read by linear interpolation (:meth:`at`: over 2 minutes the elevation's
    curvature is under 0.01 deg), which is how shade_map's :class:`~raccoonsim.control.protocol.Clock`
    sees the sun, and searched for the next sunrise above a threshold (:meth:`next_sun_s`),
    which is how the mission plans the logic's need until the sun.

    Attributes
    ----------
    t_s : numpy.ndarray
        Times [s since the run's start], ``0, step_s, 2 step_s, ...``.
    azimuth_rad : numpy.ndarray
        The sun's azimuth at ``t_s``, unwrapped (no 2 pi jumps, so it interpolates) [rad].
    elevation_deg : numpy.ndarray
        The sun's apparent (refracted) elevation at ``t_s`` [deg].
    step_s : float
        The table's spacing [s].
    """

    t_s: np.ndarray
    azimuth_rad: np.ndarray
    elevation_deg: np.ndarray
    step_s: float

    #: [s] spacing of a run's table
    STEP_S = 120.0
    #: [s] the table runs this far past the run's end (a plan may look beyond it)
    BEYOND_S = 2 * 86400.0

    @classmethod
    def for_run(cls, start: pd.Timestamp, end_s: float, latitude_deg: float, longitude_deg: float,
                altitude_m: float, step_s: float = STEP_S) -> SunTable:
        """The table from the run's start to ``BEYOND_S`` past its end.

        Parameters
        ----------
        start : pandas.Timestamp
            The run's start (tz-aware).
        end_s : float
            The run's length [s].
        latitude_deg, longitude_deg : float
            The site [deg north, deg east].
        altitude_m : float
            The site's altitude [m].
        step_s : float
            The table's spacing [s].

        Returns
        -------
        SunTable
        """
        t = np.arange(0.0, end_s + cls.BEYOND_S, step_s)
        sp = solar_position(pd.DatetimeIndex(start + pd.to_timedelta(t, unit="s")), latitude_deg, longitude_deg,
                            altitude_m)
        return cls(t, np.unwrap(np.radians(sp["azimuth"].to_numpy(dtype=float))),
                   sp["apparent_elevation"].to_numpy(dtype=float), step_s)

    def at(self, t_s: float) -> tuple[float, float]:
        """The sun at ``t_s``, interpolated linearly between the table's entries.

        With u = t_s / step_s clamped to [0, n - 1.000001], i = floor(u) and f = u - i,
        x(t) = x_i + (x_(i+1) - x_i) f for the unwrapped azimuth and the elevation; the
        azimuth is then brought back to [0, 360).

        Parameters
        ----------
        t_s : float
            Time [s since the run's start]; outside the table, its first or last entry.

        Returns
        -------
        tuple of float
            (azimuth [deg, compass: 0 north, 90 east], apparent elevation [deg]).
        """
        t, az, el = self.t_s, self.azimuth_rad, self.elevation_deg
        u = min(max(float(t_s) / self.step_s, 0.0), t.size - 1.000001)
        i = int(u)
        f = u - i
        a = math.degrees(az[i] + (az[i + 1] - az[i]) * f) % 360.0
        return a, float(el[i] + (el[i + 1] - el[i]) * f)

    def next_sun_s(self, t_s: float, elevation_deg: float, every_s: float = 600.0) -> float:
        """The first time at or after ``t_s`` the sun is above ``elevation_deg``, looked up on
        every ``every_s`` of the table (:func:`first_time_above`).

        Parameters
        ----------
        t_s : float
            Where the search starts [s since the run's start].
        elevation_deg : float
            The elevation the sun must exceed [deg].
        every_s : float
            The look-up's spacing [s], a multiple of ``step_s`` (the mission looks every 10 min).

        Returns
        -------
        float
            That time [s], or ``inf`` if the table has none.
        """
        k = int(round(every_s / self.step_s))
        return first_time_above(self.t_s[::k], self.elevation_deg[::k], t_s, elevation_deg)
