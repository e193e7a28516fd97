"""Vectorised battery steps over a *smooth stretch*: N equal steps with no limit binding.

``battery.step`` is called once per grid step by the power bus, ~525,000 Python calls per
simulated year. Most of those steps are smooth: no charge limit binds (CC, CV, full,
charging disabled), no discharge is refused, the charger's on/off flag does not change.
Over such a stretch the N steps are coupled only through the state (SOC path, RC voltages,
throughput/fade), so they can be solved together, by a fixed-point iteration over the
whole stretch (compiled with numba: ``_iterate`` and its kernels, further down):

* guess the currents I_k;
* SOC path from a sequential cumulative sum of the gains (coulombic efficiency and
  self-discharge; capacity from the throughput when fade is on), with the additions in the
  same order as the scalar step (so identical currents give bit-identical SOCs);
* step-mean OCV over [SOC_k, SOC_k+1]: the exact mean of the piecewise-linear table, the
  scalar's own formula inside one segment, ``battery``'s segment-wise integral where a step
  crosses a knot;
* RC voltages from the linear recursion v_{k+1} = e v_k + R (1 - e) I_k;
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
import os
import tempfile
from dataclasses import dataclass

import numba
import numpy as np

from .battery import SECONDS_PER_MONTH, BatteryParams, BatteryState, StepResult
from .battery import step as battery_step

_TOL = 1e-13  # relative tolerance on every current of the stretch
_MAX_ITER = 80
_EPS_I = 1e-11  # relative margin on the charge-current limits (the scalar decides inside it)
_EPS_V = 1e-11  # [V] margin on v_max / v_floor
_EPS_S = 1e-14  # margin on the SOC floor
_KAPPA_MAX = 0.5  # largest per-step contraction of the current's iteration accepted


def _jit(**options):
    """``numba.njit(cache=True, **options)``: compiled once per install, the machine code kept
    in ``__pycache__`` next to this file (numba's own fallback: its user-wide cache
    directory). Where neither is writable (a read-only install and home), numba refuses
    ``cache=True`` outright (RuntimeError: no locator available); the cache then goes to a
    directory of the system's temporary one, and if that fails too the kernels are compiled
    in each process (~6 s, nothing printed)."""
    def deco(f):
        try:
            return numba.njit(cache=True, **options)(f)
        except RuntimeError:
            pass
        old = numba.config.CACHE_DIR
        try:
            tmp = os.path.join(tempfile.gettempdir(), f"raccoonsim-numba-{getattr(os, 'getuid', lambda: 0)()}")
            os.makedirs(tmp, exist_ok=True)
            numba.config.CACHE_DIR = tmp  # read when the function's cache is set up, i.e. now
            return numba.njit(cache=True, **options)(f)
        except (OSError, RuntimeError):
            return numba.njit(**options)(f)
        finally:
            numba.config.CACHE_DIR = old
    return deco


def _reraise_signal(e: SystemError):
    """A kernel's call interrupted by a signal (Ctrl-C, SIGTERM: the CLI's handlers raise
    KeyboardInterrupt): the handler runs inside numba's dispatcher, which then returns with
    the handler's exception set, and CPython reports a SystemError chained to it. Raise the
    handler's exception itself (what the caller expects of an interrupt); anything else as is."""
    cause = e
    while isinstance(cause, SystemError) and cause.__cause__ is not None:
        cause = cause.__cause__
    if cause is not e and not isinstance(cause, SystemError):
        raise cause.with_traceback(None) from None
    raise e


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

    __slots__ = ("const", "cum", "ds", "dv", "inner", "n", "p", "pconst", "pk", "seg", "sk", "slope", "tab", "vk")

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
        # for the kernels: the table's rows, and the present RC pairs' index and (R, tau, C/2)
        # as ``battery._Fast.for_dt`` has them
        self.tab = np.array([self.sk, self.vk, self.dv, self.ds, self.cum, self.slope])
        rc = [(k, r, tau) for k, (r, tau) in enumerate(p._fast._rc) if r > 0.0]
        self.pk = np.array([k for k, _, _ in rc], dtype=np.int64)
        self.pconst = np.array([[r for _, r, _ in rc], [tau for _, _, tau in rc],
                                [0.5 * (tau / r) for _, r, tau in rc]], dtype=float).reshape(3, len(rc))
        self.const = np.array([p.coulombic_efficiency, p.fade_per_full_cycle, p.capacity_ah, p.max_charge_current_a,
                               p.v_max, p._fast.v_restart, p.r0_ohm])


