"""Policies beyond the paper: a periodic sweep of the wire, the oracle bound, and shade_map.

Like the paper's STS (:mod:`raccoonsim.sts`) each is a generator of Measure / Move / Wait
commands that never touches SimPy; they are registered in ``sts.POLICIES``.

``periodic_sweep``
    Wakes, measures P0; at night (P0 <= ``power_threshold_w``) it sleeps and wakes again after
    ``check_period_s``. In the light it sweeps: one move to the nearer end of the wire, then
    steps of at most ``sweep_step_m`` to the far end, each a move, a wait of ``wait_s`` (the
    MPPT) and a reading; it parks at the position of the highest reading it took (P0 included,
    the first of equal ones) and stays there ``sweep_period_s`` before waking again. The
    readings of a sweep are minutes apart (a 30 m wire takes ~45 min at 1 m/min), so the
    best point is the best of readings taken at different times, not the best point now.

``oracle``
    Knows the true power field of the day ahead (a read-only :class:`World` handle the engine
    gives it, and to no other policy) and plans the day by dynamic programming; see
    :func:`plan_day`. Its net energy is an upper bound for every other policy up to the
    grid's resolution and within the assumptions stated there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .scenario import Policy as PolicyParams
from . import sts as _sts
from .sts import Move, PolicyGen, State, Wait, _Base


@dataclass(frozen=True)
class World:
    """What the oracle may read of the simulated world (never write).

    now_s        the simulated clock [s since the run's start]
    day_field    the :class:`raccoonsim.field.DayField` of the day holding time ``t_s``
    harvest_w    settled tracked panel power [W] for available MPP power [W] (arrays)
    move_cost    (x0_m, x1_m) -> (duration_s, energy_j at the motor rail) of a move
    """

    now_s: Callable[[], float]
    day_field: Callable[[float], object]
    harvest_w: Callable[[np.ndarray], np.ndarray]
    move_cost: Callable[[float, float], tuple[float, float]]


# ---- periodic sweep ------------------------------------------------------------------------
class PeriodicSweep(_Base):
    """Sweep the whole wire every ``sweep_period_s``, park at the best reading; see the module docstring."""

    def __init__(self, params: PolicyParams, length_m: float, start_m: float):
        super().__init__(params, length_m, start_m)
        self.sweeps = 0

    def _reading_at(self, target_m: float):
        yield from self._move(target_m)
        yield Wait(self.p.wait_s)
        p = yield from self._measure()
        return p

    def sweep(self, p0_w: float):
        self.state = State.SWEEP
        self.sweeps += 1
        L = self.length_m
        readings = [(self.position_m, p0_w)]
        self._record("sweep_start", p0_w)
        near = 0.0 if self.position_m <= L / 2.0 else L
        far = L - near
        if abs(self.position_m - near) > 1e-9:
            readings.append((near, (yield from self._reading_at(near))))
        n = max(1, math.ceil(L / self.p.sweep_step_m - 1e-9))
        for target in np.linspace(near, far, n + 1)[1:]:
            p = yield from self._reading_at(float(target))
            readings.append((self.position_m, p))
            self._record("sweep_reading", p)
        x_best, g_best = max(readings, key=lambda r: r[1])  # max keeps the first of equal readings
        self.g_best_w, self.x_best_m = g_best, x_best
        self.state = State.RETURN
        if abs(self.position_m - x_best) > 1e-9:
            yield from self._move(x_best)
        self._record("parked", math.nan)
        self.state = State.HOLD

    def run(self) -> PolicyGen:
        while True:
            p0 = yield from self._measure()
            if p0 <= self.p.power_threshold_w:
                self.state = State.SLEEP
                self._record("sleep", p0)
                yield Wait(self.p.check_period_s)
                continue
            yield from self.sweep(p0)
            yield Wait(self.p.sweep_period_s)


# ---- the oracle ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Plan:
    value_j: float  # harvest minus move energy over the horizon, as the DP models it
    moves: list[tuple[float, float]]  # (start time [s, the day's origin], target [m])
    positions_m: np.ndarray
    epochs_s: np.ndarray
    horizon_s: float  # the plan's end [s, the day's origin]


def _interp_cols(h_w: np.ndarray, dx_m: float, rows: np.ndarray, x_m: np.ndarray) -> np.ndarray:
    """h_w[rows, x] with linear interpolation between evenly spaced columns (clamped)."""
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
    dur = np.zeros((n, n))
    energy = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if i != j:
                dur[i, j], energy[i, j] = move_cost(float(P[i]), float(P[j]))
    off = np.maximum(1, np.ceil(dur / epoch_s - 1e-9).astype(int))
    tau = t0_s + epoch_s * np.arange(K + int(off.max()) + 1)
    # rows up to the last instant any transition reaches; times are clipped to the horizon
    n_rows = int(math.ceil(tau[-1] / step_s)) + 2
    h = np.zeros((n_rows, harvest_w.shape[1]))
    r_end = min(harvest_w.shape[0], n_rows)
    h[:r_end] = harvest_w[:r_end]
    rows_all = np.arange(n_rows)
    # cumulative energy at each plan position: C[r, i] = integral from 0 to r * step_s
    hp = _interp_cols(h, dx_m, rows_all[:, None], P[None, :])  # (n_rows, n)
    cum = np.vstack([np.zeros((1, n)), np.cumsum(hp * step_s, axis=0)])

    def cum_at(t_s: np.ndarray, i) -> np.ndarray:
        t_s = np.minimum(t_s, t_end_s)
        r = np.clip(np.floor(t_s / step_s).astype(int), 0, n_rows - 1)
        return cum[r, i] + (t_s - r * step_s) * hp[r, i]

    tk = tau[:K]
    # vectorised over (k, i, j) for the holds and over (k, j, slice) per origin i for the paths
    # (a loop over pairs cost 0.25 s a plan; shade_map replans several times a day)
    jj3 = np.arange(n)[None, None, :]
    t_arr = tk[:, None, None] + dur[None]
    hold = cum_at(tau[np.arange(K)[:, None, None] + off[None]], jj3) - cum_at(t_arr, jj3)
    G = hold - energy[None]
    m_max = max(1, int(np.ceil(dur.max() / step_s - 1e-9)))
    lo = step_s * np.arange(m_max)
    n_col = h.shape[1] - 1
    h_flat = h.ravel()
    # with epochs a whole number of rows apart, floor((tau_k + mid) / step) is the first epoch's
    # row plus k times that number (up to round-off when t0 + mid falls within ~1e-12 of a row's
    # edge, where either row is the midpoint rule's)
    ratio = epoch_s / step_s
    rows_per_epoch = t0_s >= 0.0 and abs(ratio - round(ratio)) < 1e-9
    k_shift = (np.arange(K) * int(round(ratio)) * h.shape[1])[:, None, None]
    for i in range(n):
        d = dur[i]  # (n,): 0 for j == i, whose slices all get zero width
        hi = np.minimum(lo[None, :] + step_s, d[:, None])
        w = np.maximum(hi - lo[None, :], 0.0)
        mid = (lo[None, :] + hi) / 2.0
        frac = np.divide(mid, d[:, None], out=np.zeros_like(mid), where=d[:, None] > 0)
        x = P[i] + (P - P[i])[:, None] * np.clip(frac, 0.0, 1.0)
        # the columns and weights of _interp_cols, per (j, slice): they do not depend on the epoch
        u = np.clip(x / dx_m, 0.0, n_col)
        c0 = np.minimum(np.floor(u).astype(int), max(n_col - 1, 0))
        f = u - c0
        c1 = np.minimum(c0 + 1, n_col)
        if rows_per_epoch:  # the epochs a whole number of rows apart: a row is the first epoch's, shifted
            idx0 = (np.floor((t0_s + mid) / step_s).astype(int) * h.shape[1] + c0)[None] + k_shift
            p_mid = h_flat[idx0] * (1.0 - f) + h_flat[idx0 + (c1 - c0)] * f
        else:
            t_mid = tk[:, None, None] + mid[None]
            base = np.clip(np.floor(t_mid / step_s).astype(int), 0, n_rows - 1) * h.shape[1]
            p_mid = h_flat[base + c0] * (1.0 - f) + h_flat[base + c1] * f
        late = tk + mid.max() >= t_end_s  # the epochs whose paths may run past the horizon
        if late.any():
            p_mid[late] = np.where(tk[late, None, None] + mid[None] < t_end_s, p_mid[late], 0.0)
        p_mid *= w
        G[:, i, :] += p_mid.sum(axis=2)
    V = np.zeros((K + int(off.max()) + 1, n))
    A = np.zeros((K, n), dtype=int)
    jj = np.broadcast_to(np.arange(n), (n, n))
    for k in range(K - 1, -1, -1):
        cand = G[k] + V[k + off, jj]
        A[k] = np.argmax(cand, axis=1)
        V[k] = cand[np.arange(n), A[k]]
    moves = []
    k, i = 0, i0
    while k < K:
        j = int(A[k, i])
        if j != i:
            moves.append((float(tau[k]), float(P[j])))
        k += int(off[i, j])
        i = j
    return Plan(float(V[0, i0]) if K > 0 else 0.0, moves, P, tau[:K], float(t_end_s))


class Oracle(_Base):
    """Knows the day's true field; plans it with :func:`plan_day` at its first wake of each day.

    An upper bound for scoring the other policies, not a robot one could build. It replans
    at the first wake of every day (and after a reboot) from the current time to the day's
    end, then executes: at each planned move's epoch it takes a reading (for the record) and
    moves; between moves it waits. The plan's positions are every ``oracle_position_step_m``
    along the wire (and the current position), its epochs every ``oracle_epoch_s``.
    """

    needs_world = True

    def __init__(self, params: PolicyParams, length_m: float, start_m: float, world: World):
        super().__init__(params, length_m, start_m)
        self.world = world
        n = max(1, math.ceil(self.length_m / params.oracle_position_step_m - 1e-9))
        self.grid_m = np.linspace(0.0, self.length_m, n + 1)
        self._costs: dict[tuple[float, float], tuple[float, float]] = {}
        self.plans: list[Plan] = []

    def _cost(self, x0: float, x1: float) -> tuple[float, float]:
        key = (x0, x1)
        if key not in self._costs:
            self._costs[key] = self.world.move_cost(x0, x1)
        return self._costs[key]

    def plan(self) -> tuple[Plan, float]:
        now = self.world.now_s()
        fd = self.world.day_field(now)
        pos = np.asarray(fd.positions_m)
        dx = float(pos[-1] - pos[0]) / (pos.size - 1)
        h = np.asarray(self.world.harvest_w(np.asarray(fd.pv_mpp_w)), dtype=float)
        t_end = fd.t0_s + fd.n_steps * fd.step_s
        plan = plan_day(h, fd.step_s, dx, now - fd.t0_s, t_end - fd.t0_s, self.position_m, self.grid_m,
                        self.p.oracle_epoch_s, self._cost)
        self.plans.append(plan)
        return plan, fd.t0_s

    def _wait_until(self, t_s: float):
        dt = t_s - self.world.now_s()
        if dt > 1e-9:
            yield Wait(dt)

    def run(self) -> PolicyGen:
        while True:
            plan, origin = self.plan()
            self.state = State.HOLD
            self.g_best_w = plan.value_j / 3600.0  # the plan's value [Wh] in the G_best column
            self._record("plan", math.nan)
            for t_s, target in plan.moves:
                yield from self._wait_until(origin + t_s)
                p = yield from self._measure()
                self.state = State.MOVE
                self.x_best_m = target
                self._record("move", p)
                yield from self._move(target)
                self.state = State.HOLD
            horizon = origin + plan.horizon_s
            if horizon <= self.world.now_s() + 1e-6:  # past the run's last day: nothing left to plan
                yield Wait(self.p.check_period_s)
                continue
            yield from self._wait_until(horizon)


# ---- shade_map ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Clock:
    """What the robot itself knows: its clock, its site's computed sun and its own motor.

    now_s      the simulated clock [s since the run's start]
    sun_deg    t_s -> (azimuth_deg, elevation_deg) of the sun, computed (not measured)
    move_cost  (x0_m, x1_m) -> (duration_s, energy_j at the motor rail) of a move: the robot's
               own motor model, the same one the oracle plans with
    """

    now_s: Callable[[], float]
    sun_deg: Callable[[float], tuple[float, float]]
    move_cost: Callable[[float, float], tuple[float, float]] | None = None


def clear_sky_ghi_w_m2(elevation_deg):
    """Haurwitz's clear-sky global horizontal irradiance [W/m2] for a solar elevation [deg].

    GHI = 1098 cos(z) exp(-0.059 / cos(z)), z the zenith angle, 0 with the sun below the
    horizon (Haurwitz 1945; the form pvlib.clearsky.haurwitz implements). Written out here
    because pvlib's function takes a pandas Series (about 1 ms a call) and the policy calls it
    for one number at a time; a test pins it to pvlib's.
    """
    cz = np.sin(np.radians(np.asarray(elevation_deg, dtype=float)))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ghi = 1098.0 * cz * np.exp(-0.059 / cz)
    return np.where(cz > 0.0, ghi, 0.0)


def clear_sky_divisor(ghi_w_m2, floor_w_m2: float):
    """What shade_map divides a reading by to map it, and multiplies a prediction by: the
    clear-sky GHI floored at ``floor_w_m2`` (below it a reading's ratio is mostly noise), 0 with
    the sun down (nothing is mapped then, and 0 is predicted)."""
    ghi = np.asarray(ghi_w_m2, dtype=float)
    return np.where(ghi > 0.0, np.maximum(ghi, floor_w_m2), 0.0)


def predict_map(val: np.ndarray, tod_s: np.ndarray, row_s: float) -> np.ndarray:
    """The learnt map as a field: rows every ``row_s`` over a day, a column per plan position.

    ``val[k, g]`` is the latest value in time-of-day slot k at position g (NaN where none; shade_map
    keeps readings over the clear-sky GHI),
    ``tod_s[k, g]`` the time of day [s] it was taken. Per position, the prediction at a row's
    midpoint is the linear interpolation in time of day between the position's readings, held
    flat before the first and after the last; 0 for a position never read.
    """
    n_rows = max(1, math.ceil(86400.0 / row_s - 1e-9))
    t = (np.arange(n_rows) + 0.5) * row_s
    out = np.zeros((n_rows, val.shape[1]))
    for g in range(val.shape[1]):
        k = np.flatnonzero(~np.isnan(val[:, g]))
        if k.size:
            out[:, g] = np.interp(t, tod_s[k, g], val[k, g])
    return out


class ShadeMap(_Base):
    """Learns power versus position and the sun's place in its daily path from its own readings,
    plans the day on that map as the oracle plans on the truth, and replans when a reading misses.

    **The map.** The wire's plan positions (every ``sweep_step_m``, as ``periodic_sweep`` reads
    it) by the time of day in slots of ``map_slot_s``: the time since the run's start modulo a
    day, i.e. the sun's hour angle, which fixes its place along the day's path; the path itself
    moves slowly with the season (declination: < 0.5 deg a day), which the map follows by letting
    the latest reading in a cell replace older ones rather than by modelling it. A reading
    counts at a plan position if the robot stands within a quarter spacing of it. A cell holds
    the reading over Haurwitz's clear-sky GHI at the sun's computed elevation then
    (:func:`clear_sky_ghi_w_m2`, floored at ``GHI_FLOOR_W_M2``; the panel lies flat): the light
    the crowns let through, which the season changes far less than the power at a time of day
    (the morning sun climbs a few minutes earlier or later each day, and the power under it with
    it). The map's prediction for a cell is that ratio, linearly interpolated over the day
    between the position's readings (:func:`predict_map`), times the clear-sky GHI at the time
    predicted for.

    **Exploring** (while fewer than ``map_known_fraction`` of the positions hold a reading from an
    earlier day within ``map_reach_s`` of this time of day and none of those readings came within
    ``map_hold_fraction`` of the clear-sky ceiling (:meth:`sunny_known`: nowhere can read much more
    than such a spot), which is the case all of the first sunny day): walk the wire end to end and
    back, reading at every plan position; where a reading is within ``map_hold_fraction`` of the
    clear-sky ceiling the robot holds, re-reading every slot, as long as it stays there, for at most
    ``map_hold_slots`` slots in one sunny patch (moves along it included), then walks on through it
    (:meth:`_explore_step`): a sunny spot found is used, and the hold is short enough (30 min by
    default, within ``map_reach_s``) that the walk's readings still cover every time of day. The
    ceiling is the highest reading so far relative to Haurwitz's clear-sky irradiance
    (:func:`clear_sky_ghi_w_m2`) at the sun's computed elevation, times that irradiance now.

    **Exploiting** (the map covers the coming hours): plan the rest of the day with
    :func:`plan_day`, the oracle's dynamic programme, on the map's prediction instead of the true
    field, with the robot's own move costs (the :class:`Clock`'s ``move_cost``); execute it, reading
    at every plan position a move passes (:meth:`_walk_to`), at every move's end and every
    ``map_slot_s`` while holding, each reading joining the map. A reading below the prediction by
    more than ``drop_fraction`` of it (and by at least ``power_threshold_w``: a smaller miss is
    sensor noise in deep shade, not worth a search) first reads the two neighbouring plan positions
    (:meth:`_probe`: the shade may have moved a step since the map's reading) and, if the reading
    where that leaves it still misses, falls back to the paper's search
    (:meth:`raccoonsim.sts.PaperSTS.search`, the re-initialised step; its readings join the map);
    after it, and after a reading above the prediction by as much, replan. While it holds, a sunlit
    reading whose ratio to the ceiling has fallen ``map_probe_drop`` below the best since its last
    move (the fleck moving on, which a stale map may not know) reads the neighbouring plan positions
    (:meth:`_probe`), the one the map predicts better first, stays at the first that reads more, and
    replans.

    **Sleeping.** A reading at or below ``power_threshold_w`` while even the clear-sky ceiling is
    below four times that (night) sleeps ``check_period_s``, unless the computed sun is up and the
    map covers this time of day (dawn: it plans, and may move to where the first light fell on
    earlier days); a reading as low in the shade of a sunny day does not. The ceiling's ratio is
    learnt only from sunlit readings (above four times ``power_threshold_w``); before the first, the
    ceiling counts as unknown while the computed sun is up, so the first morning is explored, not
    slept through.

    It reads only its own readings, its clock, the computed sun and its motor model, never
    the field. What it does not do: tell a cloud from a crown (a cloudy day's readings lower
    the cells they fall in until sunny readings replace them, and trigger searches and
    replans), or foresee the battery (like the oracle).
    """

    needs_clock = True
    ROW_S = 60.0  # the predicted field's time step [s] for the plan (the oracle's field is per grid step)
    GHI_FLOOR_W_M2 = 20.0  # the divisor's floor (sun ~3 deg up): below it a reading's ratio is mostly noise

    def __init__(self, params: PolicyParams, length_m: float, start_m: float, clock: Clock):
        super().__init__(params, length_m, start_m)
        self.clock = clock
        self.searcher = _sts.PaperSTS(params, length_m, start_m)
        self.searcher.step_m = params.reinit_step_m
        n = max(1, math.ceil(self.length_m / params.sweep_step_m - 1e-9))
        self.grid_m = np.linspace(0.0, self.length_m, n + 1)
        self.spacing_m = float(self.grid_m[1] - self.grid_m[0])
        self.slot_s = float(params.map_slot_s)
        self.n_slots = max(1, math.ceil(86400.0 / self.slot_s - 1e-9))
        # the latest reading per cell over the clear-sky GHI then [W per W/m2]
        self.val = np.full((self.n_slots, self.grid_m.size), np.nan)
        self.tod_of = np.zeros(self.val.shape)  # its time of day [s]
        self.day_of = np.full(self.val.shape, -1, dtype=int)  # the day of each cell's reading
        self.sunny = np.zeros(self.val.shape, dtype=bool)  # was that reading near the clear-sky ceiling?
        self.ratio = 0.0  # highest reading / clear-sky GHI so far [W per W/m2]
        self.direction = 1 if self.position_m < self.length_m / 2.0 else -1
        self._costs: dict[tuple[float, float], tuple[float, float]] = {}
        self._rows, self._rows_day = np.zeros(0), math.nan
        self.plans = 0
        self.fallbacks = 0
        self.explore_readings = 0

    # -- the map -------------------------------------------------------------------------
    def _slot(self, t_s: float) -> int:
        return int((t_s % 86400.0) // self.slot_s) % self.n_slots

    def _cell_index(self, x_m: float) -> int | None:
        g = int(round(x_m / self.spacing_m))
        g = min(max(g, 0), self.grid_m.size - 1)
        return g if abs(x_m - self.grid_m[g]) <= 0.25 * self.spacing_m + 1e-9 else None

    def learn(self, x_m: float, p_w: float) -> None:
        now = self.clock.now_s()
        g = self._cell_index(x_m)
        k = self._slot(now)
        ghi = float(clear_sky_ghi_w_m2(self.clock.sun_deg(now)[1]))
        div = float(clear_sky_divisor(ghi, self.GHI_FLOOR_W_M2))
        if g is not None and div > 0.0:  # with the sun down the prediction is 0 whatever the map says
            self.val[k, g] = p_w / div
            self.day_of[k, g] = int(now // 86400.0)
            self.tod_of[k, g] = now % 86400.0
        if ghi > 50.0 and p_w > 4.0 * self.p.power_threshold_w:  # a sunlit reading, the sun well up
            self.ratio = max(self.ratio, p_w / ghi)
        if g is not None:  # near the ceiling (ceiling_w's, from the GHI just computed); unknown: not
            ceiling = self.ratio * ghi
            self.sunny[k, g] = ceiling > 0.0 and p_w >= self.p.map_hold_fraction * ceiling

    def _earlier(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The time-of-day slots within map_reach_s of t_s (either side), and which of their cells
        hold a reading from an earlier day than t_s's."""
        k = max(1, math.ceil(self.p.map_reach_s / self.slot_s))
        rows = (self._slot(t_s) + np.arange(-k, k + 1)) % self.n_slots
        d = self.day_of[rows]
        return rows, (d >= 0) & (d < int(t_s // 86400.0))

    def known_fraction(self, t_s: float) -> float:
        """Fraction of plan positions holding a reading from an earlier day within map_reach_s of
        this time of day (either side)."""
        return float(self._earlier(t_s)[1].any(axis=0).mean())

    def sunny_known(self, t_s: float) -> bool:
        """Whether an earlier day's reading within map_reach_s of this time of day, anywhere on the
        wire, came within map_hold_fraction of the clear-sky ceiling: no position can read much
        more, so the map is good enough to plan on however few positions it covers."""
        rows, earlier = self._earlier(t_s)
        return bool((self.sunny[rows] & earlier).any())

    def ceiling_w(self, t_s: float) -> float:
        """The clear-sky ceiling [W]: the best reading's ratio to Haurwitz's GHI, times that GHI
        now. Before any reading with the sun up (ratio 0) it is unknown: infinite while the
        computed sun gives more than 100 W/m2 (about 6 deg up), so the first morning in deep
        shade is explored rather than slept through."""
        ghi = float(clear_sky_ghi_w_m2(self.clock.sun_deg(t_s)[1]))
        if self.ratio == 0.0:
            return math.inf if ghi > 100.0 else 0.0
        return self.ratio * ghi

    def _clear_sky_rows(self, origin_s: float) -> np.ndarray:
        """The divisor the map's readings were taken with (:func:`clear_sky_divisor`) at the
        midpoint of each ROW_S row of the day starting at origin_s; kept for the day."""
        if self._rows_day != origin_s:
            t = origin_s + (np.arange(math.ceil(86400.0 / self.ROW_S - 1e-9)) + 0.5) * self.ROW_S
            ghi = clear_sky_ghi_w_m2(np.array([self.clock.sun_deg(float(u))[1] for u in t]))
            self._rows = clear_sky_divisor(ghi, self.GHI_FLOOR_W_M2)
            self._rows_day = origin_s
        return self._rows

    def _cost(self, x0: float, x1: float) -> tuple[float, float]:
        key = (x0, x1)
        if key not in self._costs:
            if self.clock.move_cost is None:
                raise ValueError("shade_map needs the Clock's move_cost to plan")
            self._costs[key] = self.clock.move_cost(x0, x1)
        return self._costs[key]

    def plan_rest_of_day(self) -> tuple[Plan, float, np.ndarray]:
        now = self.clock.now_s()
        origin = now - (now % 86400.0)
        pred = predict_map(self.val, self.tod_of, self.ROW_S) * self._clear_sky_rows(origin)[:, None]
        plan = plan_day(pred, self.ROW_S, self.spacing_m, now - origin, 86400.0, self.position_m, self.grid_m,
                        self.p.oracle_epoch_s, self._cost)
        self.plans += 1
        return plan, origin, pred

    def expected_w(self, pred: np.ndarray, t_s: float, x_m: float) -> float:
        row = min(int((t_s % 86400.0) // self.ROW_S), pred.shape[0] - 1)
        return float(_interp_cols(pred, self.spacing_m, np.array([row]), np.array([x_m]))[0])

    # -- the sub-policies ------------------------------------------------------------------
    def _delegate(self, gen):
        """Run a sub-policy's generator as ours, learning from each of its readings."""
        reply = None
        while True:
            try:
                cmd = gen.send(reply)
            except StopIteration:
                return
            reply = yield cmd
            if isinstance(cmd, Move):
                self.position_m = float(reply)
            elif isinstance(cmd, _sts.Measure) and reply is not None:
                self.learn(self.position_m, float(reply))

    def _explore_step(self, p_w: float, ceil_w: float, held: int):
        """One step of the walk: hold a slot at a near-ceiling reading, else walk on to the next
        plan position (reversing at the ends). ``held`` counts the slots held in the sunny patch
        the walk is in, moves along it included: after ``map_hold_slots`` of them it walks on
        through the patch without holding, and holds again only in the next patch, after a
        reading below the hold level, or on its way back from an end of the wire. (Counting only
        the slots held at one position let the walk crawl along a slowly moving patch for hours,
        a position a half-hour, while the rest of the wire went unread at those times of day,
        and the map's plans never learnt of it.) ``ceil_w``: the clear-sky ceiling now. Returns
        the new count."""
        sunny = p_w >= self.p.map_hold_fraction * ceil_w
        if not sunny:
            held = 0  # out of the patch
        if held < self.p.map_hold_slots and sunny:
            self.state = State.HOLD
            self._record("explore_hold", p_w)
            yield Wait(self.slot_s)
            return held + 1
        g = self._cell_index(self.position_m)
        here = round(self.position_m / self.spacing_m) if g is None else g
        nxt = here + self.direction
        if not 0 <= nxt < self.grid_m.size:
            self.direction = -self.direction
            nxt = here + self.direction
            held = 0  # a new pass: the patch at the end may be held again on the way back
        self.state = State.SWEEP
        self._record("explore", p_w)
        yield from self._move(float(self.grid_m[nxt]))
        yield Wait(self.p.wait_s)
        return held

    def _walk_to(self, target_m: float):
        """Move to ``target_m`` a plan position at a time, reading (after ``wait_s``, for the
        tracker) at each one passed on the way, each reading joining the map: a move costs the
        same energy per metre in one go or in steps (the motor model's start-up is ~0.1 s), so
        the way's readings come almost free. A reading that fails is skipped, not retried; a
        move that stops short ends the walk."""
        target_m = float(target_m)
        q0 = self.position_m / self.spacing_m
        i1 = round(target_m / self.spacing_m)
        step = 1 if i1 > q0 else -1
        # the plan positions between, the first more than a quarter spacing on (the map's own tolerance)
        i0 = math.floor(q0 + 0.25 + 1e-9) + 1 if step > 0 else math.ceil(q0 - 0.25 - 1e-9) - 1
        for g in range(i0, i1, step):
            x = float(self.grid_m[g])
            reached = yield from self._move(x)
            if abs(reached - x) > 1e-6:
                return reached
            yield Wait(self.p.wait_s)
            q = yield _sts.Measure()
            if q is not None:
                self.last_measured_w = float(q)
                self.learn(self.position_m, float(q))
        return (yield from self._move(target_m))

    def _probe(self, p_here: float, pred: np.ndarray):
        """Read the neighbouring plan positions, the one the map predicts better first, and stay at
        the first that reads more than here; back home if neither does. Returns (moved, the
        reading where it stands)."""
        g = self._cell_index(self.position_m)
        if g is None:
            return False, p_here
        now = self.clock.now_s()
        sides = [h for h in (g - 1, g + 1) if 0 <= h < self.grid_m.size]
        sides.sort(key=lambda h: -self.expected_w(pred, now, float(self.grid_m[h])))
        home = float(self.grid_m[g])
        for h in sides:
            self.state = State.SEARCH
            self._record("probe", p_here)
            yield from self._move(float(self.grid_m[h]))
            yield Wait(self.p.wait_s)
            q = yield from self._measure()
            self.learn(self.position_m, q)
            if q > p_here:
                return True, q
        yield from self._move(home)
        yield Wait(self.p.wait_s)
        return False, p_here

    def run(self) -> PolicyGen:
        r_best = 0.0  # the best reading / ceiling since the last move
        plan, origin, pred, moves = None, 0.0, None, []
        held = 0
        while True:
            p = yield from self._measure()
            now = self.clock.now_s()
            expected = None if pred is None or now >= origin + 86400.0 else self.expected_w(pred, now, self.position_m)
            self.learn(self.position_m, p)
            ceil = self.ceiling_w(now)
            # with the computed sun up (a ceiling above 0) and a map of this time of day, plan rather
            # than sleep: the map may know a spot where the first light falls before the ceiling rises
            mapped = (0.0 < ceil < math.inf
                      and (self.known_fraction(now) >= self.p.map_known_fraction or self.sunny_known(now)))
            if p <= self.p.power_threshold_w and ceil <= 4.0 * self.p.power_threshold_w and not mapped:
                self.state = State.SLEEP  # no sun around: not even the open sky would give much
                self._record("sleep", p)
                plan, pred = None, None
                yield Wait(self.p.check_period_s)
                continue
            if self.known_fraction(now) < self.p.map_known_fraction and not self.sunny_known(now):
                plan, pred = None, None
                self.explore_readings += 1
                held = yield from self._explore_step(p, ceil, held)
                continue
            if plan is not None and expected is not None:
                tol = max(self.p.drop_fraction * expected, self.p.power_threshold_w)  # below the sleep
                if p < expected - tol:  # threshold a miss is sensor noise, not worth a search
                    self._record("map_missed", p)
                    r_best = 0.0  # it moves: the best since arriving starts again
                    _, p = yield from self._probe(p, pred)  # the shade moved a step, or the map is wrong here?
                    if p < expected - tol:
                        self.fallbacks += 1
                        self.searcher.position_m, self.searcher.events = self.position_m, self.events
                        self.searcher.step_m = self.p.reinit_step_m
                        self.state = State.SEARCH
                        yield from self._delegate(self.searcher.search(p))
                    plan = None
                elif p > expected + tol:
                    self._record("map_exceeded", p)
                    plan = None
            # a sunny reading falling behind the best since arriving (relative to the ceiling, so the
            # sun's own decline does not count): the fleck may have moved on; read the neighbours
            r = p / ceil if 0.0 < ceil < math.inf else 0.0
            due = bool(moves) and origin + moves[0][0] <= now + self.slot_s
            if (self.p.map_probe_drop > 0.0 and plan is not None and expected is not None and not due
                    and p > 4.0 * self.p.power_threshold_w and r < (1.0 - self.p.map_probe_drop) * r_best):
                moved, p = yield from self._probe(p, pred)
                r = p / ceil
                r_best = 0.0
                if moved:
                    plan = None  # the map has changed where the plan stood
            r_best = max(r_best, r)
            if plan is None or now >= origin + 86400.0:
                plan, origin, pred = self.plan_rest_of_day()
                moves = list(plan.moves)
                self.state = State.HOLD
                self.g_best_w = plan.value_j / 3600.0  # the planned rest of the day [Wh]
                self._record("plan", p)
            now = self.clock.now_s()
            if moves and origin + moves[0][0] <= now + 1e-6:
                _, target = moves.pop(0)
                self.state = State.MOVE
                self.x_best_m = target
                self._record("map_move", p)
                r_best = 0.0
                yield from self._walk_to(target)
                yield Wait(self.p.wait_s)
                continue
            self.state = State.HOLD
            nxt = now + self.slot_s - (now % self.slot_s) if now % self.slot_s > 1e-6 else now + self.slot_s
            if moves:
                nxt = min(nxt, origin + moves[0][0])
            yield Wait(max(nxt - now, self.p.wait_s))


POLICIES = {"periodic_sweep": PeriodicSweep, "oracle": Oracle, "shade_map": ShadeMap}
_sts.POLICIES.update(POLICIES)
