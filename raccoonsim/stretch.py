"""Vectorised battery steps over a *smooth stretch*: N equal steps with no limit binding.

``battery.step`` is called once per grid step by the power bus, ~525,000 Python calls per
simulated year. Most of those steps are smooth: no charge limit binds (CC, CV, full,
charging disabled), no discharge is refused, the charger's on/off flag does not change.
Over such a stretch the N steps are coupled only through the state (SOC path, RC voltages,
throughput/fade), so they can be solved together with numpy:

* guess the currents I_k;
* SOC path from a sequential cumulative sum of the gains (coulombic efficiency and
  self-discharge; capacity from the throughput when fade is on), with the additions in the
  same order as the scalar step (so identical currents give bit-identical SOCs);
* step-mean OCV over [SOC_k, SOC_k+1]: the exact mean of the piecewise-linear table, the
  scalar's own formula inside one segment, ``battery``'s segment-wise integral where a step
  crosses a knot;
* RC voltages from the linear recursion v_{k+1} = e v_k + R (1 - e) I_k (``lfilter``);
* new currents from the quadratic of ``battery.step``; repeat until every current changes
  by <= 1e-13 relative (a fixed-point iteration over the whole stretch, each update
  corrected by a Newton step for the SOC coupling, see ``_newton``: 3-5 passes for 1000
  minute steps; the system is causal, so the converged prefix grows from the start).
  A cheap scalar probe of step 0 comes first: a stretch that is not smooth from its first
  step costs one ``battery.step``.

The limit conditions are then checked on the converged path and the stretch ends at the
first step that is not smooth (``k_stop``); the kept steps [0, k_stop) depend on nothing
after them, so they are final. The caller handles step ``k_stop`` with ``battery.step`` and
calls ``run_stretch`` again for the rest.

Where ``run_stretch`` stops (``StretchResult.reason``):

- ``"cc"``, ``"cv"``, ``"full"``: a charge request the scalar step would cut;
- ``"off"``: a charge request while charging is disabled (terminated), ``"enable"``: the
  charger's flag would change (recharge re-enable, or the OCV falling below the restart
  level) -- only possible when the stretch starts with charging disabled;
- ``"infeasible"`` (no root: beyond the pack's maximum power), ``"floor"`` (step-mean
  terminal voltage below ``v_floor``), ``"soc0"`` (the SOC would reach 0: a discharge below
  SOC 0, or self-discharge clamped at SOC 0 -- the one case where the scalar step still
  reports a normal step; stopping there is conservative), ``"capacity"`` (fully faded);
- ``"iteration"``: the iteration did not converge there (a discharge so close to the maximum
  power that the scalar iteration may not converge either: contraction estimate > 0.5);
- ``"truncated"``: the work arrays were cut after a provisional limit that later moved;
  ``"dt0"``: a zero step length (left to the scalar step).

A step within ~1e-11 of a limit (relative in current, absolute in volts) is also treated as
not smooth: there the scalar step decides. Stopping early is always safe for the caller.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .battery import SECONDS_PER_MONTH, BatteryParams, BatteryState, StepResult
from .battery import step as battery_step

# A linear recursion is what scipy.signal.lfilter does, but importing scipy.signal costs
# ~0.3 s and 20 MB per process and scipy is not a runtime dependency: the numpy scan below
# (log-depth doubling) is used instead; tests compare the two.
_lfilter = None

_TOL = 1e-13  # relative tolerance on every current of the stretch
_MAX_ITER = 80
_EPS_I = 1e-11  # relative margin on the charge-current limits (the scalar decides inside it)
_EPS_V = 1e-11  # [V] margin on v_max / v_floor
_EPS_S = 1e-14  # margin on the SOC floor
_KAPPA_MAX = 0.5  # largest per-step contraction of the current's iteration accepted


@dataclass(frozen=True)
class StretchResult:
    """The steps [0, k_stop) of a stretch; every array has length ``k_stop``.

    ``state`` is the state after step k_stop - 1 (the input state when k_stop == 0), from
    which step ``k_stop`` is to be taken with ``battery.step``. ``v_rc`` (k_stop, 2),
    ``capacity_ah`` and ``throughput_ah`` are the end-of-step state of each step; ``limited``
    is all False and ``feasible`` all True (the stretch ends before either changes).
    """

    k_stop: int
    n: int  # number of steps requested
    state: BatteryState
    reason: str  # why the stretch stopped ("" when k_stop == n; see the module docstring)
    iterations: int
    soc: np.ndarray
    current_a: np.ndarray
    power_w: np.ndarray  # accepted = requested (never limited inside a stretch)
    voltage_v: np.ndarray  # step-mean terminal voltage
    voltage_end_v: np.ndarray
    loss_w: np.ndarray
    e_terminal_j: np.ndarray
    e_stored_j: np.ndarray
    e_rc_stored_j: np.ndarray
    loss_r0_j: np.ndarray
    loss_rc_j: np.ndarray
    loss_coulombic_j: np.ndarray
    loss_self_discharge_j: np.ndarray
    loss_fade_j: np.ndarray
    v_rc: np.ndarray
    capacity_ah: np.ndarray
    throughput_ah: np.ndarray
    limited: np.ndarray
    feasible: np.ndarray

    @property
    def loss_j(self) -> np.ndarray:
        """All losses of each step [J] (the sum in ``StepResult.loss_j``'s order)."""
        return (self.loss_r0_j + self.loss_rc_j + self.loss_coulombic_j + self.loss_self_discharge_j
                + self.loss_fade_j)

    def step_result(self, k: int) -> StepResult:
        """Step ``k`` as the ``StepResult`` that ``battery.step`` returns (for callers and tests)."""
        if not 0 <= k < self.k_stop:
            raise IndexError(k)
        st = BatteryState(float(self.soc[k]), (float(self.v_rc[k, 0]), float(self.v_rc[k, 1])),
                          float(self.capacity_ah[k]), float(self.throughput_ah[k]), self.state.charging_enabled)
        f = float
        return StepResult(f(self.soc[k]), f(self.current_a[k]), f(self.voltage_v[k]), f(self.power_w[k]),
                          f(self.loss_w[k]), True, False, st, f(self.voltage_end_v[k]), "", False,
                          f(self.e_terminal_j[k]), f(self.e_stored_j[k]), f(self.e_rc_stored_j[k]),
                          f(self.loss_r0_j[k]), f(self.loss_rc_j[k]), f(self.loss_coulombic_j[k]),
                          f(self.loss_self_discharge_j[k]), f(self.loss_fade_j[k]))


# ---- per-params tables ----------------------------------------------------------------
class _Table:
    """The OCV table as numpy arrays (per segment: start, value, rise, width, integral)."""

    __slots__ = ("cum", "ds", "dv", "inner", "n", "p", "seg", "sk", "slope", "vk")

    def __init__(self, p: BatteryParams):
        sk, vk, dv, ds, cum, _, _, _, _, n = p._fast.table
        self.p = p
        self.sk = np.array(sk)
        self.vk = np.array(vk)
        self.dv = np.array(dv + (0.0,))  # padded: index n - 1 is never a segment
        self.ds = np.array(ds + (1.0,))
        self.cum = np.array(cum)
        self.n = n
        self.slope = self.dv / self.ds
        self.inner = self.sk[1:-1]  # searchsorted(inner, s, "right") = the segment, clipped
        self.seg = np.array([self.sk[:-1], self.vk[:-1], self.dv[:-1], self.ds[:-1]])


_TABLES: dict[int, _Table] = {}


def _table(p: BatteryParams) -> _Table:
    t = _TABLES.get(id(p))
    if t is None or t.p is not p:
        if len(_TABLES) > 64:
            _TABLES.clear()
        t = _TABLES[id(p)] = _Table(p)
    return t


#: the scan stops once what it would still add is this fraction of earlier values (far below
#: round-off: a one-minute step of a 30 s RC pair has e = 0.14, so 5 doublings instead of 9)
_RC_NEGLIGIBLE = 1e-20


def _rc_plan(e: np.ndarray, n: int) -> list[tuple[int, np.ndarray]]:
    """The doubling scan's (shift, factors) for per-step factors ``e`` over n steps: they
    depend on the step lengths only, so a stretch's passes compute them once."""
    a = np.array(e, dtype=float)
    a[0] = 0.0  # y_0 is complete
    plan = []
    shift = 1
    while shift < n and a[shift:].max() > _RC_NEGLIGIBLE:
        plan.append((shift, a[shift:].copy()))
        a[shift:] = a[shift:] * a[:-shift]
        shift *= 2
    return plan


def _rc_path(i: np.ndarray, e: float, c: float, v0: float, plan: list | None = None) -> np.ndarray:
    """y_k = e y_{k-1} + c i_k with y_{-1} = v0: the RC voltage at the end of each step.
    ``plan``: ``_rc_plan(e, i.size)`` if already computed (per-step factors only)."""
    if _lfilter is not None:
        return _lfilter(np.array([c]), np.array([1.0, -e]), i, zi=np.array([e * v0]))[0]
    if np.ndim(e) != 0:  # per-step factors: the same scan over the composed affine maps
        y = c * i
        y[0] += e[0] * v0
        for shift, a_s in (plan if plan is not None else _rc_plan(e, y.size)):
            y[shift:] = y[shift:] + a_s * y[:-shift]
        return y
    y = c * i  # log-depth doubling scan (stable: 0 <= e < 1)
    y[0] += e * v0
    shift, ep = 1, e
    n = y.size
    while shift < n and ep > _RC_NEGLIGIBLE:
        y[shift:] = y[shift:] + ep * y[:-shift]
        shift *= 2
        ep = ep * ep
    return y


def _ocv_at(t: _Table, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(segment index, OCV(s), integral_0^s OCV) for s in [0, 1], as ``_finish`` computes them."""
    sk, vk = t.sk, t.vk
    s = np.clip(s, sk[0], sk[-1])
    k = np.searchsorted(sk, s, side="right") - 1
    np.clip(k, 0, t.n - 2, out=k)
    base = sk[k]
    v0 = vk[k]
    o = v0 + t.dv[k] * (s - base) / t.ds[k]
    o[s <= sk[0]] = vk[0]
    o[s >= sk[-1]] = vk[-1]
    integral = t.cum[k] + 0.5 * (v0 + o) * (s - base)
    return k, o, integral


def _ocv_mean(t: _Table, s: np.ndarray, fast_mean) -> tuple[np.ndarray, np.ndarray]:
    """(segment of the lower end, mean of OCV over [s_k, s_k+1]) for every step.

    Inside one segment: the scalar step's own expression; where a step crosses a knot:
    ``battery``'s segment-wise integral (called per step: crossings are few), or the same
    integral vectorised when there are many. Ends outside [0, 1] (only in the discarded
    part of a stretch, past a limit) are left to the linear formula.
    """
    s0, s1 = s[:-1], s[1:]
    lo = np.minimum(s0, s1)
    hi = np.maximum(s0, s1)
    w = hi - lo
    k = np.searchsorted(t.inner, lo, side="right")  # lo's segment, clipped to the table
    base, v, dv, ds = t.seg.take(k, axis=1)
    oa = v + dv * (lo - base) / ds
    ob = v + dv * (hi - base) / ds
    m = 0.5 * (oa + ob) * w / w
    zero = w <= 0.0
    if zero.any():
        m[zero] = oa[zero]
    cross = np.flatnonzero(hi >= t.sk.take(k + 1))
    if cross.size:
        cross = cross[(hi[cross] <= 1.0) & (lo[cross] >= 0.0)]
    if cross.size <= 8:
        for j in cross.tolist():
            m[j] = fast_mean(float(s0[j]), float(s1[j]))
    else:
        sk, vk, cum, top = t.sk, t.vk, t.cum, t.n - 1
        kl = k[cross]
        l, h = lo[cross], hi[cross]
        kh = np.clip(np.searchsorted(sk, h, side="right") - 1, 0, top)
        kh2 = np.minimum(kh, top - 1)
        o_h = vk[kh2] + t.dv[kh2] * (h - sk[kh2]) / t.ds[kh2]
        part_hi = np.where(kh < top, 0.5 * (vk[kh] + o_h) * (h - sk[kh]), 0.0)
        total = 0.5 * (oa[cross] + vk[kl + 1]) * (sk[kl + 1] - l) + (cum[kh] - cum[kl + 1]) + part_hi
        m[cross] = total / w[cross]
    return k, m


def _empty(st: BatteryState, n: int, reason: str) -> StretchResult:
    z = np.zeros(0)
    return StretchResult(0, n, st, reason, 0, z, z, z, z, z, z, z, z, z, z, z, z, z, z, np.zeros((0, 2)), z, z,
                         np.zeros(0, bool), np.ones(0, bool))


def run_stretch(state: BatteryState, power_w, dt_s, p: BatteryParams,
                v_floor=None) -> StretchResult:
    """Advance the pack over N steps of ``dt_s`` under requested terminal powers ``power_w[k]``
    (positive charges), as N calls of ``battery.step`` would, up to the first step that is
    not smooth (``k_stop``; see the module docstring). ``v_floor`` as in ``battery.step``
    (default ``p.v_min``). ``state`` may be a bare SOC (a new, rested pack, once).

    ``dt_s`` and ``v_floor`` may also be arrays of N (steps of different lengths, e.g. a grid
    row split where a move ends; a floor that depends on the loads of each step).
    """
    st = state if isinstance(state, BatteryState) else BatteryState.initial(p, float(state))
    P = np.array(power_w, dtype=float).ravel()
    n_req = P.size
    if np.ndim(dt_s) == 0:
        dt = float(dt_s)
        dt0 = dt
    else:
        dt = np.array(dt_s, dtype=float).ravel()
        if dt.size != n_req:
            raise ValueError(f"dt_s has {dt.size} steps for {n_req} powers")
        dt0 = float(dt[0]) if n_req else 1.0
        if n_req and dt.min() == dt.max():
            dt = dt0  # all equal: the scalar path
    if np.any(np.asarray(dt) < 0.0):
        raise ValueError(f"negative step {dt_s} s")
    if not np.all(np.isfinite(P)):
        raise ValueError("power_w must be finite")
    if v_floor is None:
        floor = p.v_min
    elif np.ndim(v_floor) == 0:
        floor = float(v_floor)
    else:
        floor = np.array(v_floor, dtype=float).ravel()
        if floor.size != n_req:
            raise ValueError(f"v_floor has {floor.size} steps for {n_req} powers")
    floor0 = floor if np.ndim(floor) == 0 else float(floor[0]) if n_req else p.v_min
    if n_req == 0:
        return _empty(st, 0, "")
    if np.any(np.asarray(dt) == 0.0):
        zero = np.flatnonzero(np.asarray(dt) == 0.0)
        if zero[0] == 0:
            return _empty(st, n_req, "dt0")
        # the steps before the first zero-length one (the caller steps that one alone)
        n = int(zero[0])
        res = run_stretch(st, P[:n], dt[:n], p, floor if np.ndim(floor) == 0 else floor[:n])
        return res if res.k_stop < n else dataclasses.replace(res, n=n_req, reason="dt0")
    if st.capacity_ah <= 0.0:
        return _empty(st, n_req, "capacity")
    # probe: step 0 with the scalar step (cheap); a stretch that is not smooth from its first
    # step (e.g. every step of a CC or CV phase) costs one scalar step, not an iteration
    why = probe(st, float(P[0]), dt0, p, floor0)
    if why:
        return _empty(st, n_req, why)
    with np.errstate(all="ignore"):
        return _run(st, P, dt, p, floor)


def probe(st: BatteryState, power_w: float, dt_s: float, p: BatteryParams, v_floor: float) -> str:
    """Why a stretch from ``st`` whose first step requests ``power_w`` over ``dt_s`` would stop
    at that step ("" if it may not): one scalar step, checked as ``run_stretch`` checks it."""
    r0 = battery_step(st, power_w, dt_s, p, v_floor=v_floor)
    if not r0.feasible or r0.limited or r0.state.charging_enabled != st.charging_enabled:
        return "infeasible" if not r0.feasible else r0.limit if r0.limited else "enable"
    # the step at SOC 0 (self-discharge clamped, e.g. a browned-out pack at night): the
    # iteration would stop there too ("soc0" at step 0)
    i0 = r0.current_a
    gain0 = (p.coulombic_efficiency * i0 if i0 > 0.0 else i0) * dt_s / (3600.0 * st.capacity_ah)
    if st.soc + gain0 < p.self_discharge_per_month * dt_s / SECONDS_PER_MONTH + _EPS_S:
        return "soc0"
    return ""


def _for_dt_array(fast, dt: np.ndarray):
    """``battery._Fast.for_dt`` for an array of step lengths: the same factors, elementwise."""
    pairs = []
    b_sum = 0.0
    for k in range(2):
        r, tau = fast._rc[k]
        if r <= 0.0:
            continue
        x = dt / tau
        e = np.exp(-x)
        om = -np.expm1(-x)
        small = x < 1e-3
        with np.errstate(all="ignore"):
            g = np.where(small, 0.0, om / x)
        h = np.where(small, x * (0.5 - x * (1.0 / 6.0 - x * (1.0 / 24.0 - x * (1.0 / 120.0 - x / 720.0)))),
                     1.0 - g)
        g = np.where(small, 1.0 - h, g)
        pairs.append((k, r, tau, e, om, g, 0.5 * (tau / r), 1.0 + e))
        b_sum = b_sum + r * h
    sd = fast._sd_per_month * dt / SECONDS_PER_MONTH
    return tuple(pairs), b_sum, sd, fast._eta * dt


def _cut(x, n: int):
    """An array's first n steps; a scalar (the same for every step) as it is."""
    return x if np.ndim(x) == 0 else x[:n]


def _run(st: BatteryState, P: np.ndarray, dt: float, p: BatteryParams, floor: float) -> StretchResult:
    fast = p._fast
    t = _table(p)
    pairs, b_sum, sd, eta_dt = fast.for_dt(dt) if np.ndim(dt) == 0 else _for_dt_array(fast, dt)
    n_req = P.size
    eta = p.coulombic_efficiency
    r_eff = p.r0_ohm + b_sum
    quadratic = not np.any(np.asarray(r_eff) <= 0.0)
    q0 = st.capacity_ah
    fade = p.fade_per_full_cycle
    flag0 = st.charging_enabled
    s0 = st.soc
    i_cc, v_max = p.max_charge_current_a, p.v_max
    rho = sum(pr[1] * pr[5] for pr in pairs)  # sum R_k g_k: see _newton
    plans: dict[tuple[int, int], list] = {}  # (pair, N) -> the RC scan's factors (per-step ones)

    def paths(i, N):
        """SOC path (N + 1), s + gain (N), capacity (N + 1 or None), 3600 Q per step,
        throughput (N + 1 or None), RC (start, end) paths, sum a_k per step (or None)."""
        if fade > 0.0:
            tp = np.empty(N + 1)
            tp[0] = st.throughput_ah
            tp[1:] = np.abs(i) * dt / 3600.0
            np.cumsum(tp, out=tp)  # sequential: the scalar steps' order
            q = np.empty(N + 1)
            q[0] = q0
            q[1:] = np.maximum(p.capacity_ah - 0.5 * fade * tp[1:], 0.0)
            qc = 3600.0 * q[:-1]
        else:
            tp = q = None
            qc = 3600.0 * q0
        gain = np.where(i > 0.0, eta * i, i) * dt / qc
        c = np.empty(2 * N + 1)
        c[0] = s0
        c[1::2] = gain
        c[2::2] = -sd
        np.cumsum(c, out=c)  # sequential: ((s0 + g0) - sd) + g1 ... as the scalar steps add
        rc = []
        a = None
        for k, r, tau, e, om, g, half_c, ope in pairs:
            plan = None
            if np.ndim(e) != 0:
                plan = plans.get((k, N))
                if plan is None:
                    plan = plans[(k, N)] = _rc_plan(e, N)
            v_end = _rc_path(i, e, r * om, st.v_rc[k], plan)
            v_start = np.empty(N)
            v_start[0] = st.v_rc[k]
            v_start[1:] = v_end[:-1]
            rc.append((v_start, v_end))
            a = v_start * g if a is None else a + v_start * g
        return c[0::2], c[1::2], q, qc, tp, rc, a

    def solve(ocv_eff, rp4, p2, Pn):
        """The scalar step's current for each step's effective OCV, and sqrt(disc) (dI/dOCV = -I/that)."""
        if quadratic:
            root = np.sqrt(ocv_eff * ocv_eff + rp4)  # NaN where disc < 0: no root
            den = ocv_eff + root
            i = p2 / den
            i[den <= 0.0] = np.nan
            return i, root
        i = np.where(ocv_eff > 0.0, Pn / ocv_eff, np.where(Pn == 0.0, 0.0, np.nan))
        return i, ocv_eff

    def violations(N, Pn, i, s, x, qc, q, ocv_eff, root, kseg):
        """First step that is not smooth (or N) and why."""
        r_eff_n, sd_n, eta_dt_n, floor_n, dt_n = (_cut(v, N) for v in (r_eff, sd, eta_dt, floor, dt))
        bad = np.zeros(N, dtype=np.int8)
        s, x, i, ocv_eff, root, kseg, Pn = s[:N + 1], x[:N], i[:N], ocv_eff[:N], root[:N], kseg[:N], Pn[:N]
        if not np.isscalar(qc):
            qc = qc[:N]
        chg = Pn > 0.0
        dis = Pn < 0.0
        if chg.any():
            if not flag0:
                bad[chg] = 5  # "off" (or "enable", set below: the flag changes)
            else:
                tol_i = _EPS_I * np.abs(i)
                bad[chg & (i_cc < i + tol_i)] = 1
                if quadratic:  # CV binds iff the uncut step mean exceeds v_max
                    bad[chg & (ocv_eff + i * r_eff_n > v_max - _EPS_V)] = 2
                else:
                    bad[chg & (ocv_eff >= v_max - _EPS_V)] = 2
                i_full = (1.0 - s[:-1] + sd_n) * qc / eta_dt_n
                bad[chg & ((i_full < i + tol_i) | (s[1:] > 1.0))] = 3
        if dis.any():
            bad[dis & (ocv_eff + i * r_eff_n < floor_n + _EPS_V)] = 6
            # contraction of the scalar step's iteration, |dI/dOCV| |dOCV/dI|
            kappa = np.abs(i) / root * 0.5 * t.slope[kseg] * dt_n / qc
            bad[dis & ~(kappa <= _KAPPA_MAX)] = 9
        bad[x < sd_n + _EPS_S] = 7
        bad[~np.isfinite(i)] = 4
        if q is not None:
            bad[q[:N] <= 0.0] = 8
        if not flag0:  # the flag turns on where OCV < v_max - recharge_drop at a step's start or end
            _, o, _ = _ocv_at(t, s)
            vr = fast.v_restart
            bad[(o[:-1] < vr) | (o[1:] < vr)] = 10
        nz = np.flatnonzero(bad)
        if nz.size == 0:
            return N, ""
        j = int(nz[0])
        return j, _REASONS[int(bad[j])]

    # initial guess: OCV at the start plus the RC pairs' start values, for every step
    a0 = 0.0
    for pr in pairs:
        a0 += st.v_rc[pr[0]] * pr[5]
    N = n_req
    rp4 = 4.0 * r_eff * P
    p2 = 2.0 * P
    i, _ = solve(np.full(N, fast.ocv(s0) + a0), rp4, p2, P)
    i[~np.isfinite(i)] = 0.0
    if N > 1:  # a predictor: the OCV where those currents take the SOC, the RC pairs at steady state
        gain = np.where(i > 0.0, eta * i, i) * dt / (3600.0 * q0)
        s_mid = s0 + (np.cumsum(gain) - 0.5 * gain)
        guess, _ = solve(np.interp(s_mid, t.sk, t.vk) + rho * i, rp4, p2, P)
        ok = np.isfinite(guess)
        i[ok] = guess[ok]
    truncated = False
    it = 0
    while True:
        it += 1
        s, x, q, qc, tp, rc, a = paths(i, N)
        kseg, m = _ocv_mean(t, s, fast.ocv_mean)
        ocv_eff = m if a is None else m + a
        i_new, root = solve(ocv_eff, rp4, p2, P)
        r = i_new - i
        conv = np.abs(r) <= _TOL * np.abs(i_new)
        frontier = N if conv.all() else int(np.argmin(conv))
        if frontier >= N:
            break
        if frontier == 0:
            if not math.isfinite(i_new[0]):
                break
        else:
            K, _ = violations(frontier + 1, P, i_new, s, x, qc, q, ocv_eff, root, kseg)
            if K < frontier or (K == frontier and not math.isfinite(i_new[K])):
                break
        if it >= _MAX_ITER:
            break
        if it == 2 and frontier + 1 < N:  # drop the tail past a provisional limit
            K2, _ = violations(N, P, i_new, s, x, qc, q, ocv_eff, root, kseg)
            n_new = min(N, K2 + 1 + max(16, K2 // 8))
            if n_new < N:
                N, truncated = n_new, True
                sl = slice(0, N)
                i, i_new, r, P, rp4, p2 = i[sl], i_new[sl], r[sl], P[sl], rp4[sl], p2[sl]
                s, x, ocv_eff, root, kseg = s[:N + 1], x[sl], ocv_eff[sl], root[sl], kseg[sl]
                qc = qc if q is None else qc[sl]
                dt, sd, eta_dt, r_eff, floor, rho = (_cut(v, N) for v in (dt, sd, eta_dt, r_eff, floor, rho))
                pairs = tuple(tuple(_cut(v, N) for v in pr) for pr in pairs)
        i = _newton(i, i_new, r, root, t.slope[kseg], qc, dt, rho)
    # outputs from the last pass, as the scalar step has them: the current from the last
    # solve, the mean OCV and the paths from the iterate before it (equal to <= 1e-13)
    K, reason = violations(N, P, i_new, s, x, qc, q, ocv_eff, root, kseg)
    # the paths from the last currents (as the scalar steps advance the state); the mean
    # OCV of each step stays the one the current was solved with, as in the scalar step
    i_out = np.where(np.isfinite(i_new), i_new, 0.0)
    s, x, q, qc, tp, rc, a = paths(i_out, N)
    if frontier < K:
        K, reason = frontier, "iteration"
    if K == N and N < n_req:
        reason = "truncated" if truncated else reason
    k_stop = K
    if k_stop == 0:
        return _empty(st, n_req, reason)
    ks = slice(0, k_stop)
    dt, sd, r_eff = _cut(dt, k_stop), _cut(sd, k_stop), _cut(r_eff, k_stop)
    i = i_new[ks]
    m = m[ks]
    Pk = P[ks]
    v_mean = (m if a is None else m + a[ks]) + i * r_eff  # m + sum a_k + I R_eff
    _, ocv_s, int_s = _ocv_at(t, s[:k_stop + 1])
    if q is None:
        q_start = q_end = q0
        qc_k = 3600.0 * q0
        cap = np.full(k_stop, q0)
        thr = _seq_sum(st.throughput_ah, np.abs(i) * dt / 3600.0)
        loss_fade = np.zeros(k_stop)
    else:
        q_start, q_end = q[:k_stop], q[1:k_stop + 1]
        qc_k = qc[ks]
        cap = q_end
        thr = tp[1:k_stop + 1]
        loss_fade = 3600.0 * (q_start - q_end) * int_s[1:]
    e_stored = 3600.0 * (q_end * int_s[1:] - q_start * int_s[:-1])
    v_rc_end = np.zeros((k_stop, 2))
    e_rc = np.zeros(k_stop)
    loss_rc = np.zeros(k_stop)
    for (k, r, tau, e, om, g, half_c, ope), (v_a, v_b) in zip(pairs, rc):
        om, ope = _cut(om, k_stop), _cut(ope, k_stop)
        v0v = v_a[ks]
        v1v = v_b[ks]
        v_rc_end[:, k] = v1v
        e_rc = e_rc + half_c * (v1v * v1v - v0v * v0v)
        v_inf = i * r
        d = v0v - v_inf
        loss_rc = loss_rc + (v_inf * v_inf * dt + 2.0 * v_inf * d * tau * om + d * d * tau * 0.5 * om * ope) / r
    loss_r0 = i * i * p.r0_ohm * dt
    loss_coul = np.where(i > 0.0, (1.0 - eta) * i * m * dt, 0.0)
    loss_self = qc_k * sd * m
    loss_total = loss_r0 + loss_rc + loss_coul + loss_self + loss_fade
    v_end = ocv_s[1:] + i * p.r0_ohm + v_rc_end[:, 0] + v_rc_end[:, 1]
    soc = s[1:k_stop + 1].copy()
    new = BatteryState(float(soc[-1]), (float(v_rc_end[-1, 0]), float(v_rc_end[-1, 1])), float(cap[-1]),
                       float(thr[-1]), flag0)
    return StretchResult(k_stop, n_req, new, reason, it, soc, i.copy(), Pk.copy(), v_mean, v_end, loss_total / dt,
                         Pk * dt, e_stored, e_rc, loss_r0, loss_rc, loss_coul, loss_self, loss_fade,
                         v_rc_end, np.array(cap, dtype=float), np.array(thr, dtype=float),
                         np.zeros(k_stop, bool), np.ones(k_stop, bool))


def _newton(i, i_new, r, root, slope, qc, dt, rho):
    """The next iterate: the Picard update plus a Newton correction for the SOC coupling.

    With e = I* - I and E_k = sum_{j<k} gamma_j e_j (the SOC error at step k's start),
    linearising I_k = F(OCV_eff_k) gives e_k = alpha_k (r_k + beta_k E_k) with
    beta = F' slope, gamma = dSOC/dI (without eta: an approximate Jacobian is enough) and
    alpha = 1 / (1 - F' (slope gamma / 2 + rho)), rho = sum g_k R_k the RC pairs' response to
    a lasting change of the current (their coupling, taken as local); then
    E_{k+1} = lambda_k E_k + mu_k, solved by cumulative products. Falls back to the plain
    update if that misbehaves.
    """
    ok = np.isfinite(i_new)
    n = i.size
    out = None
    if not ok.all():
        n = int(np.argmin(ok))
        out = i_new.copy()
        out[n:] = 0.0
        if n == 0:
            return out
    d = -i_new[:n] / root[:n]  # dI/dOCV_eff (quadratic: -I / sqrt(disc); linear: -I / OCV_eff)
    gamma = _cut(dt, n) / (qc if np.isscalar(qc) else qc[:n])
    rho = _cut(rho, n)
    beta = d * slope[:n]
    alpha = 1.0 / (1.0 - (0.5 * gamma) * beta - rho * d)
    ab = alpha * beta
    lam = 1.0 + gamma * ab
    rn = r[:n]
    mu = gamma * alpha * rn
    lc = np.cumprod(lam)
    ec = lc * np.cumsum(mu / lc)  # E_{k+1}
    e_start = np.empty(n)
    e_start[0] = 0.0
    e_start[1:] = ec[:-1]
    nxt = i[:n] + alpha * rn + ab * e_start
    if not (1e-150 < lc.min() and lc.max() < 1e150) or not np.isfinite(nxt[-1]):
        nxt = i_new[:n]
    if out is None:
        return nxt
    out[:n] = nxt
    return out


def _seq_sum(x0: float, d: np.ndarray) -> np.ndarray:
    """x0 + d_0, (x0 + d_0) + d_1, ...: the running sum in the scalar steps' order."""
    c = np.empty(d.size + 1)
    c[0] = x0
    c[1:] = d
    np.cumsum(c, out=c)
    return c[1:]


_REASONS = {1: "cc", 2: "cv", 3: "full", 4: "infeasible", 5: "off", 6: "floor", 7: "soc0", 8: "capacity",
            9: "iteration", 10: "enable"}


# ---- whole paths: stretches where smooth, scalar steps where a limit binds -----------------
@dataclass(frozen=True)
class PathResult:
    """Steps [0, n_done) of a path of N requested powers (``run_path``); arrays of n_done.

    ``n_done`` < N only where a discharge is refused (``battery.step`` not feasible): the
    caller decides what the loads do there. ``limited`` marks steps whose charge the pack
    cut (CC, CV, full, or charging disabled), ``power_w`` is what it accepted.
    """

    n_done: int
    state: BatteryState
    power_w: np.ndarray
    soc: np.ndarray
    voltage_v: np.ndarray
    voltage_end_v: np.ndarray
    loss_j: np.ndarray
    limited: np.ndarray
    scalar_steps: int


def run_path(state: BatteryState, power_w, dt_s, p: BatteryParams, v_floor=None) -> PathResult:
    """``battery.step`` over every requested power in turn, as a caller stepping one by one
    would, with the smooth stretches solved together (:func:`run_stretch`).

    While charging is disabled (a terminated charge), a charge request gets no current:
    such steps are the stretch of the requests with their charge set to zero (the scalar
    step refuses the charge and rests the pack the same way), up to the step where the
    charger would re-enable. Stops before the first discharge the pack cannot deliver.
    """
    st = state if isinstance(state, BatteryState) else BatteryState.initial(p, float(state))
    P = np.array(power_w, dtype=float).ravel()
    n = P.size
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), (n,))
    fl = np.broadcast_to(np.asarray(p.v_min if v_floor is None else v_floor, dtype=float), (n,))
    acc, soc, v, v_end, loss = (np.empty(n) for _ in range(5))
    limited = np.zeros(n, dtype=bool)
    k = 0
    scalar = 0
    while k < n:
        req = P[k:] if st.charging_enabled else np.minimum(P[k:], 0.0)
        res = run_stretch(st, req, dt[k:], p, fl[k:])
        j = res.k_stop
        if j:
            sl = slice(k, k + j)
            acc[sl] = res.power_w
            soc[sl] = res.soc
            v[sl] = res.voltage_v
            v_end[sl] = res.voltage_end_v
            loss[sl] = res.loss_j
            limited[sl] = P[sl] > res.power_w
            st = res.state
            k += j
        if k >= n:
            break
        r = battery_step(st, float(P[k]), float(dt[k]), p, v_floor=float(fl[k]))
        scalar += 1
        if not r.feasible:
            break
        acc[k], soc[k], v[k], v_end[k], loss[k] = r.power_w, r.soc, r.voltage_v, r.voltage_end_v, r.loss_j
        limited[k] = r.limited
        st = r.state
        k += 1
    return PathResult(k, st, acc[:k], soc[:k], v[:k], v_end[:k], loss[:k], limited[:k], scalar)
