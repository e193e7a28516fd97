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
    ``sam_desoto``: the cover as NREL's SAM and PVWatts v8 compute it (the SAM Simulation Core,
    ``calculateIrradianceThroughCoverDeSoto`` in ``shared/lib_pv_incidence_modifier.cpp``; De
    Soto et al. 2006 after Duffie & Beckman ch. 5): the same Fresnel-and-absorption transmittance
    (:func:`cover_transmittance`), but every component is divided by one reference, the
    transmittance at normal incidence of the anti-reflective layer times that of bare glass
    entered from air, and capped at 1; the diffuse light crosses bare glass at Brandemuehl &
    Beckman's equivalent angles. With a coating the reference counts the layer's reflection
    without its index matching, so the beam's modifier is 1 up to about 60 deg and the sky's is
    0.964 on a horizontal panel (bare glass: 0.948); without one it is the ``physical`` model at
    1 deg with equivalent angles. Circumsolar and horizon light count as sky diffuse, as in SAM.
    ``none``: 1.

    Diffuse light from the sky or the ground (``panel.iam_diffuse``): ``marion`` integrates the
    IAM over the directions it comes from, weighted by cos(aoi): ``pvlib.iam.marion_integrate``
    (Marion 2017, Solar Energy 147, doi:10.1016/j.solener.2017.03.027); ``equivalent_angle``
    takes the IAM at the single angle that transmits as much of isotropic light as the
    integral does for a cover of glass (Brandemuehl & Beckman 1980, Solar Energy 24(5), 511-513;
    Duffie & Beckman, Solar Engineering of Thermal Processes, 4th ed. 2013, sec. 5.4, eqs.
    5.4.1-5.4.2):

        theta_sky = 59.7 - 0.1388 beta + 0.001497 beta^2,
        theta_ground = 90 - 0.5788 beta + 0.002693 beta^2   [deg, beta the tilt in deg];

    the horizon band takes the sky's angle (SAM gives all of the sky's diffuse light one).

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


#: Duffie & Beckman's cover glass: extinction coefficient K [1/m] and thickness L [m] (pvlib.iam.physical's
#: defaults); SAM's anti-reflective layer: the same K, a hundredth of the glass's thickness
GLASS_K_PER_M, GLASS_L_M, AR_L_M = 4.0, 0.002, 0.002 * 0.01


def equivalent_angles_deg(tilt_deg: float) -> tuple[float, float]:
    """Brandemuehl & Beckman's equivalent angles of incidence of isotropic sky and ground light.

    theta_sky = 59.7 - 0.1388 beta + 0.001497 beta^2 and theta_ground = 90 - 0.5788 beta +
    0.002693 beta^2 [deg] (Duffie & Beckman 2013, eqs. 5.4.1-5.4.2; Brandemuehl & Beckman 1980,
    Solar Energy 24(5), 511-513).

    Parameters
    ----------
    tilt_deg : float
        beta, the panel's tilt [deg].

    Returns
    -------
    tuple of float
        (theta_sky, theta_ground) [deg].
    """
    b = float(tilt_deg)
    return 59.7 - 0.1388 * b + 0.001497 * b * b, 90.0 - 0.5788 * b + 0.002693 * b * b


def cover_transmittance(theta_deg, n_cover: float, n_incoming: float = 1.0, k_per_m: float = GLASS_K_PER_M,
                        thickness_m: float = GLASS_L_M) -> tuple[np.ndarray, np.ndarray]:
    """Transmittance of a cover layer for unpolarised light, and the angle of refraction.

    theta_r = arcsin(n_1 / n sin theta) (Snell), reflection loss the mean of Fresnel's two
    polarisations, r = 1/2 [sin^2(theta_r - theta) / sin^2(theta_r + theta) + tan^2(theta_r -
    theta) / tan^2(theta_r + theta)], absorption exp(-K L / cos theta_r) (Bouguer):

        tau(theta) = (1 - r) exp(-K L / cos theta_r)

    Duffie & Beckman (2013) secs. 5.1-5.3; De Soto et al. (2006),
    doi:10.1016/j.solener.2005.06.010 (0 < theta < 90 deg).

    Parameters
    ----------
    theta_deg : array-like
        Angle of incidence [deg], in (0, 90).
    n_cover : float
        Refractive index of the layer [-].
    n_incoming : float
        Refractive index of the medium the light comes from [-].
    k_per_m, thickness_m : float
        K [1/m] and L [m] of the layer.

    Returns
    -------
    tau, theta_r : numpy.ndarray
        Transmittance [-] and angle of refraction [deg].
    """
    t1 = np.radians(np.asarray(theta_deg, dtype=float))
    t2 = np.arcsin(n_incoming / n_cover * np.sin(t1))
    r = 0.5 * (np.sin(t2 - t1) ** 2 / np.sin(t2 + t1) ** 2 + np.tan(t2 - t1) ** 2 / np.tan(t2 + t1) ** 2)
    return (1.0 - r) * np.exp(-k_per_m * thickness_m / np.cos(t2)), np.degrees(t2)


