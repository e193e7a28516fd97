"""The solar panel: cell temperature and DC (MPP) power, from pvlib.

Sources
-------
- Cell temperature: Faiman (2008), doi:10.1002/pip.813, via ``pvlib.temperature.faiman``.
- DC power: PVWatts (Dobos 2014, NREL/TP-6A20-62641) via ``pvlib.pvsystem.pvwatts_dc``, or
  the CEC single-diode model (De Soto et al. 2006, Solar Energy 80(1),
  doi:10.1016/j.solener.2005.06.010) via ``pvlib.pvsystem.calcparams_cec`` and
  ``pvlib.pvsystem.max_power_point``, scaled so that the STC power is the panel's.
- Cell temperature ``noct_sam`` (``panel.temperature_model``): SAM's NOCT model (the CEC
  calculator's, as PVWatts v8 uses it; Gilman et al. 2018, SAM Photovoltaic Model Technical
  Reference Update, NREL/TP-6A20-67399), :func:`noct_sam_c`.
- Spectrum (``panel.spectral_modifier: airmass``): De Soto et al.'s (2006) air-mass modifier,
  a quartic in the absolute air mass (Kasten & Young 1989 with King et al.'s pressure
  correction), :func:`air_mass_modifier`; it multiplies the irradiance the cells convert.
- Low light (``panel.low_light: single_diode``): PVWatts' linear power times the CEC module's
  own relative efficiency at 25 degC, eta(E) = P_sd(E, 25) / (E / 1000 * P_sd(1000, 25)), from
  the same single-diode model (De Soto et al. 2006), tabulated once per module on a log grid
  of E and interpolated (:func:`low_light_factor`). The temperature stays PVWatts' gamma.
"""


from __future__ import annotations

import functools
import logging

import numpy as np

from ..cache import cached_arrays, package_version
from ..schema.catalogs import EXTRA_CEC_MODULES, cec_database
from ..schema.electrical import DESOTO_AIR_MASS_COEFFICIENTS
from ..schema.scenario import Panel


def cell_temperature_c(poa_global_w_m2: np.ndarray, air_temperature_c, wind_speed_m_s) -> np.ndarray:
    """Faiman cell temperature: T_cell = T_air + E / (u0 + u1 * wind), u0 = 25, u1 = 6.84.

    Faiman (2008), doi:10.1002/pip.813, through ``pvlib.temperature.faiman``.

    Parameters
    ----------
    poa_global_w_m2 : numpy.ndarray
        E, the irradiance on the panel [W/m2].
    air_temperature_c : array-like
        T_air [degC].
    wind_speed_m_s : array-like
        Wind speed [m/s].

    Returns
    -------
    numpy.ndarray
        T_cell [degC].
    """
    import pvlib

    return np.asarray(pvlib.temperature.faiman(poa_global_w_m2, air_temperature_c, wind_speed_m_s), dtype=float)