_TABLES: dict[int, _Table] = {}


def _table(p: BatteryParams) -> _Table:
    t = _TABLES.get(id(p))
    if t is None or t.p is not p:
        if len(_TABLES) > 64:
            _TABLES.clear()
        t = _TABLES[id(p)] = _Table(p)
    return t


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
    P = np.ascontiguousarray(power_w, dtype=float).ravel()
    n_req = P.size
    if np.ndim(dt_s) == 0:
        dt = dt0 = float(dt_s)
        if dt < 0.0:
            raise ValueError(f"negative step {dt_s} s")
        try:
            finite, _, _, zero = _check(P, _ONE)
        except SystemError as e:
            _reraise_signal(e)
        zero = 0 if dt == 0.0 and n_req else -1
    else:
        dt = np.ascontiguousarray(dt_s, dtype=float).ravel()
        if dt.size != n_req:
            raise ValueError(f"dt_s has {dt.size} steps for {n_req} powers")
        try:
            finite, dt_min, dt_max, zero = _check(P, dt)
        except SystemError as e:
            _reraise_signal(e)
        if dt_min < 0.0:
            raise ValueError(f"negative step {dt_s} s")
        dt0 = float(dt[0]) if n_req else 1.0
        if n_req and dt_min == dt_max:
            dt = dt0  # all equal: the scalar path
    if not finite:
        raise ValueError("power_w must be finite")
    if v_floor is None:
        floor = p.v_min
    elif np.ndim(v_floor) == 0:
        floor = float(v_floor)
    else:
        floor = np.ascontiguousarray(v_floor, dtype=float).ravel()
        if floor.size != n_req:
            raise ValueError(f"v_floor has {floor.size} steps for {n_req} powers")
    floor0 = floor if np.ndim(floor) == 0 else float(floor[0]) if n_req else p.v_min
    if n_req == 0:
        return _empty(st, 0, "")
    if zero >= 0:
        if zero == 0:
            return _empty(st, n_req, "dt0")
        # the steps before the first zero-length one (the caller steps that one alone)
        n = zero
        res = run_stretch(st, P[:n], dt[:n], p, floor if np.ndim(floor) == 0 else floor[:n])
        return res if res.k_stop < n else dataclasses.replace(res, n=n_req, reason="dt0")
    if st.capacity_ah <= 0.0:
        return _empty(st, n_req, "capacity")
    # probe: step 0 with the scalar step (cheap); a stretch that is not smooth from its first
    # step (e.g. every step of a CC or CV phase) costs one scalar step, not an iteration
    why = probe(st, float(P[0]), dt0, p, floor0)
    if why:
        return _empty(st, n_req, why)
    return _run(st, P, dt, p, floor)


_ONE = np.ones(1)


@_jit()
def _check(P, dt):
    """(every power finite, the smallest and the largest step, the first zero-length step or -1)."""
    finite = True
    for x in P:
        if not np.isfinite(x):
            finite = False
            break
    lo = hi = dt[0] if dt.size else 1.0
    zero = -1
    for k in range(dt.size):
        d = dt[k]
        if d < lo:
            lo = d
        if d > hi:
            hi = d
        if d == 0.0 and zero < 0:
            zero = k
    return finite, lo, hi, zero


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
    """``battery._Fast.for_dt`` for an array of step lengths: the same factors, elementwise
    (``battery._rc_factors`` per step, the same expressions: the same numbers)."""
    pairs = []
    b_sum = 0.0
    for k in range(2):
        r, tau = fast._rc[k]
        if r <= 0.0:
            continue
        try:
            e, om, g, h = _rc_factors_array(dt, tau)
        except SystemError as err:
            _reraise_signal(err)
        pairs.append((k, r, tau, e, om, g, 0.5 * (tau / r), 1.0 + e))
        b_sum = b_sum + r * h
    sd = fast._sd_per_month * dt / SECONDS_PER_MONTH
    return tuple(pairs), b_sum, sd, fast._eta * dt


