"""Leaves that scatter: per-band transmittance of a canopy of leaves that absorb only part of the light.

Campbell & Norman (1998), *An Introduction to Environmental Biophysics*, 2nd ed., Springer,
ch. 15 ("Radiation in plant canopies"):

Black leaves (absorptivity a = 1)
    A beam crossing foliage of optical depth tau = G * integral of LAD dl keeps
    T_black = exp(-tau) (Beer-Lambert; for a uniform slab of leaf area index L at zenith
    angle theta, tau = K_b L with K_b = G / cos theta; G = 0.5 for a spherical leaf angle
    distribution).

Scattering leaves (ch. 15, "non-black leaves")
    Leaves that absorb a fraction a of the light they intercept and scatter the rest pass,
    beam and scattered together, T_total = exp(-sqrt(a) K_b L): the "sqrt(a) extinction".
    Written per ray of the ray-marched canopy, T_total = T_black ** sqrt(a). Of it the
    unscattered beam is still T_black; the rest, T_total - T_black, is the scattered
    (diffuse) source under the canopy.

Diffuse sky light (ch. 15, "transmission of diffuse radiation")
    tau_d = 2 * integral over 0..pi/2 of T(theta) sin(theta) cos(theta) dtheta, the
    cosine-weighted hemispherical mean of the beam transmittance, with T = exp(-sqrt(a) K_b L)
    for scattering leaves. The ray-marched sky view is that mean over sampled directions.

Clumping (Nilson 1971, Agric. Meteorol. 8, 25-38; Campbell & Norman's clumping factor Omega)
    Leaves grouped into shoots and clusters intercept less than leaves spread at random:
    tau becomes Omega * tau, 0 < Omega <= 1, so every transmittance T becomes T ** Omega.

Bands
    The leaf absorptivity differs by wavelength: leaves absorb most photosynthetically active
    radiation (PAR, 400-700 nm) and scatter most near-infrared (NIR, 700-4000 nm). The
    transmittance is computed per band b with its own absorptivity a_b, and the panel's
    spectral response weights the bands (:mod:`raccoonsim.hardware.spectral`).

With a = 1 and Omega = 1 every function here returns its input: black leaves are the limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def band_exponent(absorptivity: float, clumping_index: float = 1.0) -> float:
    """The exponent p = Omega sqrt(a) that turns the black-leaf transmittance into a band's.

    Campbell & Norman (1998), ch. 15 (sqrt(a) extinction), with the clumping index Omega.

    Parameters
    ----------
    absorptivity : float
        a, the leaves' absorptivity in the band [-], in (0, 1].
    clumping_index : float
        Omega [-], in (0, 1].

    Returns
    -------
    float
        p [-]: T_band = T_black ** p.
    """
    return float(clumping_index) * float(np.sqrt(absorptivity))


def power_transmittance(t_black: np.ndarray, exponent: float) -> np.ndarray:
    """T_black ** exponent, keeping T = 0 (a trunk, the sun down) at 0 even for exponent 0.

    Parameters
    ----------
    t_black : numpy.ndarray
        Black-leaf transmittance exp(-tau) [-].
    exponent : float
        p [-], from :func:`band_exponent` (or the clumping index alone for the unscattered beam).

    Returns
    -------
    numpy.ndarray
        exp(-p tau) [-]; the input itself for p = 1.
    """
    if exponent == 1.0:
        return t_black
    t_black = np.asarray(t_black)
    return np.where(t_black > 0, t_black ** exponent, 0.0)


def slab_beam_transmittance(leaf_area_index: float, elevation_deg, absorptivity: float = 1.0,
                            clumping_index: float = 1.0, g: float = 0.5) -> np.ndarray:
    """Analytic beam + scattered transmittance of a uniform slab of leaves.

    Campbell & Norman (1998), ch. 15: T = exp(-Omega sqrt(a) K_b L),
    K_b = G / sin(elevation) for a spherical-like projection G.

    Parameters
    ----------
    leaf_area_index : float
        L [m2/m2].
    elevation_deg : array-like
        Sun elevation [deg], above 0.
    absorptivity : float
        a [-].
    clumping_index : float
        Omega [-].
    g : float
        G, the leaf projection [-] (0.5 spherical).

    Returns
    -------
    numpy.ndarray
        T [-].
    """
    kb = g / np.sin(np.radians(np.asarray(elevation_deg, dtype=float)))
    return np.exp(-band_exponent(absorptivity, clumping_index) * kb * leaf_area_index)


def slab_diffuse_transmittance(leaf_area_index: float, absorptivity: float = 1.0, clumping_index: float = 1.0,
                               g: float = 0.5) -> float:
    """Analytic transmittance of isotropic sky light through a uniform slab of leaves.

    Campbell & Norman (1998), ch. 15:
    tau_d = 2 integral_0^{pi/2} exp(-Omega sqrt(a) G L / cos(theta)) sin(theta) cos(theta) dtheta,
    by ``scipy.integrate.quad``.

    Parameters
    ----------
    leaf_area_index : float
        L [m2/m2].
    absorptivity : float
        a [-].
    clumping_index : float
        Omega [-].
    g : float
        G [-].

    Returns
    -------
    float
        tau_d [-].
    """
    p = band_exponent(absorptivity, clumping_index)

    def f(theta: float) -> float:
        return 2.0 * np.exp(-p * g * leaf_area_index / np.cos(theta)) * np.sin(theta) * np.cos(theta)

    from scipy import integrate  # here, not at the top: only a scattering canopy needs it (~1 s to import)

    value, _ = integrate.quad(f, 0.0, np.pi / 2.0, limit=200)
    return float(value)


@dataclass(frozen=True)
class LeafOptics:
    """The leaves' optics per band: names, absorptivities and the clumping index.

    ``exponents`` are Omega sqrt(a_b) per band; ``direct_exponent`` is Omega (the unscattered beam).
    """

    bands: tuple[str, ...]
    absorptivity: tuple[float, ...]
    clumping_index: float = 1.0

    @property
    def exponents(self) -> tuple[float, ...]:
        return tuple(band_exponent(a, self.clumping_index) for a in self.absorptivity)

    @property
    def direct_exponent(self) -> float:
        return float(self.clumping_index)

    @property
    def is_black(self) -> bool:
        """Black, unclumped leaves: every band's transmittance is the black-leaf one."""
        return self.clumping_index == 1.0 and all(a == 1.0 for a in self.absorptivity)

    @classmethod
    def from_canopy(cls, canopy) -> "LeafOptics":
        """The optics of the scenario's ``canopy`` section (PAR and NIR)."""
        return cls(bands=("par", "nir"),
                   absorptivity=(float(canopy.leaf_absorptivity_par), float(canopy.leaf_absorptivity_nir)),
                   clumping_index=float(canopy.clumping_index))
