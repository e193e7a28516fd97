"""Policies beyond the paper: a periodic sweep of the wire, and the oracle bound.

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
    move_cost    (x0_m, x1_m) -> (duration_s, battery-side energy_j) of a move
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

    What it ignores. The battery: a full pack curtails the harvest (the charger stops), so on
    a day when any policy fills the pack the "bound" bounds nothing: two policies may both
    net the capacity's headroom; and a pack near empty may refuse a move (brownout, motor
    stop), which the plan does not foresee. It also counts the motor's energy at the battery
    (through the boost converter) but harvest at the panel, as ``net_wh`` of
    ``raccoonsim compare`` does not (its motor term is at the motor rail): the plan is thus
    slightly conservative about moving. The logic load is the same wherever the robot sits,
    so it does not enter the optimisation.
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
    G = np.empty((K, n, n))
    for i in range(n):
        for j in range(n):
            t_arr = tk + dur[i, j]
            hold = cum_at(tau[np.arange(K) + off[i, j]], j) - cum_at(t_arr, j)
            path = 0.0
            if i != j:
                m = max(1, math.ceil(dur[i, j] / step_s - 1e-9))
                lo = step_s * np.arange(m)
                hi = np.minimum(lo + step_s, dur[i, j])
                mid, w = (lo + hi) / 2.0, hi - lo
                x = P[i] + (P[j] - P[i]) * mid / dur[i, j]
                t_mid = tk[:, None] + mid[None, :]
                rows = np.clip(np.floor(t_mid / step_s).astype(int), 0, n_rows - 1)
                p_mid = _interp_cols(h, dx_m, rows, np.broadcast_to(x, rows.shape))
                path = (np.where(t_mid < t_end_s, p_mid, 0.0) * w).sum(axis=1)
            G[:, i, j] = path + hold - energy[i, j]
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


# ---- shade_map (a first version) ----------------------------------------------------------
@dataclass(frozen=True)
class Clock:
    """What any robot with a clock and its site's coordinates knows: the time and the sun's direction.

    now_s    the simulated clock [s since the run's start]
    sun_deg  t_s -> (azimuth_deg, elevation_deg) of the sun, computed (not measured)
    """

    now_s: Callable[[], float]
    sun_deg: Callable[[float], tuple[float, float]]


class ShadeMap(_Base):
    """Learns power versus (position, sun direction) from its own readings; moves where the map says.

    A first version. The map is every reading the policy has taken: (sun azimuth, sun
    elevation, position, power). Its prediction at position bin b (bins ``sweep_step_m``
    wide) for a sun direction s is the Gaussian-kernel mean of the readings in bin b,
    weighted by exp(-d^2 / 2 sigma^2) with d the angle between s and the reading's sun
    direction (degrees of azimuth and elevation, taken as a plane; sigma =
    ``map_sun_sigma_deg``); a bin is *known* for s if it holds a reading within 2 sigma.

    At each wake (every ``check_period_s``), after the reading P0 (which joins the map):

    - P0 <= ``power_threshold_w``: sleep;
    - fewer than ``map_known_fraction`` of the bins known over the coming interval (the sun
      at now, now + check_period_s / 2 and now + check_period_s): SWEEP the wire as
      ``periodic_sweep`` does, every reading joining the map, and park at the best; but at
      most one sweep starts per ``sweep_period_s``: in between, act as the paper's STS does
      (condition A, then a search; its readings join the map too);
    - otherwise predict the mean power over the coming interval per bin, and move to the
      best bin's centre if the prediction here is below the best's by more than
      ``drop_fraction`` (condition A's form: move *before* the shade arrives); then, if the
      reading there misses the prediction for now by more than ``drop_fraction``, fall back
      to the paper's search (:meth:`raccoonsim.sts.PaperSTS.search`, the re-initialised step),
      its readings joining the map.

    It reads only its own readings, its clock and the computed sun (a :class:`Clock`), never
    the field. What it does not do yet: weigh a move's motor energy against the predicted
    gain, tell a cloud from a crown (a cloudy reading lowers the map), or forget old readings
    as leaves grow or fall. The issue's target (>= 95 % of the oracle) is not claimed; see
    docs/policies.md for what was measured.
    """

    needs_clock = True

    def __init__(self, params: PolicyParams, length_m: float, start_m: float, clock: Clock):
        super().__init__(params, length_m, start_m)
        self.clock = clock
        self.sweeper = PeriodicSweep(params, length_m, start_m)
        self.searcher = _sts.PaperSTS(params, length_m, start_m)
        self.searcher.step_m = params.reinit_step_m
        n = max(1, math.ceil(self.length_m / params.sweep_step_m - 1e-9))
        self.edges_m = np.linspace(0.0, self.length_m, n + 1)
        self.centres_m = (self.edges_m[:-1] + self.edges_m[1:]) / 2.0
        self.map_rows: list[tuple[float, float, int, float]] = []  # (az, el, bin, p)
        self.sweeps = 0
        self.fallbacks = 0
        self.last_sweep_s = -math.inf

    def _bin(self, x_m: float) -> int:
        return int(min(len(self.centres_m) - 1, max(0, np.searchsorted(self.edges_m, x_m, side="right") - 1)))

    def learn(self, x_m: float, p_w: float) -> None:
        az, el = self.clock.sun_deg(self.clock.now_s())
        self.map_rows.append((float(az), float(el), self._bin(x_m), float(p_w)))

    def predict(self, suns: list[tuple[float, float]]) -> tuple[np.ndarray, float]:
        """(mean predicted power per bin over the sun directions, fraction of bins known at all of them)."""
        n = len(self.centres_m)
        if not self.map_rows:
            return np.zeros(n), 0.0
        rows = np.asarray(self.map_rows)
        sig = self.p.map_sun_sigma_deg
        bins = rows[:, 2].astype(int)
        pred = np.zeros(n)
        known = np.ones(n, dtype=bool)
        for az, el in suns:
            d2 = (rows[:, 0] - az) ** 2 + (rows[:, 1] - el) ** 2
            w = np.exp(-0.5 * d2 / sig ** 2)
            sw = np.bincount(bins, weights=w, minlength=n)
            swp = np.bincount(bins, weights=w * rows[:, 3], minlength=n)
            near = np.bincount(bins, weights=(d2 <= (2.0 * sig) ** 2).astype(float), minlength=n) > 0
            known &= near
            pred += np.where(sw > 0, swp / np.maximum(sw, 1e-300), 0.0)
        return pred / len(suns), float(known.mean())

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
            elif isinstance(cmd, _sts.Measure):
                self.learn(self.position_m, float(reply))

    def _sync(self, sub: _Base) -> None:
        sub.position_m = self.position_m
        sub.events = self.events

    def run(self) -> PolicyGen:
        while True:
            p0 = yield from self._measure()
            self.learn(self.position_m, p0)
            if p0 <= self.p.power_threshold_w:
                self.state = State.SLEEP
                self._record("sleep", p0)
                yield Wait(self.p.check_period_s)
                continue
            now, T = self.clock.now_s(), self.p.check_period_s
            pred, known = self.predict([self.clock.sun_deg(now + f * T) for f in (0.0, 0.5, 1.0)])
            if known < self.p.map_known_fraction and now - self.last_sweep_s < self.p.sweep_period_s:
                # not enough map and swept lately: the paper's STS meanwhile (its readings are learnt)
                if self.searcher.condition_a(p0):
                    self._sync(self.searcher)
                    self.state = State.SEARCH
                    yield from self._delegate(self.searcher.search(p0))
                self.g_best_w, self.x_best_m = self.searcher.g_best_w, self.searcher.x_best_m
                self.state = State.HOLD
                self._record("hold", p0)
                yield Wait(T)
                continue
            if known < self.p.map_known_fraction:
                self.last_sweep_s = now
                self._sync(self.sweeper)
                self.state = State.SWEEP
                yield from self._delegate(self.sweeper.sweep(p0))
                self.sweeps += 1
                self.g_best_w, self.x_best_m = self.sweeper.g_best_w, self.sweeper.x_best_m
                self.state = State.HOLD
                yield Wait(T)
                continue
            best = int(np.argmax(pred))
            here = self._bin(self.position_m)
            p = p0
            self.g_best_w, self.x_best_m = float(pred[best]), float(self.centres_m[best])
            if best != here and pred[here] < pred[best] * (1.0 - self.p.drop_fraction):
                self.state = State.MOVE
                self._record("map_move", p0)
                yield from self._move(self.centres_m[best])
                yield Wait(self.p.wait_s)
                p = yield from self._measure()
                self.learn(self.position_m, p)
            expected, _ = self.predict([self.clock.sun_deg(self.clock.now_s())])
            if p < expected[self._bin(self.position_m)] * (1.0 - self.p.drop_fraction):
                self.fallbacks += 1
                self._record("map_missed", p)
                self._sync(self.searcher)
                self.state = State.SEARCH
                yield from self._delegate(self.searcher.search(p))
                self.searcher.step_m = self.p.reinit_step_m
            self.state = State.HOLD
            self._record("hold", p)
            yield Wait(T)


POLICIES = {"periodic_sweep": PeriodicSweep, "oracle": Oracle, "shade_map": ShadeMap}
_sts.POLICIES.update(POLICIES)
