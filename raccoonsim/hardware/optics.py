"""The panel's front: reflection at its cover (incidence-angle modifier) and its spectral response.

Incidence-angle modifier (IAM)
    The fraction of the light that the cover transmits to the cells, relative to normal
    incidence. ``physical``: Fresnel reflection and absorption in a glass cover of index n,
    extinction K and thickness L, optionally under an anti-reflective layer of index n_ar
    (De Soto et al. 2006, Solar Energy 80(1), doi:10.1016/j.solener.2005.06.010; pvlib's
    ``pvlib.iam.physical``; its defaults n = 1.526, K = 4 /m, L = 2 mm are PVWatts' glass).
    ``martin_ruiz``: IAM = (1 - exp(-cos(aoi) / a_r)) / (1 - exp(-1 / a_r)) (Martin & Ruiz
    2001, Solar Energy Materials and Solar Cells 70(1), doi:10.1016/S0927-0248(00)00408-6;
    ``pvlib.iam.martin_ruiz``). ``none``: 1.
    Diffuse light from the sky or the ground is integrated over the directions it comes from,
    weighted by cos(aoi): ``pvlib.iam.marion_integrate`` (Marion 2017, Solar Energy 147,
    doi:10.1016/j.solener.2017.03.027).

Spectral response and bands
    A panel converts light by its spectral response SR(lambda) [A/W]; the photocurrent of a
    spectrum E(lambda) is proportional to integral E SR dlambda. Under leaves the light of
    each band b (PAR 280-700 nm, NIR 700-4000 nm) is transmitted differently, so the panel
    sees the open-sky light times sum_b w_b T_b, with
    w_b = integral_b E SR dlambda / integral E SR dlambda
    over the ASTM G173-03 global tilted reference spectrum (``pvlib.spectrum.get_reference_spectra``;
    the spectrum the panel's STC rating is measured under) and a crystalline-silicon SR
    (``pvlib.spectrum.get_example_spectral_response``, Driesse & Stein 2020,
    doi:10.2172/1814068; zero beyond 1,200 nm). With ``flat`` the bands weigh by energy.
    The weights sum to one: in the open the panel converts what it did before.
"""

from __future__ import annotations

import functools

import numpy as np

_trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy < 2 names it trapz

#: the bands' edges [nm]: PAR up to 700 nm (with the UV below it), NIR above
BAND_EDGES_NM = {"par": (280.0, 700.0), "nir": (700.0, 4000.0)}


def iam_function(model: str, refractive_index: float = 1.526, ar_refractive_index: float | None = None,
                 martin_ruiz_a_r: float = 0.16):
    """The IAM as a function of the angle of incidence [deg], or None for ``none``.

    Parameters
    ----------
    model : str
        ``physical``, ``martin_ruiz`` or ``none``.
    refractive_index : float
        n of the glass cover [-] (``physical``).
    ar_refractive_index : float or None
        n of an anti-reflective layer [-] (``physical``), None: no coating.
    martin_ruiz_a_r : float
        a_r [-] (``martin_ruiz``).

    Returns
    -------
    callable or None
        IAM(aoi_deg) [-].
    """
    if model == "none":
        return None
    import pvlib  # here, not at the top: a run without a cover model does not need it

    if model == "physical":
        return functools.partial(pvlib.iam.physical, n=refractive_index, n_ar=ar_refractive_index)
    if model == "martin_ruiz":
        return functools.partial(pvlib.iam.martin_ruiz, a_r=martin_ruiz_a_r)
    raise ValueError(f"unknown IAM model {model!r}")


def beam_iam(iam, aoi_deg: np.ndarray) -> np.ndarray:
    """The IAM at angles of incidence ``aoi_deg`` [deg]: 0 at or beyond 90 deg (light from behind)."""
    aoi = np.asarray(aoi_deg, dtype=float)
    if iam is None:
        return np.where(aoi < 90.0, 1.0, 0.0)
    value = np.nan_to_num(np.asarray(iam(np.minimum(aoi, 90.0)), dtype=float), nan=0.0)
    return np.where(aoi < 90.0, np.clip(value, 0.0, 1.0), 0.0)


