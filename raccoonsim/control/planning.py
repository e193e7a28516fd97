"""The day's plan by dynamic programming over positions and epochs (the oracle's and shade_map's)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class Plan:
    """A day's plan: its value [J], its moves, and the grid it was planned on."""

    value_j: float  # harvest minus move energy over the horizon, as the DP models it
    moves: list[tuple[float, float]]  # (start time [s, the day's origin], target [m])
    positions_m: np.ndarray
    epochs_s: np.ndarray
    horizon_s: float  # the plan's end [s, the day's origin]


def interp_cols(h_w: np.ndarray, dx_m: float, rows: np.ndarray, x_m: np.ndarray) -> np.ndarray:
    """h_w[rows, x] with linear interpolation between evenly spaced columns (clamped).

    Parameters
    ----------
    h_w : numpy.ndarray
        (n_rows, n_columns) field [W], column c at position c * dx_m.
    dx_m : float
        The columns' spacing [m].
    rows : numpy.ndarray
        Row indices, broadcast with ``x_m``.
    x_m : numpy.ndarray
        Positions [m].

    Returns
    -------
    numpy.ndarray
        The interpolated field [W].
    """
    n = h_w.shape[1] - 1
    u = np.clip(np.asarray(x_m, dtype=float) / dx_m, 0.0, n)
    j = np.minimum(np.floor(u).astype(int), max(n - 1, 0))
    f = u - j
    j1 = np.minimum(j + 1, n)
    return h_w[rows, j] * (1.0 - f) + h_w[rows, j1] * f