@_jit(error_model="numpy")
def _rc_factors_array(dt, tau):
    """``battery._rc_factors(dt_k / tau)`` for every step: (e, om, g, h) arrays."""
    n = dt.size
    e, om, g, h = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        x = dt[k] / tau
        e[k] = math.exp(-x)
        o = -math.expm1(-x)
        om[k] = o
        if x < 1e-3:
            hk = x * (0.5 - x * (1.0 / 6.0 - x * (1.0 / 24.0 - x * (1.0 / 120.0 - x / 720.0))))
            g[k] = 1.0 - hk
            h[k] = hk
        else:
            gk = o / x
            g[k] = gk
            h[k] = 1.0 - gk
    return e, om, g, h


def _run(st: BatteryState, P: np.ndarray, dt, p: BatteryParams, floor) -> StretchResult:
    """The iteration over the whole stretch (``_iterate``), from per-step arrays of the step
    lengths, floors and the RC pairs' factors (constants broadcast)."""
    fast = p._fast
    t = _table(p)
    pairs, b_sum, sd, eta_dt = fast.for_dt(dt) if np.ndim(dt) == 0 else _for_dt_array(fast, dt)
    n = P.size
    npr = len(pairs)
    per = np.empty((6, n))  # dt, sd, eta dt, R_eff, floor, rho = sum R_k g_k (see _newton)
    r_eff = p.r0_ohm + b_sum
    per[0], per[1], per[2], per[3], per[4] = dt, sd, eta_dt, r_eff, floor
    pf = np.empty((5, npr, n))  # per pair: e, om, g, 1 + e, R om
    if npr:
        rho = 0.0
        for j, (_, r, _, e, om, g, _, ope) in enumerate(pairs):
            rho = rho + r * g
            pf[0, j], pf[1, j], pf[2, j], pf[3, j], pf[4, j] = e, om, g, ope, r * om
        per[5] = rho
    else:
        per[5] = 0.0
    v1, v2 = st.v_rc
    state = np.array([st.soc, v1, v2, st.capacity_ah, st.throughput_ah, fast.ocv(st.soc)])
    quadratic = not (r_eff <= 0.0 if np.ndim(r_eff) == 0 else (r_eff <= 0.0).any())
    try:
        k_stop, code, it, out, v_rc = _iterate(P, per, pf, t.pk, t.pconst, t.tab, state, t.const,
                                               st.charging_enabled, quadratic)
    except SystemError as e:
        _reraise_signal(e)
    reason = _REASONS.get(code, "")
    if k_stop == 0:
        return _empty(st, n, reason)
    (soc, cur, pw, v_mean, v_end, loss_w, e_term, e_stored, e_rc, loss_r0, loss_rc, loss_coul, loss_self,
     loss_fade, cap, thr) = out
    new = BatteryState(float(soc[-1]), (float(v_rc[-1, 0]), float(v_rc[-1, 1])), float(cap[-1]),
                       float(thr[-1]), st.charging_enabled)
    return StretchResult(k_stop, n, new, reason, it, soc, cur, pw, v_mean, v_end, loss_w, e_term, e_stored, e_rc,
                         loss_r0, loss_rc, loss_coul, loss_self, loss_fade, v_rc, cap, thr,
                         np.zeros(k_stop, bool), np.ones(k_stop, bool))


def _rc_path(i, e, c, v0: float) -> np.ndarray:
    """y_k = e_k y_{k-1} + c_k i_k with y_{-1} = v0 (``e``, ``c``: per step or constants): the
    RC voltage at the end of each step, by the kernel's scan (for tests)."""
    i = np.ascontiguousarray(i, dtype=float)
    e, c = (np.ascontiguousarray(np.broadcast_to(np.asarray(v, dtype=float), i.shape)) for v in (e, c))
    vs, ve = np.empty(i.size), np.empty(i.size)
    _rc_scan(i, e, c, float(v0), vs, ve, i.size)
    return ve


