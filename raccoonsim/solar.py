"""Sun geometry and clear-sky irradiance, from pvlib.

pvlib's names (``ghi``, ``dni``, ``dhi``, ``apparent_elevation``) stay inside this module;
what leaves it carries our unit suffixes.

Sources
-------
- Solar position: Reda & Andreas (2004), *Solar position algorithm for solar radiation
  applications*, Solar Energy 76(5), doi:10.1016/j.solener.2003.12.003 (pvlib ``nrel_numpy``).
- Clear sky: Ineichen & Perez (2002), *A new airmass independent formulation for the Linke
  turbidity coefficient*, Solar Energy 73(3), doi:10.1016/S0038-092X(02)00045-2.
- Plane of array: isotropic sky (Liu & Jordan 1963) via ``pvlib.irradiance.get_total_irradiance``.
- Cell temperature: Faiman (2008), doi:10.1002/pip.813, via ``pvlib.temperature.faiman``.
- DC power: PVWatts (Dobos 2014, NREL/TP-6A20-62641), via ``pvlib.pvsystem.pvwatts_dc``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import pvlib

from .scenario import Scenario


@dataclass(frozen=True)
class SunSky:
    """Sun geometry and the sky's irradiance on a horizontal plane, per time step."""

    times: pd.DatetimeIndex
    azimuth_deg: np.ndarray  # compass, 0 north, 90 east
    elevation_deg: np.ndarray  # apparent (refracted) elevation
    zenith_deg: np.ndarray  # apparent zenith
    ghi_w_m2: np.ndarray
    dni_w_m2: np.ndarray
    dhi_w_m2: np.ndarray


@dataclass(frozen=True)
class PlaneOfArray:
    """Irradiance components on the panel's plane, open sky (before any canopy)."""

    beam_w_m2: np.ndarray
    sky_diffuse_w_m2: np.ndarray
    ground_diffuse_w_m2: np.ndarray


def sun_and_clear_sky(sc: Scenario, times: pd.DatetimeIndex) -> SunSky:
    """Solar position (NREL SPA, numpy) and Ineichen clear-sky GHI/DNI/DHI at ``times``.

    ``times`` should be the centres of the grid intervals, so a step's value is its mean.
    """
    site = sc.site
    loc = pvlib.location.Location(site.latitude_deg, site.longitude_deg, tz=site.timezone,
                                  altitude=site.altitude_m)
    sp = loc.get_solarposition(times, temperature=sc.weather.air_temperature_c)
    cs = loc.get_clearsky(times, model="ineichen", solar_position=sp,
                          linke_turbidity=sc.weather.linke_turbidity)
    return SunSky(
        times=times,
        azimuth_deg=sp["azimuth"].to_numpy(dtype=float),
        elevation_deg=sp["apparent_elevation"].to_numpy(dtype=float),
        zenith_deg=sp["apparent_zenith"].to_numpy(dtype=float),
        ghi_w_m2=cs["ghi"].to_numpy(dtype=float),
        dni_w_m2=cs["dni"].to_numpy(dtype=float),
        dhi_w_m2=cs["dhi"].to_numpy(dtype=float),
    )


def plane_of_array(sun: SunSky, tilt_deg: float, surface_azimuth_deg: float, albedo: float) -> PlaneOfArray:
    """Beam, sky-diffuse and ground-reflected irradiance on the panel (isotropic sky)."""
    poa = pvlib.irradiance.get_total_irradiance(
        surface_tilt=tilt_deg, surface_azimuth=surface_azimuth_deg,
        solar_zenith=sun.zenith_deg, solar_azimuth=sun.azimuth_deg,
        dni=sun.dni_w_m2, ghi=sun.ghi_w_m2, dhi=sun.dhi_w_m2, albedo=albedo, model="isotropic")
    beam = np.nan_to_num(np.asarray(poa["poa_direct"], dtype=float), nan=0.0)
    sky = np.nan_to_num(np.asarray(poa["poa_sky_diffuse"], dtype=float), nan=0.0)
    ground = np.nan_to_num(np.asarray(poa["poa_ground_diffuse"], dtype=float), nan=0.0)
    beam = np.where(sun.elevation_deg > 0, np.maximum(beam, 0.0), 0.0)
    return PlaneOfArray(beam_w_m2=beam, sky_diffuse_w_m2=np.maximum(sky, 0.0),
                        ground_diffuse_w_m2=np.maximum(ground, 0.0))


def cell_temperature_c(poa_global_w_m2: np.ndarray, air_temperature_c: float, wind_speed_m_s: float) -> np.ndarray:
    """Faiman cell temperature: T_cell = T_air + E / (u0 + u1 * wind), u0 = 25, u1 = 6.84."""
    return np.asarray(pvlib.temperature.faiman(poa_global_w_m2, air_temperature_c, wind_speed_m_s), dtype=float)


def pv_dc_power_w(poa_irradiance_w_m2: np.ndarray, cell_temperature_c: np.ndarray, peak_power_w: float,
                  gamma_per_c: float) -> np.ndarray:
    """PVWatts MPP power: P = P_stc * E / 1000 * (1 + gamma * (T_cell - 25)), never negative."""
    p = pvlib.pvsystem.pvwatts_dc(poa_irradiance_w_m2, cell_temperature_c, peak_power_w, gamma_per_c)
    return np.maximum(np.asarray(p, dtype=float), 0.0)