def _sam_cover_tau(theta_deg, refractive_index: float, ar_refractive_index: float | None) -> np.ndarray:
    """SAM's transmittance of the (coated) cover at ``theta_deg``: the layer, then the glass."""
    if ar_refractive_index is None:
        return cover_transmittance(theta_deg, refractive_index)[0]
    tau_ar, theta_glass = cover_transmittance(theta_deg, ar_refractive_index, 1.0, GLASS_K_PER_M, AR_L_M)
    return tau_ar * cover_transmittance(theta_glass, refractive_index, ar_refractive_index)[0]


def _sam_reference(refractive_index: float, ar_refractive_index: float | None) -> float:
    """SAM's normal-incidence reference (at 1 deg): the layer's transmittance times bare glass's from air."""
    if ar_refractive_index is None:
        return float(cover_transmittance(1.0, refractive_index)[0])
    tau_ar, theta_glass = cover_transmittance(1.0, ar_refractive_index, 1.0, GLASS_K_PER_M, AR_L_M)
    return float(tau_ar * cover_transmittance(theta_glass, refractive_index, 1.0)[0])


def sam_desoto_iam(aoi_deg, refractive_index: float = 1.526, ar_refractive_index: float | None = None) -> np.ndarray:
    """The beam IAM of SAM's (and PVWatts v8's) De Soto cover (see the module doc).

    IAM(theta) = min(1, tau_c(theta) / tau_ref), tau_c the transmittance of the anti-reflective
    layer (n_ar, K, L / 100) and then of the glass (n, K, L) entered from the layer
    (:func:`cover_transmittance`), tau_ref = tau_ar(1 deg) tau_glass(1 deg, from air); theta
    held within [1, 89] deg. SAM Simulation Core, ``calculateIrradianceThroughCoverDeSoto``
    (``shared/lib_pv_incidence_modifier.cpp``); De Soto et al. (2006).

    Parameters
    ----------
    aoi_deg : array-like
        Angle of incidence [deg].
    refractive_index : float
        n of the glass [-].
    ar_refractive_index : float or None
        n of the anti-reflective layer [-]; None: bare glass.

    Returns
    -------
    numpy.ndarray
        IAM [-].
    """
    theta = np.clip(np.asarray(aoi_deg, dtype=float), 1.0, 89.0)
    tau = _sam_cover_tau(theta, refractive_index, ar_refractive_index)
    return np.minimum(tau / _sam_reference(refractive_index, ar_refractive_index), 1.0)


def sam_desoto_diffuse_iam(tilt_deg: float, refractive_index: float = 1.526,
                           ar_refractive_index: float | None = None) -> tuple[float, float]:
    """The sky's and the ground's IAM of SAM's De Soto cover: bare glass at the equivalent angles.

    IAM_d = min(1, tau_glass(theta_d) / tau_ref) with theta_d from :func:`equivalent_angles_deg`
    and tau_ref as in :func:`sam_desoto_iam` (SAM Simulation Core,
    ``calculateIrradianceThroughCoverDeSoto``).

    Parameters
    ----------
    tilt_deg : float
        The panel's tilt [deg].
    refractive_index, ar_refractive_index : float
        As :func:`sam_desoto_iam`.

    Returns
    -------
    tuple of float
        (sky, ground) IAM [-].
    """
    reference = _sam_reference(refractive_index, ar_refractive_index)
    return tuple(min(float(cover_transmittance(theta, refractive_index)[0]) / reference, 1.0)
                 for theta in equivalent_angles_deg(tilt_deg))  # type: ignore[return-value]