@functools.lru_cache(maxsize=32)
def _diffuse_iam_cached(model: str, refractive_index: float, ar_refractive_index: float | None,
                        martin_ruiz_a_r: float, tilt_deg: float) -> tuple[float, float, float]:
    if model == "none":
        return 1.0, 1.0, 1.0
    import logging

    from ..cache import cached_arrays, package_version

    def compute() -> dict[str, np.ndarray]:
        import pvlib

        iam = iam_function(model, refractive_index, ar_refractive_index, martin_ruiz_a_r)
        # a horizontal panel sees no ground: pvlib returns 0 there, the value multiplies zero light
        return {"iam": np.array([float(np.asarray(pvlib.iam.marion_integrate(iam, tilt_deg, region)))
                                 for region in ("sky", "horizon", "ground")])}

    # cached on disk too: pvlib's integration costs its import (~1.5 s) in every run
    key = ["diffuse_iam", model, refractive_index, ar_refractive_index, martin_ruiz_a_r, tilt_deg,
           package_version("pvlib")]
    out = cached_arrays("diffuse-iam", key, ("iam",), compute, logging.getLogger(__name__))["iam"]
    return tuple(float(v) for v in out)  # type: ignore[return-value]


def diffuse_iam(model: str, tilt_deg: float, refractive_index: float = 1.526,
                ar_refractive_index: float | None = None, martin_ruiz_a_r: float = 0.16) -> tuple[float, float, float]:
    """The IAM of isotropic diffuse light from the sky, the horizon band and the ground.

    Marion (2017), doi:10.1016/j.solener.2017.03.027, via ``pvlib.iam.marion_integrate``.

    Parameters
    ----------
    model : str
        ``physical``, ``martin_ruiz`` or ``none`` (then all three are 1).
    tilt_deg : float
        The panel's tilt [deg].
    refractive_index, ar_refractive_index, martin_ruiz_a_r : float
        As :func:`iam_function`.

    Returns
    -------
    tuple of float
        (sky, horizon, ground) IAM [-].
    """
    return _diffuse_iam_cached(model, float(refractive_index),
                               None if ar_refractive_index is None else float(ar_refractive_index),
                               float(martin_ruiz_a_r), float(tilt_deg))


@functools.lru_cache(maxsize=8)
def band_weights(response: str = "silicon") -> tuple[float, ...]:
    """The panel's weights w_b of the bands in :data:`BAND_EDGES_NM` (see the module doc); they sum to 1.

    Parameters
    ----------
    response : str
        ``silicon``: pvlib's example c-Si spectral response; ``flat``: by energy.

    Returns
    -------
    tuple of float
        (w_par, w_nir) [-].

    Notes
    -----
    Cached on disk (:func:`raccoonsim.cache.cached_arrays`, keyed by ``response``, the bands and
    pvlib's version): a run reads neither pvlib nor its reference spectrum once it is cached.
    """
    import logging

    from ..cache import cached_arrays, package_version

    key = ["band_weights", response, {k: list(v) for k, v in BAND_EDGES_NM.items()}, package_version("pvlib")]
    z = cached_arrays("bands", key, ("weights",),
                      lambda: {"weights": np.array(_band_weights(response), dtype=float)},
                      logging.getLogger(__name__))
    return tuple(float(w) for w in z["weights"])


def _band_weights(response: str) -> tuple[float, ...]:
    """:func:`band_weights` computed (pvlib's reference spectrum and example response)."""
    import pvlib

    ref = pvlib.spectrum.get_reference_spectra()
    wavelength = np.asarray(ref.index, dtype=float)
    e = np.asarray(ref["global"], dtype=float)
    if response == "silicon":
        sr = np.asarray(pvlib.spectrum.get_example_spectral_response(wavelength), dtype=float)
        sr = np.where(wavelength <= 1200.0, np.maximum(sr, 0.0), 0.0)
    elif response == "flat":
        sr = np.ones_like(wavelength)
    else:
        raise ValueError(f"unknown spectral response {response!r}")
    y = e * sr
    parts = []
    for lo, hi in BAND_EDGES_NM.values():
        inside = (wavelength >= lo) & (wavelength <= hi)
        parts.append(float(_trapezoid(y[inside], wavelength[inside])))
    total = sum(parts)
    return tuple(p / total for p in parts)
