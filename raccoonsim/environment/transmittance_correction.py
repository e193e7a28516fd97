"""A measured correction of the canopy's transmittance along the wire: ``canopy.transmittance_correction``.

The stand a scenario draws or reads is never the real one to the leaf. A log of the robot's panel
readings says, segment by segment, how much darker or brighter the wire is than the model's stand;
:mod:`raccoonsim.batch.calibration` fits one factor c_k per wire segment k of length
``canopy.transmittance_correction_segment_m`` from anchor A, and the power field applies it to
everything the canopy lets through at a position x of segment k:

    T'(sun, x) = min(1, c_k T(sun, x))                  beam (and circumsolar) transmittance
    V'_b(x)    = min(1, c_k^p_b V_b(x))                 sky and horizon views through leaves of band b

with T the black-leaf transmittance of the day (its leaf factor applied) and p_b the band's
exponent (:mod:`raccoonsim.environment.leaf_optics`: the band's transmittance is T^p_b, so scaling
T by c scales every direction's T^p_b, and their mean the view, by c^p_b; black leaves have p = 1).
The factor is a correction of what the positions of a segment see, the same for every direction
of the sky: it darkens or brightens a stretch of wire as a denser or thinner foliage overhead
would on average, but it does not move a shadow with the sun (that needs the stand itself).
The clip at 1 keeps a brightened gap no brighter than the open sky. Beer-Lambert's
T = exp(-G LAD L) (Campbell & Norman 1998, ch. 15) makes c a change of the optical depth
G LAD L by -ln c along every path, which is how a factor is read: c = 0.5 is 0.69 more optical
depth (about 1.4 m2/m2 of leaf area at G = 0.5) over that segment.
"""

from __future__ import annotations

import numpy as np


def n_segments(length_m: float, segment_m: float) -> int:
    """The number of segments of ``segment_m`` that cover a wire of ``length_m`` (the last may be shorter).

    Parameters
    ----------
    length_m : float
        The wire's length [m].
    segment_m : float
        A segment's length [m].

    Returns
    -------
    int
        ceil(length_m / segment_m), a ratio within 1e-9 of an integer counting as it.
    """
    return max(1, int(np.ceil(length_m / segment_m - 1e-9)))


def segment_index(position_m: np.ndarray, segment_m: float, count: int) -> np.ndarray:
    """The segment each position lies in: floor(x / segment_m), the wire's end in the last.

    Parameters
    ----------
    position_m : numpy.ndarray
        Positions along the wire from anchor A [m].
    segment_m : float
        A segment's length [m].
    count : int
        The number of segments.

    Returns
    -------
    numpy.ndarray
        Integer segment indices, 0 to ``count - 1``.
    """
    k = np.floor(np.asarray(position_m, dtype=float) / segment_m + 1e-9).astype(np.int64)
    return np.clip(k, 0, count - 1)


def factors_at(factors: np.ndarray, segment_m: float, position_m: np.ndarray) -> np.ndarray:
    """The correction factor c at each position: its segment's (piecewise constant along the wire).

    Parameters
    ----------
    factors : numpy.ndarray
        (n_segments,) factors c_k [-].
    segment_m : float
        A segment's length [m].
    position_m : numpy.ndarray
        Positions along the wire [m].

    Returns
    -------
    numpy.ndarray
        c at each position [-].
    """
    c = np.asarray(factors, dtype=float)
    return c[segment_index(position_m, segment_m, c.size)]


def corrected(transmittance: np.ndarray, factor: np.ndarray, exponent: float = 1.0) -> np.ndarray:
    """A transmittance (or a view) corrected by the factor: min(1, c^p T) (module doc).

    Parameters
    ----------
    transmittance : numpy.ndarray
        T (or V_b), positions along the last axis [-].
    factor : numpy.ndarray
        c at each position (broadcast along the last axis) [-].
    exponent : float
        p: 1 for the black-leaf transmittance and views, the band's exponent for a band's views.

    Returns
    -------
    numpy.ndarray
        The corrected transmittance, in 0 to 1 [-].
    """
    c = np.asarray(factor, dtype=float)
    scale = c if exponent == 1.0 else c ** exponent
    return np.minimum(np.asarray(transmittance, dtype=float) * scale, 1.0)