def absolute_air_mass(zenith_deg, altitude_m: float = 0.0) -> np.ndarray:
    """Absolute (pressure-corrected) air mass from the apparent solar zenith.

    AM = exp(-0.0001184 h) / (cos z + 0.50572 (96.07995 - z)^-1.6364), z [deg] the zenith, h [m]
    the site's altitude: Kasten & Young's (1989) relative air mass (Applied Optics 28(22),
    doi:10.1364/AO.28.004735) with the barometric correction exp(-0.0001184 h) of King et al.'s
    Sandia array performance model (2004, SAND2004-3535), as De Soto et al. (2006) and SAM's CEC
    model apply it (SAM rounds the coefficients to 0.5057, 96.080, 1.634: 0.2 % in AM at z = 80
    deg). NaN at or below the horizon.

    Parameters
    ----------
    zenith_deg : array-like
        z, the apparent solar zenith [deg].
    altitude_m : float
        h [m].

    Returns
    -------
    numpy.ndarray
        AM [-].
    """
    z = np.asarray(zenith_deg, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        am = 1.0 / (np.cos(np.radians(z)) + 0.50572 * (96.07995 - z) ** -1.6364)
    am = np.where(z < 90.0, am, np.nan)
    return am * np.exp(-0.0001184 * float(altitude_m))


def air_mass_modifier(zenith_deg, altitude_m: float = 0.0,
                      coefficients: tuple[float, ...] = DESOTO_AIR_MASS_COEFFICIENTS,
                      max_zenith_deg: float = 86.0) -> np.ndarray:
    """De Soto et al.'s (2006) spectral (air-mass) modifier M = sum_i a_i AM^i, never negative.

    M multiplies the irradiance the cells convert (De Soto et al. 2006, Solar Energy 80(1),
    doi:10.1016/j.solener.2005.06.010, after the f_1(AM) of King et al.'s Sandia model,
    SAND2004-3535); AM from :func:`absolute_air_mass`, with the zenith held at or below
    ``max_zenith_deg`` (86 deg, as SAM's CEC model and PVWatts v8 hold it: the polynomial is
    fitted for AM up to ~10).

    Parameters
    ----------
    zenith_deg : array-like
        The apparent solar zenith [deg].
    altitude_m : float
        The site's altitude [m].
    coefficients : tuple of float
        a_0..a_n [-] (default :data:`DESOTO_AIR_MASS_COEFFICIENTS`).
    max_zenith_deg : float
        The zenith the air mass is held at [deg].

    Returns
    -------
    numpy.ndarray
        M [-] (1.0012 at AM 1.5 with De Soto's coefficients).
    """
    z = np.clip(np.asarray(zenith_deg, dtype=float), 0.0, max_zenith_deg)
    am = absolute_air_mass(z, altitude_m)
    m = np.zeros_like(am)
    for a in reversed(coefficients):  # Horner
        m = m * am + a
    return np.maximum(m, 0.0)


#: SAM's NOCT model's constants: transmittance-absorptance product, irradiance [W/m2] and air
#: temperature [degC] of the NOCT conditions, and the wind factor of an array below 22 ft (0.51;
#: 0.61 above), Gilman et al. (2018), NREL/TP-6A20-67399
NOCT_TAU_ALPHA, NOCT_IRRADIANCE_W_M2, NOCT_AIR_C, NOCT_WIND_FACTOR = 0.9, 800.0, 20.0, 0.51


def noct_sam_c(poa_global_w_m2, air_temperature_c, wind_speed_m_s, noct_c: float, module_efficiency: float,
               effective_irradiance_w_m2=None, tau_alpha: float = NOCT_TAU_ALPHA,
               wind_factor: float = NOCT_WIND_FACTOR) -> np.ndarray:
    """SAM's NOCT cell temperature (the CEC calculator's, used by PVWatts v8).

    T_cell = T_air + E / 800 (T_noct - 20) (1 - eta / (tau alpha)) 9.5 / (5.7 + 3.8 f v),
    with tau alpha = 0.9 E_eff / E (the cover's and the spectrum's share of the light reaching
    the cells), f = 0.51 the wind factor of an array below 22 ft, v the wind speed and eta the
    module's STC efficiency (Gilman et al. 2018, SAM Photovoltaic Model Technical Reference
    Update, NREL/TP-6A20-67399; SAM Simulation Core, ``noct_celltemp_t`` in ``lib_cec6par.cpp``;
    written out here, pvlib's ``noct_sam`` is the same model). T_air where E_eff is 0 (no light
    through the cover).

    Parameters
    ----------
    poa_global_w_m2 : array-like
        E, the light incident on the panel [W/m2].
    air_temperature_c, wind_speed_m_s : array-like
        T_air [degC] and v [m/s].
    noct_c : float
        T_noct [degC] (45 open rack, 49 on a roof in PVWatts v8).
    module_efficiency : float
        eta [-].
    effective_irradiance_w_m2 : array-like, optional
        E_eff [W/m2] (None: E, tau alpha = 0.9).
    tau_alpha, wind_factor : float
        0.9 and f [-].

    Returns
    -------
    numpy.ndarray
        T_cell [degC].
    """
    e = np.asarray(poa_global_w_m2, dtype=float)
    t_air = np.asarray(air_temperature_c, dtype=float)
    if effective_irradiance_w_m2 is None:
        ta = np.full(e.shape, float(tau_alpha))
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            ta = tau_alpha * np.asarray(effective_irradiance_w_m2, dtype=float) / e
    lit = np.isfinite(ta) & (ta > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rise = (e / NOCT_IRRADIANCE_W_M2 * (noct_c - NOCT_AIR_C) * (1.0 - module_efficiency / ta)
                * 9.5 / (5.7 + 3.8 * wind_factor * np.asarray(wind_speed_m_s, dtype=float)))
    return t_air + np.where(lit, rise, 0.0)


def spectral_factor(panel: Panel, zenith_deg: np.ndarray, altitude_m: float) -> np.ndarray | None:
    """The panel's spectral modifier per step (``panel.spectral_modifier``), None for ``none``."""
    if panel.spectral_modifier == "none":
        return None
    return air_mass_modifier(zenith_deg, altitude_m, tuple(panel.spectral_coefficients))


def cell_temperature_for(panel: Panel, incident_w_m2: np.ndarray, covered_w_m2: np.ndarray,
                         converted_w_m2: np.ndarray, air_temperature_c, wind_speed_m_s) -> np.ndarray:
    """The cell temperature [degC] of ``panel.temperature_model``: Faiman at ``covered_w_m2`` (the
    light through the cover, as the default chain has it), or :func:`noct_sam_c` at the incident
    light with ``converted_w_m2`` (through the cover and the spectral modifier) as E_eff."""
    if panel.temperature_model == "noct_sam":
        return noct_sam_c(incident_w_m2, air_temperature_c, wind_speed_m_s, panel.noct_c,
                          panel.noct_module_efficiency, converted_w_m2)
    return cell_temperature_c(covered_w_m2, air_temperature_c, wind_speed_m_s)


FAIMAN_U0, FAIMAN_U1 = 25.0, 6.84  # pvlib.temperature.faiman's defaults [W/m2/K], [W s/m3/K]


def faiman_c(poa_global_w_m2: np.ndarray, air_temperature_c, wind_speed_m_s, out: np.ndarray) -> np.ndarray:
    """:func:`cell_temperature_c` written into ``out`` (the shape of ``poa_global_w_m2``): pvlib's
    expression, T_air + E / (u0 + u1 wind), operation for operation (the same numbers)."""
    loss = np.asanyarray(FAIMAN_U0) + np.asanyarray(FAIMAN_U1) * wind_speed_m_s
    np.divide(poa_global_w_m2, loss, out=out)
    return np.add(air_temperature_c, out, out=out)


def pvwatts_w(poa_irradiance_w_m2: np.ndarray, cell_temperature_c: np.ndarray, peak_power_w: float,
              gamma_per_c: float, out: np.ndarray) -> np.ndarray:
    """:func:`pv_dc_power_w` written into ``out``, overwriting ``cell_temperature_c``: pvlib's
    ``pvwatts_dc`` expression, E 0.001 P_stc (1 + gamma (T_cell - 25)), in its order, never negative."""
    factor = np.subtract(cell_temperature_c, 25.0, out=cell_temperature_c)
    np.multiply(gamma_per_c, factor, out=factor)
    np.add(1, factor, out=factor)
    np.multiply(poa_irradiance_w_m2, 0.001, out=out)
    np.multiply(out, peak_power_w, out=out)
    np.multiply(out, factor, out=out)
    return np.maximum(out, 0.0, out=out)


def pv_dc_power_w(poa_irradiance_w_m2: np.ndarray, cell_temperature_c: np.ndarray, peak_power_w: float,
                  gamma_per_c: float) -> np.ndarray:
    """PVWatts MPP power: P = P_stc * E / 1000 * (1 + gamma * (T_cell - 25)), never negative.

    Dobos (2014), NREL/TP-6A20-62641, through ``pvlib.pvsystem.pvwatts_dc``.

    Parameters
    ----------
    poa_irradiance_w_m2 : numpy.ndarray
        E, the effective irradiance on the panel [W/m2].
    cell_temperature_c : numpy.ndarray
        T_cell [degC].
    peak_power_w : float
        P_stc [W].
    gamma_per_c : float
        gamma [1/degC].

    Returns
    -------
    numpy.ndarray
        P [W].
    """
    import pvlib

    power = pvlib.pvsystem.pvwatts_dc(poa_irradiance_w_m2, cell_temperature_c, peak_power_w, gamma_per_c)
    return np.maximum(np.asarray(power, dtype=float), 0.0)


@functools.lru_cache(maxsize=16)
def cec_params(name: str) -> tuple[dict[str, float], float]:
    """The CEC parameters of module ``name`` (the arguments of ``pvlib.pvsystem.calcparams_cec``)
    and its own STC MPP power [W]."""
    module = EXTRA_CEC_MODULES[name] if name in EXTRA_CEC_MODULES else cec_database()[name]
    params = {k: float(module[k]) for k in ("alpha_sc", "a_ref", "I_L_ref", "I_o_ref", "R_sh_ref", "R_s", "Adjust")}
    stc = cec_mpp_w(np.array([1000.0]), np.array([25.0]), params)[0]
    return params, float(stc)


def cec_mpp_w(e: np.ndarray, t: np.ndarray, params: dict[str, float]) -> np.ndarray:
    """The unscaled module's MPP power [W] at irradiance ``e`` [W/m2] and cell temperature ``t``
    [degC]: pvlib's ``calcparams_cec`` and ``max_power_point`` (Newton); 0 at or below 0.5 W/m2."""
    import pvlib

    e = np.asarray(e, dtype=float)
    lit = e > 0.5  # the single-diode equations are singular in the dark
    out = np.zeros(np.broadcast(e, t).shape)
    if not lit.any():
        return out
    lit_temperature = np.broadcast_to(np.asarray(t, dtype=float), out.shape)[lit]
    il, io, rs, rsh, nvth = pvlib.pvsystem.calcparams_cec(e[lit], lit_temperature, **params)
    mpp = pvlib.pvsystem.max_power_point(il, io, rs, rsh, nvth, method="newton")
    out[lit] = np.maximum(np.asarray(mpp["p_mp"], dtype=float), 0.0)
    return out


def pv_cec_power_w(poa_irradiance_w_m2: np.ndarray, cell_temperature_c: np.ndarray, peak_power_w: float,
                   module: str) -> np.ndarray:
    """Single-diode MPP power of CEC module ``module``, scaled so that P(1000 W/m2, 25 degC) = ``peak_power_w``.

    De Soto et al. (2006), Solar Energy 80(1), doi:10.1016/j.solener.2005.06.010.

    Parameters
    ----------
    poa_irradiance_w_m2 : numpy.ndarray
        Effective irradiance on the panel [W/m2].
    cell_temperature_c : numpy.ndarray
        T_cell [degC].
    peak_power_w : float
        The panel's STC power [W].
    module : str
        Name in pvlib's CEC module database.

    Returns
    -------
    numpy.ndarray
        P [W].
    """
    params, stc = cec_params(module)
    return cec_mpp_w(poa_irradiance_w_m2, cell_temperature_c, params) * (peak_power_w / stc)


#: the low-light table's irradiance grid [W/m2], 40 points a decade, through 1000 W/m2 (where the
#: factor is exactly 1); below its first point and above its last the factor is held
LOW_LIGHT_GRID_W_M2 = np.unique(np.concatenate([np.geomspace(0.5, 1000.0, 133), np.geomspace(1000.0, 1500.0, 8)]))


def relative_efficiency(e_w_m2: np.ndarray, params: dict[str, float], temperature_c: float = 25.0) -> np.ndarray:
    """A CEC module's efficiency at irradiance ``e_w_m2`` relative to STC's, at one cell temperature.

    eta(E) = P_mp(E, T) / (E / 1000 * P_mp(1000, T)), the single-diode model of De Soto et al.
    (2006) through pvlib's ``calcparams_cec`` and ``max_power_point``.

    Parameters
    ----------
    e_w_m2 : numpy.ndarray
        Irradiance [W/m2], above 0.5.
    params : dict
        The module's CEC parameters (the arguments of ``pvlib.pvsystem.calcparams_cec``).
    temperature_c : float
        Cell temperature [degC].

    Returns
    -------
    numpy.ndarray
        eta [-].
    """
    e = np.asarray(e_w_m2, dtype=float)
    t = np.full(e.shape, float(temperature_c))
    p = cec_mpp_w(e, t, params)
    p_ref = cec_mpp_w(np.array([1000.0]), np.array([float(temperature_c)]), params)[0]
    return p / (e / 1000.0 * p_ref)


#: the version of :func:`relative_efficiency`'s algorithm, part of the low-light table's cache key
LOW_LIGHT_ALGORITHM_VERSION = 1


@functools.lru_cache(maxsize=16)
def _low_light_table(module: str) -> np.ndarray:
    """:func:`relative_efficiency` of ``module`` at :data:`LOW_LIGHT_GRID_W_M2`, 25 degC.

    Cached on disk (:func:`raccoonsim.cache.cached_arrays`, keyed by the module, the grid, pvlib's
    version and :data:`LOW_LIGHT_ALGORITHM_VERSION`; the same float64 values): computing it reads
    pvlib's CEC database, a DataFrame of tens of MB a run's process would otherwise hold."""

    def compute() -> dict[str, np.ndarray]:
        return {"eta": np.asarray(relative_efficiency(LOW_LIGHT_GRID_W_M2, cec_params(module)[0]), dtype=float)}

    key = ["low_light_table", module, [float(x) for x in LOW_LIGHT_GRID_W_M2], 25.0, package_version("pvlib"),
           LOW_LIGHT_ALGORITHM_VERSION]
    return cached_arrays("lowlight", key, ("eta",), compute, logging.getLogger(__name__))["eta"]


def low_light_factor(poa_irradiance_w_m2: np.ndarray, module: str) -> np.ndarray:
    """The CEC module's relative efficiency eta(E) at 25 degC, interpolated in log E (see the module doc).

    Parameters
    ----------
    poa_irradiance_w_m2 : numpy.ndarray
        Effective irradiance [W/m2].
    module : str
        Name in pvlib's CEC module database.

    Returns
    -------
    numpy.ndarray
        eta [-], held at the grid's ends (0.5 and 1500 W/m2).
    """
    e = np.maximum(np.asarray(poa_irradiance_w_m2, dtype=float), LOW_LIGHT_GRID_W_M2[0])
    return np.interp(np.log(e), np.log(LOW_LIGHT_GRID_W_M2), _low_light_table(module))


def pv_power_w(panel: Panel, poa_irradiance_w_m2: np.ndarray, cell_temperature_c: np.ndarray) -> np.ndarray:
    """The MPP power [W] of the PV model the panel section names (``panel.model``: pvwatts or cec),
    at irradiance [W/m2] and cell temperature [degC]; PVWatts with ``panel.low_light`` single_diode
    is scaled by :func:`low_light_factor`."""
    if panel.model == "cec":
        return pv_cec_power_w(poa_irradiance_w_m2, cell_temperature_c, panel.peak_power_w, panel.cec_module)
    power = pv_dc_power_w(poa_irradiance_w_m2, cell_temperature_c, panel.peak_power_w, panel.gamma_per_c)
    if panel.low_light == "single_diode":
        power = power * low_light_factor(poa_irradiance_w_m2, panel.cec_module)
    return power