# ---- the jitted iteration -------------------------------------------------------------------
# Why numba here: three sessions of numpy on this solver (issue 5) left the warm 365-day run at
# 1.8-1.95 x the pvlib baseline against a target of 1.5, with the flushes' passes of ~150
# numpy calls on arrays of ~1,000 (dispatch, not arithmetic) ~27 % of the run. The issue
# allows numba where numpy cannot reach the target, with ``cache=True`` (the compile is paid
# once per install; the cached load counts in the end-to-end figures). The kernels below are
# the numpy code's equations written as loops, in the same order of operations where that
# order was sequential (the SOC's running sum, the throughput, the cumulative products), so
# results agree with it to round-off. ``error_model="numpy"``: a division by zero gives inf or
# NaN (as numpy's) instead of raising; ``fastmath`` stays off (it would reorder the sums).
# The small helpers are inlined (``inline="always"``): a call that passes arrays costs their
# reference counts, ~90 ns, more than the helper itself.
_JIT = dict(error_model="numpy", nogil=True)


@_jit(inline="always", **_JIT)
def _bisect_right(sk, s):
    """bisect.bisect_right(sk, s): the number of knots <= s (0 for NaN)."""
    lo, hi = 0, sk.size
    while lo < hi:
        mid = (lo + hi) // 2
        if s < sk[mid]:
            hi = mid
        elif sk[mid] <= s:
            lo = mid + 1
        else:  # NaN
            return 0
    return lo


@_jit(inline="always", **_JIT)
def _ocv(sk, vk, dv, ds, s):
    """``battery._Fast.ocv``: the table interpolated, constant beyond its ends."""
    if s <= sk[0]:
        return vk[0]
    if s >= sk[-1]:
        return vk[-1]
    k = _bisect_right(sk, s) - 1
    return vk[k] + dv[k] * (s - sk[k]) / ds[k]


@_jit(**_JIT)
def _ocv_mean_seg(sk, vk, dv, ds, s0, s1):
    """``battery._Fast.ocv_mean``: the mean of OCV over [s0, s1], segment by segment."""
    n = sk.size
    lo, hi = (s0, s1) if s0 <= s1 else (s1, s0)
    w = hi - lo
    if w <= 0.0:
        return _ocv(sk, vk, dv, ds, lo)
    k = _bisect_right(sk, lo)
    if 0 < k < n and hi < sk[k]:
        j = k - 1
        oa = vk[0] if lo <= sk[0] else vk[j] + dv[j] * (lo - sk[j]) / ds[j]
        ob = vk[j] + dv[j] * (hi - sk[j]) / ds[j]
        return (0.0 + 0.5 * (oa + ob) * w) / w
    total = 0.0
    a = lo
    if a < hi:
        oa = _ocv(sk, vk, dv, ds, a)
        while True:
            k = _bisect_right(sk, a)
            if k >= n:
                b = hi
            else:
                b = sk[k]
                if not b < hi:
                    b = hi
            ob = _ocv(sk, vk, dv, ds, b)
            total += 0.5 * (oa + ob) * (b - a)
            a, oa = b, ob
            if not a < hi:
                break
    return total / w


@_jit(inline="always", **_JIT)
def _segment(sk, s):
    """The table segment holding s (its lower knot's index), clipped to [0, n - 2]; the last for NaN."""
    n = sk.size
    k = _bisect_right(sk, s) - 1
    if s != s:
        k = n - 2
    if k < 0:
        k = 0
    elif k > n - 2:
        k = n - 2
    return k


@_jit(inline="always", **_JIT)
def _ocv_at(sk, vk, dv, ds, cum, s):
    """(OCV(s), integral_0^s OCV) for s clamped to the table, as ``battery._finish`` has them."""
    if s < sk[0]:
        s = sk[0]
    if s > sk[-1]:
        s = sk[-1]
    k = _segment(sk, s)
    if s <= sk[0]:
        o = vk[0]
    elif s >= sk[-1]:
        o = vk[-1]
    else:
        o = vk[k] + dv[k] * (s - sk[k]) / ds[k]
    return o, cum[k] + 0.5 * (vk[k] + o) * (s - sk[k])


@_jit(**_JIT)
def _rc_scan(i, e, c, v0, vs, ve, N):
    """y_k = c_k i_k + e_k y_{k-1} with y_{-1} = v0 over the first N steps: the RC voltage at
    the start (``vs``) and the end (``ve``) of each step."""
    y = v0
    for k in range(N):
        vs[k] = y
        y = c[k] * i[k] + e[k] * y
        ve[k] = y


