"""The solar panel: cell temperature and DC (MPP) power, from pvlib.

Sources
-------
- Cell temperature: Faiman (2008), doi:10.1002/pip.813, via ``pvlib.temperature.faiman``.
- DC power: PVWatts (Dobos 2014, NREL/TP-6A20-62641) via ``pvlib.pvsystem.pvwatts_dc``, or
  the CEC single-diode model (De Soto et al. 2006, Solar Energy 80(1),
  doi:10.1016/j.solener.2005.06.010) via ``pvlib.pvsystem.calcparams_cec`` and
  ``pvlib.pvsystem.max_power_point``, scaled so that the STC power is the panel's.
- Low light (``panel.low_light: single_diode``): PVWatts' linear power times the CEC module's
  own relative efficiency at 25 degC, eta(E) = P_sd(E, 25) / (E / 1000 * P_sd(1000, 25)), from
  the same single-diode model (De Soto et al. 2006), tabulated once per module on a log grid
  of E and interpolated (:func:`low_light_factor`). The temperature stays PVWatts' gamma.
"""


from __future__ import annotations

import functools

import numpy as np

from ..schema.catalogs import cec_database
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
    module = cec_database()[name]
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


@functools.lru_cache(maxsize=16)
def _low_light_table(module: str) -> np.ndarray:
    """eta at :data:`LOW_LIGHT_GRID_W_M2` for module ``module``; cached on disk
    (:func:`raccoonsim.cache.cached_arrays`, keyed by the module, the grid and pvlib's version),
    so that a run does not import pvlib and read its CEC database for it."""
    import logging

    from ..cache import cached_arrays, package_version

    key = ["low_light", module, LOW_LIGHT_GRID_W_M2.tolist(), package_version("pvlib")]
    return cached_arrays("low-light", key, ("eta",),
                         lambda: {"eta": relative_efficiency(LOW_LIGHT_GRID_W_M2, cec_params(module)[0])},
                         logging.getLogger(__name__))["eta"]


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