def plan_day(harvest_w: np.ndarray, step_s: float, dx_m: float, t0_s: float, t_end_s: float, x0_m: float,
             grid_m: np.ndarray, epoch_s: float, move_cost: Callable[[float, float], tuple[float, float]]) -> Plan:
    """The best plan of moves from ``x0_m`` at ``t0_s`` to the horizon ``t_end_s``, by dynamic programming.

    Model. ``harvest_w[r, c]`` is the harvested power [W] over row r (times [r, r+1) * step_s
    from the day's origin) at field column c (positions c * dx_m); it is interpolated linearly
    between columns and counts as zero from ``t_end_s`` on. The robot may start a move only at the
    decision epochs tau_k = t0 + k * epoch_s (k < K = ceil((t_end - t0) / epoch_s)), from one
    plan position (``grid_m`` and ``x0_m``) to another; a move i -> j takes d_ij and costs
    E_ij (``move_cost``), then the robot holds x_j until the next epoch at or after its
    arrival, tau_{k + o_ij} with o_ij = max(1, ceil(d_ij / epoch_s)). The value of that
    transition is

        G(k, i, j) = [harvest along the path during the move] + [harvest at x_j from
                     tau_k + d_ij to tau_{k + o_ij}] - E_ij,

    the path's harvest taken at the midpoint of each step_s slice of the move (position
    linear in time, the row holding that instant). Bellman: V_K = 0 (and 0 past K), and
    V_k(i) = max_j G(k, i, j) + V_{k + o_ij}(j); the plan follows the argmax from (0, x0).
    Cost: K * n^2 for n positions (288 epochs x 31 positions: 0.3 M transitions a day).

    Why an upper bound, up to the grid's resolution. Every policy's trajectory is a sequence
    of moves and holds at cruise speed; rounding its move starts to the epochs and its stops
    to the plan positions gives a plan in this DP's set, whose value differs from the
    trajectory's by at most what the field changes within an epoch and a grid spacing. The DP
    maximises over all such plans with the true field, so no causal policy (which knows
    less) nets more, up to that rounding, the midpoint rule above and the MPPT's settling
    after a move (50 ms, ignored).

    What it ignores. The battery: a full pack curtails the harvest (the charger stops), and a
    pack near empty may refuse a move (brownout, motor stop), which the plan does not foresee;
    ``raccoonsim compare`` therefore scores the harvest with the curtailment added back, which
    is what this DP maximises. ``move_cost`` gives the motor's energy at its rail, as
    ``net_wh`` counts it. The logic load is the same wherever the robot sits, so it does not
    enter the optimisation.
    """
    grid = np.asarray(grid_m, dtype=float)
    P = np.unique(np.concatenate([grid, [float(x0_m)]]))
    n = P.size
    i0 = int(np.argmin(np.abs(P - x0_m)))
    K = max(0, math.ceil((t_end_s - t0_s) / epoch_s - 1e-9))
    duration = np.zeros((n, n))
    energy = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if i != j:
                duration[i, j], energy[i, j] = move_cost(float(P[i]), float(P[j]))
    epochs_taken = np.maximum(1, np.ceil(duration / epoch_s - 1e-9).astype(int))
    tau = t0_s + epoch_s * np.arange(K + int(epochs_taken.max()) + 1)
    # rows up to the last instant any transition reaches; times are clipped to the horizon
    n_rows = int(math.ceil(tau[-1] / step_s)) + 2
    harvest = np.zeros((n_rows, harvest_w.shape[1]))
    rows_given = min(harvest_w.shape[0], n_rows)
    harvest[:rows_given] = harvest_w[:rows_given]
    rows_all = np.arange(n_rows)
    # cumulative energy at each plan position: C[r, i] = integral from 0 to r * step_s
    harvest_at = interp_cols(harvest, dx_m, rows_all[:, None], P[None, :])  # (n_rows, n)
    cumulative = np.vstack([np.zeros((1, n)), np.cumsum(harvest_at * step_s, axis=0)])

    def cumulative_at(t_s: np.ndarray, i) -> np.ndarray:
        t_s = np.minimum(t_s, t_end_s)
        r = np.clip(np.floor(t_s / step_s).astype(int), 0, n_rows - 1)
        return cumulative[r, i] + (t_s - r * step_s) * harvest_at[r, i]

    tk = tau[:K]
    # vectorised over (k, i, j) for the holds and over (k, j, slice) per origin i for the paths
    # (a loop over pairs costs 0.25 s a plan; shade_map replans several times a day)
    j_index = np.arange(n)[None, None, :]
    arrival_s = tk[:, None, None] + duration[None]
    next_epoch_s = tau[np.arange(K)[:, None, None] + epochs_taken[None]]
    hold = cumulative_at(next_epoch_s, j_index) - cumulative_at(arrival_s, j_index)
    G = hold - energy[None]
    m_max = max(1, int(np.ceil(duration.max() / step_s - 1e-9)))
    slice_start = step_s * np.arange(m_max)
    n_col = harvest.shape[1] - 1
    h_flat = harvest.ravel()
    # with epochs a whole number of rows apart, floor((tau_k + mid) / step) is the first epoch's
    # row plus k times that number (up to round-epochs_taken when t0 + mid falls within ~1e-12 of a row's
    # edge, where either row is the midpoint rule's)
    ratio = epoch_s / step_s
    rows_per_epoch = t0_s >= 0.0 and abs(ratio - round(ratio)) < 1e-9
    k_shift = (np.arange(K) * int(round(ratio)) * harvest.shape[1])[:, None, None]
    for i in range(n):
        d = duration[i]  # (n,): 0 for j == i, whose slices all get zero width
        slice_end = np.minimum(slice_start[None, :] + step_s, d[:, None])
        width = np.maximum(slice_end - slice_start[None, :], 0.0)
        mid = (slice_start[None, :] + slice_end) / 2.0
        fraction = np.divide(mid, d[:, None], out=np.zeros_like(mid), where=d[:, None] > 0)
        x = P[i] + (P - P[i])[:, None] * np.clip(fraction, 0.0, 1.0)
        # the columns and weights of interp_cols, per (j, slice): they do not depend on the epoch
        u = np.clip(x / dx_m, 0.0, n_col)
        c0 = np.minimum(np.floor(u).astype(int), max(n_col - 1, 0))
        f = u - c0
        c1 = np.minimum(c0 + 1, n_col)
        if rows_per_epoch:  # the epochs a whole number of rows apart: a row is the first epoch's, shifted
            idx0 = (np.floor((t0_s + mid) / step_s).astype(int) * harvest.shape[1] + c0)[None] + k_shift
            p_mid = h_flat[idx0] * (1.0 - f) + h_flat[idx0 + (c1 - c0)] * f
        else:
            t_mid = tk[:, None, None] + mid[None]
            base = np.clip(np.floor(t_mid / step_s).astype(int), 0, n_rows - 1) * harvest.shape[1]
            p_mid = h_flat[base + c0] * (1.0 - f) + h_flat[base + c1] * f
        late = tk + mid.max() >= t_end_s  # the epochs whose paths may run past the horizon
        if late.any():
            p_mid[late] = np.where(tk[late, None, None] + mid[None] < t_end_s, p_mid[late], 0.0)
        p_mid *= width
        G[:, i, :] += p_mid.sum(axis=2)
    V = np.zeros((K + int(epochs_taken.max()) + 1, n))
    A = np.zeros((K, n), dtype=int)
    jj = np.broadcast_to(np.arange(n), (n, n))
    for k in range(K - 1, -1, -1):
        candidates = G[k] + V[k + epochs_taken, jj]
        A[k] = np.argmax(candidates, axis=1)
        V[k] = candidates[np.arange(n), A[k]]
    moves = []
    k, i = 0, i0
    while k < K:
        j = int(A[k, i])
        if j != i:
            moves.append((float(tau[k]), float(P[j])))
        k += int(epochs_taken[i, j])
        i = j
    return Plan(float(V[0, i0]) if K > 0 else 0.0, moves, P, tau[:K], float(t_end_s))