@_jit(inline="always", **_JIT)
def _solve(quadratic, o, rp4, p2, pw):
    """The scalar step's current for the effective OCV ``o``, and sqrt(disc) (dI/dOCV = -I/that)."""
    if quadratic:
        root = np.sqrt(o * o + rp4)  # NaN where disc < 0: no root
        den = o + root
        i = p2 / den
        if den <= 0.0:
            i = np.nan
        return i, root
    if o > 0.0:
        return pw / o, o
    return (0.0 if pw == 0.0 else np.nan), o


@_jit(**_JIT)
def _paths(i, N, s0, q0, tp0, v_rc0, eta, fade, cap_ah, dt, sd, pk, pe, pc, pg,
           s, x, q, qc, tp, vs, ve, a):
    """SOC path s (N + 1), s + gain x (N), capacity q (N + 1), 3600 Q per step qc,
    throughput tp (N + 1), RC (start, end) paths vs, ve (pair, N), sum v_start g a (N)."""
    s[0] = s0
    if fade > 0.0:
        tp[0] = tp0
        q[0] = q0
        for k in range(N):
            tp[k + 1] = tp[k] + abs(i[k]) * dt[k] / 3600.0  # sequential: the scalar steps' order
            q[k + 1] = max(cap_ah - 0.5 * fade * tp[k + 1], 0.0)
            qc[k] = 3600.0 * q[k]
    else:
        for k in range(N):
            qc[k] = 3600.0 * q0
    for k in range(N):
        ik = i[k]
        gain = (eta * ik if ik > 0.0 else ik) * dt[k] / qc[k]
        x[k] = s[k] + gain  # ((s0 + g0) - sd) + g1 ... as the scalar steps add
        s[k + 1] = x[k] - sd[k]
    for j in range(pk.size):
        _rc_scan(i, pe[j], pc[j], v_rc0[pk[j]], vs[j], ve[j], N)
    for k in range(N):
        acc = 0.0
        for j in range(pk.size):
            acc = vs[j, k] * pg[j, k] if j == 0 else acc + vs[j, k] * pg[j, k]
        a[k] = acc


@_jit(**_JIT)
def _ocv_mean(sk, vk, dv, ds, cum, N, s, kseg, m):
    """(segment of the lower end, mean of OCV over [s_k, s_k+1]) for every step: inside one
    segment the scalar step's own expression, across a knot ``battery``'s segment-wise
    integral. Ends outside [0, 1] (only in the discarded part of a stretch, past a limit) are
    left to the linear formula."""
    g = 0
    for k in range(N):
        s_a, s_b = s[k], s[k + 1]
        lo = min(s_a, s_b)
        hi = max(s_a, s_b)
        if s_a != s_a or s_b != s_b:
            lo = hi = np.nan
        w = hi - lo
        # lo's segment, clipped to the table (the previous step's if lo is still inside it)
        if not (sk[g] <= lo and lo < sk[g + 1]):
            g = _segment(sk, lo)
        kseg[k] = g
        oa = vk[g] + dv[g] * (lo - sk[g]) / ds[g]
        ob = vk[g] + dv[g] * (hi - sk[g]) / ds[g]
        if hi >= sk[g + 1] and hi <= 1.0 and lo >= 0.0:  # a step across a knot
            m[k] = _ocv_mean_seg(sk, vk, dv, ds, s_a, s_b)
        elif w <= 0.0:
            m[k] = oa
        else:
            m[k] = 0.5 * (oa + ob) * w / w


