"""The stochastic processes of the cloud model: the hourly Markov chain of sky states and the
two-state (visible / obscured) sun within a broken hour.

Hourly states (clear, broken, overcast) follow a Markov chain whose first state is drawn from
its stationary distribution; within a broken hour the sun is visible and obscured in turn for
exponential dwell times (the two-state model of Morf 2011, Solar Energy 85(7),
doi:10.1016/j.solener.2011.03.018). :class:`raccoonsim.environment.weather.Sky` turns the
states into clear-sky indices.
"""

from __future__ import annotations

import numpy as np


def markov_states(transition: np.ndarray, n: int, rng: np.random.Generator, start: int | None = None) -> np.ndarray:
    """``n`` states of a Markov chain: state k+1 is the first j with u_k < sum_{i<=j} P[s_k, i].

    Parameters
    ----------
    transition : numpy.ndarray
        Transition matrix P (rows sum to 1) [-].
    n : int
        Number of states to draw.
    rng : numpy.random.Generator
        Source of the uniform draws u_k.
    start : int, optional
        The first state; default drawn from the stationary distribution.

    Returns
    -------
    numpy.ndarray
        ``n`` states (int8).
    """
    P = np.asarray(transition, dtype=float)
    cumulative = np.cumsum(P, axis=1)
    cumulative[:, -1] = 1.0
    if start is None:
        start = int(np.searchsorted(np.cumsum(stationary_distribution(P)), rng.random(), side="right"))
    uniforms = rng.random(n)
    out = np.empty(n, dtype=np.int8)
    state = min(start, P.shape[0] - 1)
    for i in range(n):  # a few thousand hourly draws; a loop is clearer than any trick
        out[i] = state
        state = min(int(np.searchsorted(cumulative[state], uniforms[i], side="right")), P.shape[0] - 1)
    return out


def stationary_distribution(transition: np.ndarray) -> np.ndarray:
    """The stationary distribution pi of a Markov chain: pi P = pi, sum(pi) = 1.

    The left eigenvector of P for the eigenvalue nearest 1, normalised.

    Parameters
    ----------
    transition : numpy.ndarray
        Transition matrix P [-].

    Returns
    -------
    numpy.ndarray
        pi [-].
    """
    P = np.asarray(transition, dtype=float)
    w, v = np.linalg.eig(P.T)
    pi = np.real(v[:, np.argmin(np.abs(w - 1.0))])
    return pi / pi.sum()


def sun_visible(n: int, step_s: float, sun_fraction: float, cycle_s: float, rng: np.random.Generator) -> np.ndarray:
    """Two-state (visible / obscured) sun at ``n`` steps (Morf 2011): exponential dwell times with
    means ``f * cycle`` and ``(1 - f) * cycle``; the start is visible with probability ``f``.

    Parameters
    ----------
    n : int
        Number of steps.
    step_s : float
        Step length [s]; a step is visible if its centre falls in a visible dwell.
    sun_fraction : float
        f, the mean fraction of the time the sun is visible [-].
    cycle_s : float
        Mean length of one visible-plus-obscured cycle [s].
    rng : numpy.random.Generator
        Source of the dwell times.

    Returns
    -------
    numpy.ndarray
        ``n`` booleans, True where the sun is visible.
    """
    if sun_fraction >= 1.0:
        return np.ones(n, dtype=bool)
    if sun_fraction <= 0.0:
        return np.zeros(n, dtype=bool)
    means = (sun_fraction * cycle_s, (1.0 - sun_fraction) * cycle_s)
    total = n * step_s
    out = np.zeros(n, dtype=bool)
    t = 0.0
    visible = rng.random() < sun_fraction
    centres = np.arange(n) * step_s + step_s / 2.0
    while t < total:
        dwell = rng.exponential(means[0] if visible else means[1])
        if visible:
            out[(centres >= t) & (centres < t + dwell)] = True
        t += dwell
        visible = not visible
    return out