def circumsolar_as_diffuse(model: str) -> bool:
    """Whether the cover model gives circumsolar light the sky's IAM (SAM's) rather than the beam's."""
    return model == "sam_desoto"


def iam_function(model: str, refractive_index: float = 1.526, ar_refractive_index: float | None = None,
                 martin_ruiz_a_r: float = 0.16):
    """The IAM as a function of the angle of incidence [deg], or None for ``none``.

    Parameters
    ----------
    model : str
        ``physical``, ``martin_ruiz``, ``sam_desoto`` or ``none``.
    refractive_index : float
        n of the glass cover [-] (``physical``, ``sam_desoto``).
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
    if model == "sam_desoto":
        return functools.partial(sam_desoto_iam, refractive_index=refractive_index,
                                 ar_refractive_index=ar_refractive_index)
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
                        martin_ruiz_a_r: float, tilt_deg: float, method: str) -> tuple[float, float, float]:
    if model == "none":
        return 1.0, 1.0, 1.0
    if method not in ("marion", "equivalent_angle"):
        raise ValueError(f"unknown diffuse IAM method {method!r}")
    import logging

    from ..cache import cached_arrays, package_version

    def compute() -> dict[str, np.ndarray]:
        import pvlib

        iam = iam_function(model, refractive_index, ar_refractive_index, martin_ruiz_a_r)
        if model == "sam_desoto":
            sky, ground = sam_desoto_diffuse_iam(tilt_deg, refractive_index, ar_refractive_index)
            values = (sky, sky, ground)
        elif method == "equivalent_angle":
            sky, ground = (float(np.clip(np.asarray(iam(a), dtype=float), 0.0, 1.0))
                           for a in equivalent_angles_deg(tilt_deg))
            values = (sky, sky, ground)
        else:
            # a horizontal panel sees no ground: pvlib returns 0 there, the value multiplies zero light
            values = tuple(float(np.asarray(pvlib.iam.marion_integrate(iam, tilt_deg, region)))
                           for region in ("sky", "horizon", "ground"))
        return {"iam": np.array(values, dtype=float)}

    # cached on disk too: pvlib's integration costs its import (~1.5 s) in every run
    key = ["diffuse_iam", model, refractive_index, ar_refractive_index, martin_ruiz_a_r, tilt_deg, method,
           package_version("pvlib")]
    out = cached_arrays("diffuse-iam", key, ("iam",), compute, logging.getLogger(__name__))["iam"]
    return tuple(float(v) for v in out)  # type: ignore[return-value]


def diffuse_iam(model: str, tilt_deg: float, refractive_index: float = 1.526,
                ar_refractive_index: float | None = None, martin_ruiz_a_r: float = 0.16,
                method: str = "marion") -> tuple[float, float, float]:
    """The IAM of isotropic diffuse light from the sky, the horizon band and the ground.

    ``marion``: Marion (2017), doi:10.1016/j.solener.2017.03.027, via ``pvlib.iam.marion_integrate``;
    ``equivalent_angle``: the IAM at :func:`equivalent_angles_deg` (the horizon band at the sky's).
    ``sam_desoto`` covers always take :func:`sam_desoto_diffuse_iam`.

    Parameters
    ----------
    model : str
        ``physical``, ``martin_ruiz`` or ``none`` (then all three are 1).
    tilt_deg : float
        The panel's tilt [deg].
    refractive_index, ar_refractive_index, martin_ruiz_a_r : float
        As :func:`iam_function`.
    method : str
        ``marion`` or ``equivalent_angle`` (``panel.iam_diffuse``).

    Returns
    -------
    tuple of float
        (sky, horizon, ground) IAM [-].
    """
    return _diffuse_iam_cached(model, float(refractive_index),
                               None if ar_refractive_index is None else float(ar_refractive_index),
                               float(martin_ruiz_a_r), float(tilt_deg), str(method))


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