@_jit(**_JIT)
def _violations(N, P, i, s, x, qc, q, fade, ocv_eff, root, kseg, r_eff, sd, eta_dt, floor, dt,
                flag0, quadratic, i_cc, v_max, v_restart, sk, vk, dv, ds, cum, slope):
    """The first step in [0, N) that is not smooth (or N) and why (a ``_REASONS`` code, 0:
    none). Per step the last test that fails sets the code, as the numpy masks did."""
    for k in range(N):
        bad = 0
        pw = P[k]
        ik = i[k]
        if pw > 0.0:
            if not flag0:
                bad = 5  # "off" (or "enable", set below: the flag changes)
            else:
                tol_i = _EPS_I * abs(ik)
                if i_cc < ik + tol_i:
                    bad = 1
                if quadratic:  # CV binds iff the uncut step mean exceeds v_max
                    if ocv_eff[k] + ik * r_eff[k] > v_max - _EPS_V:
                        bad = 2
                elif ocv_eff[k] >= v_max - _EPS_V:
                    bad = 2
                i_full = (1.0 - s[k] + sd[k]) * qc[k] / eta_dt[k]
                if i_full < ik + tol_i or s[k + 1] > 1.0:
                    bad = 3
        elif pw < 0.0:
            if ocv_eff[k] + ik * r_eff[k] < floor[k] + _EPS_V:
                bad = 6
            # contraction of the scalar step's iteration, |dI/dOCV| |dOCV/dI|
            kappa = abs(ik) / root[k] * 0.5 * slope[kseg[k]] * dt[k] / qc[k]
            if not kappa <= _KAPPA_MAX:
                bad = 9
        if x[k] < sd[k] + _EPS_S:
            bad = 7
        if not np.isfinite(ik):
            bad = 4
        if fade > 0.0 and q[k] <= 0.0:
            bad = 8
        if not flag0:  # the flag turns on where OCV < v_max - recharge_drop at a step's start or end
            o0, _ = _ocv_at(sk, vk, dv, ds, cum, s[k])
            o1, _ = _ocv_at(sk, vk, dv, ds, cum, s[k + 1])
            if o0 < v_restart or o1 < v_restart:
                bad = 10
        if bad:
            return k, bad
    return N, 0


@_jit(**_JIT)
def _newton(N, i, i_new, r, root, kseg, slope, qc, dt, rho, out):
    """The next iterate (into ``out``): the Picard update plus a Newton correction for the
    SOC coupling.

    With e = I* - I and E_k = sum_{j<k} gamma_j e_j (the SOC error at step k's start),
    linearising I_k = F(OCV_eff_k) gives e_k = alpha_k (r_k + beta_k E_k) with
    beta = F' slope, gamma = dSOC/dI (without eta: an approximate Jacobian is enough) and
    alpha = 1 / (1 - F' (slope gamma / 2 + rho)), rho = sum g_k R_k the RC pairs' response to
    a lasting change of the current (their coupling, taken as local); then
    E_{k+1} = lambda_k E_k + mu_k, solved by cumulative products. Falls back to the plain
    update if that misbehaves.
    """
    n = N
    for k in range(N):
        if not np.isfinite(i_new[k]):
            n = k
            break
    for k in range(n, N):
        out[k] = 0.0
    if n == 0:
        return
    lc = 1.0
    acc = 0.0
    e_start = 0.0
    lc_ok = True
    for k in range(n):
        d = -i_new[k] / root[k]  # dI/dOCV_eff (quadratic: -I / sqrt(disc); linear: -I / OCV_eff)
        gamma = dt[k] / qc[k]
        beta = d * slope[kseg[k]]
        alpha = 1.0 / (1.0 - (0.5 * gamma) * beta - rho[k] * d)
        ab = alpha * beta
        lam = 1.0 + gamma * ab
        rk = r[k]
        mu = gamma * alpha * rk
        lc = lc * lam  # cumulative product
        if not (1e-150 < lc and lc < 1e150):
            lc_ok = False
        acc = acc + mu / lc  # cumulative sum
        out[k] = i[k] + alpha * rk + ab * e_start
        e_start = lc * acc  # E_{k+1}
    if not lc_ok or not np.isfinite(out[n - 1]):
        for k in range(n):
            out[k] = i_new[k]


@_jit(**_JIT)
def _iterate(P, per, pf, pk, pconst, tab, state, const, flag0, quadratic):
    """The stretch's iteration and its outputs (see ``_run`` for the packed arguments):
    returns (k_stop, reason code, iterations, outputs (16, k_stop): soc, current, power,
    step-mean voltage, end voltage, loss [W], e_terminal, e_stored, e_rc, loss_r0, loss_rc,
    loss_coulombic, loss_self_discharge, loss_fade, capacity, throughput; v_rc (k_stop, 2))."""
    dt, sd, eta_dt, r_eff, floor, rho = per[0], per[1], per[2], per[3], per[4], per[5]
    pe, pom, pg, pope, pc = pf[0], pf[1], pf[2], pf[3], pf[4]
    pr, ptau, phalf = pconst[0], pconst[1], pconst[2]
    sk, vk, dv, ds, cum, slope = tab[0], tab[1], tab[2], tab[3], tab[4], tab[5]
    s0, v_rc0, q0, tp0, ocv_s0 = state[0], state[1:3], state[3], state[4], state[5]
    eta, fade, cap_ah, i_cc, v_max, v_restart, r0 = const[0], const[1], const[2], const[3], const[4], const[5], const[6]
    n_req = P.size
    npr = pk.size
    N = n_req
    rp4 = np.empty(N)
    p2 = np.empty(N)
    for k in range(N):
        rp4[k] = 4.0 * r_eff[k] * P[k]
        p2[k] = 2.0 * P[k]
    # initial guess: OCV at the start plus the RC pairs' start values, for every step
    i = np.empty(N)
    for k in range(N):
        a0 = 0.0
        for j in range(npr):
            a0 += v_rc0[pk[j]] * pg[j, k]
        ik, _ = _solve(quadratic, ocv_s0 + a0, rp4[k], p2[k], P[k])
        i[k] = ik if np.isfinite(ik) else 0.0
    if N > 1:  # a predictor: the OCV where those currents take the SOC, the RC pairs at steady state
        cs = 0.0
        for k in range(N):
            ik = i[k]
            gain = (eta * ik if ik > 0.0 else ik) * dt[k] / (3600.0 * q0)
            cs = cs + gain
            s_mid = s0 + (cs - 0.5 * gain)
            if s_mid <= sk[0]:
                o = vk[0]
            elif s_mid >= sk[-1]:
                o = vk[-1]
            else:
                g = _bisect_right(sk, s_mid) - 1
                o = (vk[g + 1] - vk[g]) / (sk[g + 1] - sk[g]) * (s_mid - sk[g]) + vk[g]  # np.interp's form
            guess, _ = _solve(quadratic, o + rho[k] * ik, rp4[k], p2[k], P[k])
            if np.isfinite(guess):
                i[k] = guess
    s = np.empty(N + 1)
    x = np.empty(N)
    q = np.empty(N + 1)
    qc = np.empty(N)
    tp = np.empty(N + 1)
    vs = np.empty((npr, N))
    ve = np.empty((npr, N))
    a = np.zeros(N)
    kseg = np.empty(N, np.int64)
    m = np.empty(N)
    ocv_eff = np.empty(N)
    i_new = np.empty(N)
    root = np.empty(N)
    r = np.empty(N)
    nxt = np.empty(N)
    truncated = False
    it = 0
    frontier = 0
    while True:
        it += 1
        _paths(i, N, s0, q0, tp0, v_rc0, eta, fade, cap_ah, dt, sd, pk, pe, pc, pg, s, x, q, qc, tp, vs, ve, a)
        _ocv_mean(sk, vk, dv, ds, cum, N, s, kseg, m)
        frontier = N
        for k in range(N):
            o = m[k] + a[k] if npr else m[k]
            ocv_eff[k] = o
            ik, rt = _solve(quadratic, o, rp4[k], p2[k], P[k])
            i_new[k] = ik
            root[k] = rt
            r[k] = ik - i[k]
            if frontier == N and not abs(r[k]) <= _TOL * abs(ik):
                frontier = k
        if frontier >= N:
            break
        if frontier == 0:
            if not np.isfinite(i_new[0]):
                break
        else:
            K, _ = _violations(frontier + 1, P, i_new, s, x, qc, q, fade, ocv_eff, root, kseg, r_eff, sd, eta_dt,
                               floor, dt, flag0, quadratic, i_cc, v_max, v_restart, sk, vk, dv, ds, cum, slope)
            if K < frontier or (K == frontier and not np.isfinite(i_new[K])):
                break
        if it >= _MAX_ITER:
            break
        if it == 2 and frontier + 1 < N:  # drop the tail past a provisional limit
            K2, _ = _violations(N, P, i_new, s, x, qc, q, fade, ocv_eff, root, kseg, r_eff, sd, eta_dt,
                                floor, dt, flag0, quadratic, i_cc, v_max, v_restart, sk, vk, dv, ds, cum, slope)
            n_new = min(N, K2 + 1 + max(16, K2 // 8))
            if n_new < N:
                N, truncated = n_new, True
        _newton(N, i, i_new, r, root, kseg, slope, qc, dt, rho, nxt)
        i, nxt = nxt, i
    # outputs from the last pass, as the scalar step has them: the current from the last
    # solve, the mean OCV and the paths from the iterate before it (equal to <= 1e-13)
    K, code = _violations(N, P, i_new, s, x, qc, q, fade, ocv_eff, root, kseg, r_eff, sd, eta_dt,
                          floor, dt, flag0, quadratic, i_cc, v_max, v_restart, sk, vk, dv, ds, cum, slope)
    # the paths from the last currents (as the scalar steps advance the state); the mean
    # OCV of each step stays the one the current was solved with, as in the scalar step
    for k in range(N):
        nxt[k] = i_new[k] if np.isfinite(i_new[k]) else 0.0
    _paths(nxt, N, s0, q0, tp0, v_rc0, eta, fade, cap_ah, dt, sd, pk, pe, pc, pg, s, x, q, qc, tp, vs, ve, a)
    if frontier < K:
        K, code = frontier, 11  # "iteration"
    if K == N and N < n_req and truncated:
        code = 12  # "truncated"
    ks = K
    out = np.zeros((16, ks))
    soc, cur, pw, v_mean, v_end, loss_w, e_term, e_stored = out[0], out[1], out[2], out[3], out[4], out[5], out[6], out[7]
    e_rc, loss_r0, loss_rc, loss_coul, loss_self, loss_fade, cap, thr = (out[8], out[9], out[10], out[11], out[12],
                                                                      out[13], out[14], out[15])
    v_rc_end = np.zeros((ks, 2))
    _, int_a = _ocv_at(sk, vk, dv, ds, cum, s[0])
    th = tp0
    for k in range(ks):
        ik = i_new[k]
        mk = m[k]
        dtk = dt[k]
        cur[k] = ik
        pw[k] = P[k]
        e_term[k] = P[k] * dtk
        v_mean[k] = (mk + a[k] if npr else mk) + ik * r_eff[k]  # m + sum a_k + I R_eff
        o_b, int_b = _ocv_at(sk, vk, dv, ds, cum, s[k + 1])
        if fade > 0.0:
            q_start, q_end = q[k], q[k + 1]
            qc_k = qc[k]
            thr[k] = tp[k + 1]
            lf = 3600.0 * (q_start - q_end) * int_b
        else:
            q_start = q_end = q0
            qc_k = 3600.0 * q0
            th = th + abs(ik) * dtk / 3600.0
            thr[k] = th
            lf = 0.0
        cap[k] = q_end
        loss_fade[k] = lf
        e_stored[k] = 3600.0 * (q_end * int_b - q_start * int_a)
        for j in range(npr):
            v0v = vs[j, k]
            v1v = ve[j, k]
            v_rc_end[k, pk[j]] = v1v
            e_rc[k] = e_rc[k] + phalf[j] * (v1v * v1v - v0v * v0v)
            rj = pr[j]
            tau = ptau[j]
            om = pom[j, k]
            v_inf = ik * rj
            d = v0v - v_inf
            loss_rc[k] = loss_rc[k] + (v_inf * v_inf * dtk + 2.0 * v_inf * d * tau * om
                                       + d * d * tau * 0.5 * om * pope[j, k]) / rj
        lr0 = ik * ik * r0 * dtk
        lco = (1.0 - eta) * ik * mk * dtk if ik > 0.0 else 0.0
        lsd = qc_k * sd[k] * mk
        loss_r0[k] = lr0
        loss_coul[k] = lco
        loss_self[k] = lsd
        loss_w[k] = (lr0 + loss_rc[k] + lco + lsd + lf) / dtk
        v_end[k] = o_b + ik * r0 + v_rc_end[k, 0] + v_rc_end[k, 1]
        soc[k] = s[k + 1]
        int_a = int_b
    return K, code, it, out, v_rc_end


_REASONS = {1: "cc", 2: "cv", 3: "full", 4: "infeasible", 5: "off", 6: "floor", 7: "soc0", 8: "capacity",
            9: "iteration", 10: "enable", 11: "iteration", 12: "truncated"}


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
