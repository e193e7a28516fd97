"""MPPT charger: the power it extracts from the panel and what reaches the battery.

Two models (``mppt.model``):

``ideal``
    Once settled the tracker extracts a fixed fraction ``tracking_efficiency`` of the
    available MPP power; after the operating point changes it needs ``settling_s``.

``perturb_observe``
    The classic perturb-and-observe (P&O) algorithm (hill climbing on the panel's operating
    voltage; Femia et al. 2005; Esram & Chapman 2007, "Comparison of photovoltaic array
    maximum power point tracking techniques", IEEE Trans. Energy Convers. 22(2),
    doi:10.1109/TEC.2006.874230) is simulated once per scenario on the panel's single-diode
    I-V curve (:func:`perturb_observe`). Every ``po_period_s`` the tracker samples the panel
    power P_k at the voltage V_k it holds, then moves the voltage by ``po_step_v``:

        d_k = d_{k-1}        if P_k > P_{k-1}   (the power rose: keep going)
        d_k = -d_{k-1}       otherwise          (it fell or stayed: turn back)
        V_{k+1} = V_k + d_k * step_v

    In steady state at constant light this settles into the three-level limit cycle
    V0, V0 + dV, V0, V0 - dV (four periods) around the grid voltage V0 of highest power, so
    its mean power is (2 P(V0) + P(V0 + dV) + P(V0 - dV)) / 4 < P_mp: the tracking
    efficiency. :func:`po_characteristics` tabulates it against irradiance and measures the
    settling time after steps of irradiance; :class:`MpptParams` carries the table to the
    bus, which applies it with :func:`tracked_power_at_w`.

For both models the DC-DC stage passes ``charger_efficiency`` of the panel power to the
battery. While unsettled the panel power is modelled as a linear climb from the power it
held before to the new settled value:

    P(t) = P_old + (P_new - P_old) * min(1, (t - t_change) / settling_s)

The panel's I-V curve
---------------------
The single-diode model with the CEC parameters of ``panel.cec_module`` (De Soto et al.
2006, Solar Energy 80(1), doi:10.1016/j.solener.2005.06.010):

    I = I_L - I_0 [exp((V + I R_s) / (n N_s V_th)) - 1] - (V + I R_s) / R_sh

with I_L, I_0, R_s, R_sh, n N_s V_th at the irradiance and cell temperature from
``pvlib.pvsystem.calcparams_cec`` and I(V) solved exactly (Lambert W) by
``pvlib.pvsystem.i_from_v``. The curve is scaled in *current* by
s = ``panel.peak_power_w`` / P_mp,STC(module): the same cells in a different area, or in
parallel. It is the single-diode model with (s I_L, s I_0, R_s / s, R_sh / s), whose
solution is exactly s I(V): voltages (V_oc, V_mp) are unchanged, every power is scaled by
s, so the MPP power is the one :func:`raccoonsim.hardware.panel.pv_cec_power_w` gives the field.
With ``panel.model: pvwatts`` the CEC module's curve still gives the tracker its shape.

References: N. Femia, G. Petrone, G. Spagnuolo, M. Vitelli, "Optimization of perturb and
observe maximum power point tracking method", IEEE Trans. Power Electron. 20(4), 2005,
doi:10.1109/TPEL.2005.850975. T. Esram, P. L. Chapman, IEEE Trans. Energy Convers. 22(2),
2007, doi:10.1109/TEC.2006.874230.
"""

from __future__ import annotations

import functools
import math
from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np
import pvlib

from ..schema.scenario import Mppt, Panel

DARK_W_M2 = 0.5  # [W/m2] below this the panel is dark (the single-diode equations are singular at 0)
STC_W_M2 = 1000.0  # [W/m2] standard test conditions
STC_C = 25.0  # [degC]
DEFAULT_LEVELS_W_M2 = (20.0, 50.0, 100.0, 200.0, 500.0, 1000.0)
SETTLE_BAND = 0.02  # settled: the panel power stays within 2 % of the new MPP power
_VMP_TABLE_W_M2 = tuple(float(x) for x in np.geomspace(DARK_W_M2, 1500.0, 61))


# ---- the I-V curve ---------------------------------------------------------------------------
def _module_params(module: str) -> tuple[dict[str, float], float]:
    """CEC parameters of ``module`` and its unscaled STC MPP power [W] (shared with :mod:`solar`)."""
    from .panel import cec_params

    return cec_params(module)


def _sd_params(module: str, irradiance_w_m2, cell_temp_c):
    """Single-diode parameters (I_L, I_0, R_s, R_sh, nNsVth) of the *unscaled* module, and the lit mask.

    Dark entries (E <= ``DARK_W_M2``) get the parameters at ``DARK_W_M2`` (finite) and
    ``lit = False``; callers zero their current.
    """
    params, _ = _module_params(module)
    e = np.asarray(irradiance_w_m2, dtype=float)
    t = np.asarray(cell_temp_c, dtype=float)
    e, t = np.broadcast_arrays(e, t)
    lit = e > DARK_W_M2
    il, io, rs, rsh, nv = pvlib.pvsystem.calcparams_cec(np.where(lit, e, DARK_W_M2), t, **params)
    shape = e.shape
    sd = tuple(np.broadcast_to(np.asarray(x, dtype=float), shape).copy() for x in (il, io, rs, rsh, nv))
    return sd, lit


def _v_oc(sd, lit) -> np.ndarray:
    """Open-circuit voltage [V] (0 in the dark): ``pvlib.pvsystem.v_from_i`` at I = 0."""
    voc = np.asarray(pvlib.pvsystem.v_from_i(np.zeros_like(sd[0]), *sd), dtype=float)
    return np.where(lit, np.maximum(voc, 0.0), 0.0)


def _current_a(v, sd, lit, voc, scale: float) -> np.ndarray:
    """Panel current [A] at voltage ``v``: s I(V) for 0 <= V <= V_oc, 0 beyond V_oc and in the dark."""
    v = np.clip(np.asarray(v, dtype=float), 0.0, voc)
    i = np.asarray(pvlib.pvsystem.i_from_v(v, *sd), dtype=float)
    return np.where(lit, np.maximum(i, 0.0), 0.0) * scale


def _mpp(sd, lit) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unscaled (V_mp, I_mp, P_mp) from ``pvlib.pvsystem.max_power_point`` (Newton, as :mod:`solar`); 0 in the dark."""
    mpp = pvlib.pvsystem.max_power_point(*sd, method="newton")
    out = []
    for k in ("v_mp", "i_mp", "p_mp"):
        out.append(np.where(lit, np.maximum(np.asarray(mpp[k], dtype=float), 0.0), 0.0))
    return out[0], out[1], out[2]


def current_scale(module: str, peak_power_w: float) -> float:
    """s = P_stc,panel / P_mp,STC(module): the factor on every current (cells in parallel)."""
    _, stc = _module_params(module)
    return float(peak_power_w) / stc


@dataclass(frozen=True)
class IvCurve:
    """The panel's I-V curve at one irradiance and cell temperature, scaled to ``peak_power_w``.

    Calling it gives the power P(V) = V s I(V) [W] (0 beyond V_oc and in the dark);
    :meth:`current_a` gives s I(V). ``v_mp_v``, ``i_mp_a``, ``p_mp_w`` are pvlib's
    ``max_power_point`` (V_mp unscaled, I_mp and P_mp times s).
    """

    module: str
    irradiance_w_m2: float
    cell_temp_c: float
    peak_power_w: float
    scale: float
    v_oc_v: float
    v_mp_v: float
    i_mp_a: float
    p_mp_w: float
    _sd: tuple = field(repr=False, compare=False)
    _lit: bool = field(repr=False, compare=False)

    def current_a(self, voltage_v):
        return _current_a(voltage_v, self._sd, self._lit, self.v_oc_v, self.scale)

    def __call__(self, voltage_v):
        v = np.clip(np.asarray(voltage_v, dtype=float), 0.0, self.v_oc_v)
        return v * self.current_a(v)


def iv_curve(module: str, irradiance_w_m2: float, cell_temp_c: float, peak_power_w: float) -> IvCurve:
    """The single-diode I-V curve of CEC ``module`` at (E, T_cell), current-scaled to ``peak_power_w``."""
    sd, lit = _sd_params(module, float(irradiance_w_m2), float(cell_temp_c))
    voc = _v_oc(sd, lit)
    vmp, imp, pmp = _mpp(sd, lit)
    s = current_scale(module, peak_power_w)
    return IvCurve(module, float(irradiance_w_m2), float(cell_temp_c), float(peak_power_w), s, float(voc),
                   float(vmp), float(imp) * s, float(pmp) * s, tuple(float(x) for x in sd), bool(lit))


def mpp_voltage_v(module: str, irradiance_w_m2, cell_temp_c=STC_C):
    """V_mp [V] of ``module`` (arrays broadcast; 0 in the dark): the voltage at which a tracking panel delivers.

    Current scaling does not change it. Exact (pvlib ``max_power_point``); for many scalar
    calls use :meth:`MpptParams.panel_voltage_at`, a table at 25 degC.
    """
    sd, lit = _sd_params(module, irradiance_w_m2, cell_temp_c)
    vmp, _, _ = _mpp(sd, lit)
    return float(vmp) if np.ndim(vmp) == 0 else vmp


# ---- perturb and observe ---------------------------------------------------------------------
@dataclass(frozen=True)
class PoTrace:
    """A P&O run: per period k, held over [t_k, t_k + period).

    ``voltage_v`` and ``power_w`` are (n,) for one tracker or (n, m) for m trackers run side by
    side; ``mpp_power_w`` and ``irradiance_w_m2`` broadcast with them.
    """

    t_s: np.ndarray
    voltage_v: np.ndarray
    power_w: np.ndarray
    mpp_power_w: np.ndarray
    irradiance_w_m2: np.ndarray

    def efficiency(self, start: int = 0, stop: int | None = None):
        """Tracking efficiency over periods [start, stop): sum P / sum P_mp (per tracker)."""
        p = self.power_w[start:stop]
        pm = np.broadcast_to(self.mpp_power_w, self.power_w.shape)[start:stop]
        return p.sum(axis=0) / pm.sum(axis=0)


def _po_loop(sd, lit, voc, scale: float, step_v: float, v_start: np.ndarray, direction: int):
    """The P&O recursion over periods (rows of the (n, m) parameter arrays); m trackers at once.

    The voltage stays on the grid V = v_start + i step_v (integer i, so no drift), within
    [0, V_oc]: the converter cannot pull the panel above open circuit (a commanded step past
    the last grid point below V_oc is not taken, the power does not rise, the tracker turns).
    """
    n, m = voc.shape
    lo = np.ceil(-v_start / step_v - 1e-9)
    i = np.zeros(m)
    d = np.full(m, float(np.sign(direction) or 1.0))
    p_prev = np.full(m, -np.inf)
    volts = np.empty((n, m))
    power = np.empty((n, m))
    for k in range(n):
        hi = np.floor((voc[k] - v_start) / step_v + 1e-9)
        i = np.maximum(np.minimum(i, hi), lo)
        v = np.clip(v_start + i * step_v, 0.0, voc[k])
        cur = np.asarray(pvlib.pvsystem.i_from_v(v, sd[0][k], sd[1][k], sd[2][k], sd[3][k], sd[4][k]), dtype=float)
        p = np.where(lit[k], np.maximum(v * cur, 0.0), 0.0) * scale
        volts[k] = v
        power[k] = p
        d = np.where(p > p_prev, d, -d)
        p_prev = p
        i = i + d
    return volts, power


def perturb_observe(module: str, irradiance_w_m2, cell_temp_c, peak_power_w: float, step_v: float, period_s: float,
                    v_start=None, n_periods: int | None = None, direction: int = 1) -> PoTrace:
    """Simulate P&O on the scaled single-diode curve of ``module`` (see the module docstring).

    ``irradiance_w_m2``: one value per period, shape (n,) or (n, m), or a callable of the
    period start times t_k = k ``period_s`` (called once with the array, returns (n,)).
    ``cell_temp_c``: scalar or broadcastable to the irradiance. ``v_start``: the voltage held
    in the first period, scalar or (m,) for m trackers side by side (default 0.8 V_oc at
    STC, a common P&O starting point); the first move is in ``direction`` (+1 up).
    Period k: hold V_k, sample P_k = V_k I(V_k; E_k, T_k), move (the rule above).
    """
    if callable(irradiance_w_m2):
        if n_periods is None:
            raise ValueError("n_periods is needed with an irradiance function")
        t = np.arange(n_periods) * period_s
        e = np.broadcast_to(np.asarray(irradiance_w_m2(t), dtype=float), (n_periods,))
    else:
        e = np.asarray(irradiance_w_m2, dtype=float)
        if e.ndim == 0:
            if n_periods is None:
                raise ValueError("n_periods is needed with a constant irradiance")
            e = np.full(n_periods, float(e))
        if n_periods is not None:
            e = e[:n_periods]
    n = e.shape[0]
    if v_start is None:
        v_start = 0.8 * iv_curve(module, STC_W_M2, STC_C, peak_power_w).v_oc_v
    vs = np.atleast_1d(np.asarray(v_start, dtype=float))
    m = vs.shape[0]
    e2 = e if e.ndim == 2 else e[:, None]
    shape = (n, max(m, e2.shape[1]))
    e2 = np.broadcast_to(e2, shape)
    t = np.asarray(cell_temp_c, dtype=float)
    t2 = np.broadcast_to(t[:, None] if t.ndim == 1 else t, shape)  # one value per period, or per tracker too
    vs = np.broadcast_to(vs, (shape[1],))
    sd, lit = _sd_params(module, e2, t2)
    voc = _v_oc(sd, lit)
    s = current_scale(module, peak_power_w)
    volts, power = _po_loop(sd, lit, voc, s, float(step_v), vs, direction)
    pmp = _mpp(sd, lit)[2] * s
    t_s = np.arange(n) * float(period_s)
    squeeze = np.ndim(v_start) == 0 and e.ndim == 1
    if squeeze:
        return PoTrace(t_s, volts[:, 0], power[:, 0], pmp[:, 0], e2[:, 0].copy())
    return PoTrace(t_s, volts, power, pmp, np.array(e2))


def steady_state_efficiency(voltage_v: np.ndarray, power_w: np.ndarray, mpp_power_w, max_cycle: int = 16):
    """Mean P / P_mp over whole limit cycles at the end of a constant-light run (per column).

    The cycle length c is the smallest c <= ``max_cycle`` such that the last 4 ``max_cycle``
    voltages repeat with period c (exact: the voltage grid is exact); the mean is over the
    largest whole number of cycles in that window. No cycle found: the whole window's mean.
    """
    v = np.atleast_2d(np.asarray(voltage_v, dtype=float).T).T
    p = np.atleast_2d(np.asarray(power_w, dtype=float).T).T
    pm = np.broadcast_to(np.atleast_2d(np.asarray(mpp_power_w, dtype=float).T).T, p.shape)
    w = min(4 * max_cycle, v.shape[0])
    out = np.empty(v.shape[1])
    for j in range(v.shape[1]):
        vw, pw = v[-w:, j], p[-w:, j]
        n_use = w
        for c in range(1, max_cycle + 1):
            if c < w and np.array_equal(vw[c:], vw[:-c]):
                n_use = (w // c) * c
                break
        out[j] = pw[-n_use:].mean() / pm[-1, j] if pm[-1, j] > 0 else 0.0
    return out if np.ndim(voltage_v) == 2 else float(out[0])


def settling_time_s(power_w: np.ndarray, mpp_power_w, period_s: float, band: float = SETTLE_BAND,
                    tail: int = 64):
    """Time after a step (row 0 = first period at the new light) until P stays within ``band`` of P_mp.

    t_settle = k_s period_s, with k_s the first period from which every sampled power in the
    run satisfies P_k >= (1 - band) P_mp (P never exceeds P_mp), i.e. the power held from
    t_step + k_s period_s onwards is settled; 0 if already within at the step. The run must
    go on for at least ``tail`` periods after k_s (several limit cycles, which last at most 16
    periods), else inf: the tracker never settles (e.g. its limit cycle itself leaves the band).
    """
    p = np.atleast_2d(np.asarray(power_w, dtype=float).T).T
    pm = np.broadcast_to(np.atleast_2d(np.asarray(mpp_power_w, dtype=float).T).T, p.shape)
    ok = p >= (1.0 - band) * pm - 1e-15
    n = p.shape[0]
    out = np.empty(p.shape[1])
    for j in range(p.shape[1]):
        bad = np.flatnonzero(~ok[:, j])
        k_s = bad[-1] + 1 if bad.size else 0
        out[j] = k_s * period_s if n - k_s >= tail else math.inf
    return out if np.ndim(power_w) == 2 else float(out[0])


@dataclass(frozen=True)
class PoCharacteristics:
    """What a P&O tracker does on a given panel, from :func:`po_characteristics`.

    ``tracking_efficiency[i]``: steady-state mean P / P_mp at ``irradiance_w_m2[i]``,
    averaged over the grid phases. ``settling_s``: the worst settling time over every step
    between two different levels and every phase. ``settling_by_step_s[a, b]``: the worst
    over phases for the step from level a to level b (0 on the diagonal).
    ``efficiency_by_phase[i, j]``: level i, phase j; ``v_start_v[j]``: phase j's start voltage.
    """

    irradiance_w_m2: np.ndarray
    tracking_efficiency: np.ndarray
    settling_s: float
    settling_by_step_s: np.ndarray
    efficiency_by_phase: np.ndarray
    v_start_v: np.ndarray
    step_v: float
    period_s: float
    band: float


def po_characteristics(module: str, peak_power_w: float, step_v: float, period_s: float,
                       irradiance_levels=DEFAULT_LEVELS_W_M2, cell_temp_c: float = STC_C, *,
                       n_phases: int = 8, band: float = SETTLE_BAND) -> PoCharacteristics:
    """Steady-state tracking efficiency per irradiance level and the settling time after irradiance steps.

    Method: one batch of trackers, each started at v_start_j = 0.8 V_oc,STC + (j / n_phases)
    step_v, j = 0..n_phases-1 (the P&O voltage grid's phase relative to V_mp is set by where
    the tracker started, so the table averages over uniformly spread phases). For every ordered
    pair of levels (a, b), a tracker runs N periods at a (from v_start, reaching a's limit
    cycle: N = 2 ceil(V_oc,STC / step_v) + 64 is enough to climb the whole curve twice and
    watch the cycle for 64 periods), then N periods at b. The level-a efficiency is
    :func:`steady_state_efficiency` at the end of the (a, a) run; the settling time of a -> b
    (a != b) is :func:`settling_time_s` of the second half: the time after the step until
    every later sampled power is >= (1 - band) P_mp(b) (and stays so for >= 64 periods).
    The tracker starts each step from its steady operating point at the old level; the
    result is the worst over phases (``settling_by_step_s``) and over steps (``settling_s``).

    The efficiencies and times do not depend on ``peak_power_w`` (the current scaling
    multiplies P and P_mp alike).
    """
    levels = np.sort(np.asarray(irradiance_levels, dtype=float))
    if np.any(levels <= DARK_W_M2):
        raise ValueError(f"irradiance levels must be above {DARK_W_M2} W/m2")
    nl = levels.size
    voc_stc = iv_curve(module, STC_W_M2, cell_temp_c, peak_power_w).v_oc_v
    v_start = 0.8 * voc_stc + step_v * np.arange(n_phases) / n_phases
    n_half = 2 * math.ceil(voc_stc / step_v) + 64
    a_idx, b_idx = np.meshgrid(np.arange(nl), np.arange(nl), indexing="ij")
    a_idx, b_idx = a_idx.ravel(), b_idx.ravel()  # pair p = a * nl + b
    n_pairs = a_idx.size
    sched = np.empty((2 * n_half, n_pairs * n_phases))
    sched[:n_half] = np.repeat(levels[a_idx], n_phases)
    sched[n_half:] = np.repeat(levels[b_idx], n_phases)
    vs = np.tile(v_start, n_pairs)
    tr = perturb_observe(module, sched, cell_temp_c, peak_power_w, step_v, period_s, v_start=vs)
    second = slice(n_half, None)
    eff = steady_state_efficiency(tr.voltage_v[second], tr.power_w[second], tr.mpp_power_w[second])
    settle = settling_time_s(tr.power_w[second], tr.mpp_power_w[second], period_s, band)
    eff = eff.reshape(n_pairs, n_phases)
    settle = settle.reshape(nl, nl, n_phases).max(axis=2)
    diag = a_idx == b_idx
    eff_phase = eff[diag]  # (nl, n_phases)
    np.fill_diagonal(settle, 0.0)
    worst = float(settle.max()) if nl > 1 else 0.0
    arrays = [levels, eff_phase.mean(axis=1), settle, eff_phase, v_start]
    for a in arrays:
        a.setflags(write=False)
    return PoCharacteristics(arrays[0], arrays[1], worst, arrays[2], arrays[3], arrays[4], float(step_v),
                             float(period_s), float(band))


#: Bump when the P&O simulation changes, so characteristics cached on disk by older code are not reused.
PO_ALGORITHM_VERSION = 1


@functools.lru_cache(maxsize=32)
def _po_characteristics_cached(module: str, peak_power_w: float, step_v: float, period_s: float,
                               levels: tuple[float, ...], cell_temp_c: float) -> PoCharacteristics:
    """:func:`po_characteristics`, memoised in the process and in the user cache directory.

    The simulation costs ~0.4 s; its few numbers are kept next to the shading tables
    (``RACCOONSIM_CACHE_DIR``, see :func:`raccoonsim.canopy.cache_dir`), keyed by a hash of
    every argument, pvlib's version and :data:`PO_ALGORITHM_VERSION`.
    """
    import hashlib
    import json
    import os
    import tempfile

    from ..cache import cache_dir

    key = json.dumps([module, peak_power_w, step_v, period_s, list(levels), cell_temp_c, pvlib.__version__,
                      PO_ALGORITHM_VERSION])
    where = cache_dir()
    path = where / f"po-{hashlib.sha256(key.encode()).hexdigest()[:32]}.npz" if where is not None else None
    if path is not None and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                return PoCharacteristics(z["irradiance_w_m2"], z["tracking_efficiency"], float(z["settling_s"]),
                                         z["settling_by_step_s"], z["efficiency_by_phase"], z["v_start_v"],
                                         float(z["step_v"]), float(z["period_s"]), float(z["band"]))
        except Exception:  # a damaged cache file is only a lost speed-up
            pass
    ch = po_characteristics(module, peak_power_w, step_v, period_s, levels, cell_temp_c)
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".po-", suffix=".npz")
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, irradiance_w_m2=ch.irradiance_w_m2, tracking_efficiency=ch.tracking_efficiency,
                         settling_s=ch.settling_s, settling_by_step_s=ch.settling_by_step_s,
                         efficiency_by_phase=ch.efficiency_by_phase, v_start_v=ch.v_start_v, step_v=ch.step_v,
                         period_s=ch.period_s, band=ch.band)
            os.replace(tmp, path)
        except OSError:
            pass
    return ch


@functools.lru_cache(maxsize=32)
def _vmp_table(module: str) -> tuple[float, ...]:
    return tuple(float(v) for v in mpp_voltage_v(module, np.asarray(_VMP_TABLE_W_M2), STC_C))


# ---- scalar fast paths -------------------------------------------------------------------------
# The bus evaluates the tracker once per integration piece (~50,000 times a simulated month) on
# Python floats. np.interp and np.log on 0-d arrays cost microseconds there; these helpers give
# the same numbers from Python floats: ``_Interp`` is np.interp's own arithmetic (slope
# (fp[j+1] - fp[j]) / (xp[j+1] - xp[j]), then slope (x - xp[j]) + fp[j]; NaN in, NaN out; the
# end values beyond the knots), and the logarithm stays numpy's (np.log of a Python float is
# the same ufunc loop as on an array; math.log can differ from it in the last bit).
_np_log = np.log
_f64 = np.float64


class _Interp:
    """np.interp(x, xp, fp) for one Python float x, the knots held as Python floats (len >= 2)."""

    __slots__ = ("xp", "fp", "slopes", "first", "last", "n1")

    def __init__(self, xp, fp):
        self.xp = tuple(float(x) for x in np.asarray(xp, dtype=float))
        self.fp = tuple(float(y) for y in np.asarray(fp, dtype=float))
        xp_, fp_ = self.xp, self.fp
        self.slopes = tuple((fp_[j + 1] - fp_[j]) / (xp_[j + 1] - xp_[j]) for j in range(len(xp_) - 1))
        self.first, self.last, self.n1 = fp_[0], fp_[-1], len(xp_) - 1

    def __call__(self, x: float) -> float:
        if x != x:
            return x
        j = bisect_right(self.xp, x) - 1  # xp[j] <= x < xp[j + 1]
        if j < 0:
            return self.first
        if j >= self.n1:
            return self.last
        xp, fp = self.xp, self.fp
        if xp[j] == x:
            return fp[j]
        slope = self.slopes[j]
        y = slope * (x - xp[j]) + fp[j]
        if y != y:  # as numpy: try from the other end, then a flat segment's value
            y = slope * (x - xp[j + 1]) + fp[j + 1]
            if y != y and fp[j] == fp[j + 1]:
                y = fp[j]
        return y


@functools.lru_cache(maxsize=32)
def _vmp_interp(module: str) -> _Interp:
    """V_mp in ln E (the table of :meth:`MpptParams.panel_voltage_at`) for scalar calls."""
    return _Interp(np.log(_VMP_TABLE_W_M2), _vmp_table(module))


# ---- what the bus uses -------------------------------------------------------------------------
@dataclass(frozen=True)
class MpptParams:
    """The MPPT as the bus uses it.

    ``tracking_efficiency`` and ``settling_s``: ``ideal``, the scenario's values;
    ``perturb_observe``, the simulated table's efficiency at 1000 W/m2 and the worst
    settling time (:func:`po_characteristics`). Use :meth:`efficiency_at` (or
    :func:`tracked_power_at_w`) for the irradiance-dependent efficiency, and
    :meth:`panel_voltage_at` for the panel voltage at which the power flows.
    """

    tracking_efficiency: float
    settling_s: float
    charger_efficiency: float
    model: str = "ideal"
    peak_power_w: float = 2.0
    module: str = "Lumeta_LEF028B"
    table_irradiance_w_m2: tuple[float, ...] = ()
    table_efficiency: tuple[float, ...] = ()

    @classmethod
    def from_scenario(cls, m: Mppt, panel: Panel | None = None) -> MpptParams:
        """From the scenario's ``mppt`` and ``panel`` sections (``panel`` None: the default panel).

        ``perturb_observe``: :func:`po_characteristics` at 25 degC over the default levels
        (20-1000 W/m2), on ``panel.cec_module`` scaled to ``panel.peak_power_w``; cached.
        """
        if panel is None:
            panel = Panel()
        if m.model == "perturb_observe":
            ch = _po_characteristics_cached(panel.cec_module, float(panel.peak_power_w), float(m.po_step_v),
                                            float(m.po_period_s), DEFAULT_LEVELS_W_M2, STC_C)
            levels = tuple(float(x) for x in ch.irradiance_w_m2)
            table = tuple(float(x) for x in ch.tracking_efficiency)
            eta_stc = float(np.interp(math.log(STC_W_M2), np.log(levels), table))
            return cls(eta_stc, ch.settling_s, m.charger_efficiency, "perturb_observe", float(panel.peak_power_w),
                       panel.cec_module, levels, table)
        return cls(m.tracking_efficiency, m.settling_s, m.charger_efficiency, "ideal", float(panel.peak_power_w),
                   panel.cec_module)

    @functools.cached_property
    def _efficiency_interp(self) -> _Interp | None:
        """The efficiency table in ln E for scalar calls (None: no table, or one np.interp treats apart)."""
        xp, fp = self.table_irradiance_w_m2, self.table_efficiency
        if len(fp) < 2 or len(xp) != len(fp):
            return None
        return _Interp(np.log(xp), fp)

    def efficiency_at(self, irradiance_w_m2):
        """Settled tracking efficiency at ``irradiance_w_m2``: the table interpolated linearly in
        ln E, clamped to its end values outside it (``ideal``: the constant)."""
        t = type(irradiance_w_m2)
        if t is float or t is _f64 or t is int:  # scalar fast path (the same numbers as below)
            if not self.table_efficiency:
                return float(self.tracking_efficiency)
            f = self._efficiency_interp
            if f is not None:
                e = float(irradiance_w_m2)
                return f(float(_np_log(DARK_W_M2 if e <= DARK_W_M2 else e)))  # np.maximum(e, DARK), NaN kept
        e = np.asarray(irradiance_w_m2, dtype=float)
        if not self.table_efficiency:
            out = np.full(e.shape, self.tracking_efficiency)
        else:
            le = np.log(np.maximum(e, DARK_W_M2))
            out = np.interp(le, np.log(self.table_irradiance_w_m2), self.table_efficiency)
        return float(out) if out.ndim == 0 else out

    def panel_voltage_at(self, available_w):
        """Panel voltage [V] while it delivers ``available_w`` at its MPP: V_mp of the CEC curve at the
        effective irradiance E = 1000 available / peak_power_w, 25 degC (a 61-point table in
        ln E from 0.5 to 1500 W/m2, clamped above; 0 V in the dark). A hot cell's real V_mp is
        lower (about -0.4 %/K); only the sensor uses this voltage, and its power reading does
        not depend on it to first order: it derives I = P / V, then reads V_bus I ~ P."""
        t, tp = type(available_w), type(self.peak_power_w)
        if (t is float or t is _f64 or t is int) and (tp is float or tp is int):  # scalar fast path
            f = _vmp_interp(self.module)
            e = STC_W_M2 * float(available_w) / self.peak_power_w
            return f(float(_np_log(e))) if e > DARK_W_M2 else 0.0
        p = np.asarray(available_w, dtype=float)
        e = STC_W_M2 * p / self.peak_power_w
        table = _vmp_table(self.module)
        v = np.interp(np.log(np.maximum(e, DARK_W_M2)), np.log(_VMP_TABLE_W_M2), table)
        v = np.where(e > DARK_W_M2, v, 0.0)
        return float(v) if v.ndim == 0 else v


def tracked_power_at_w(available_w, params: MpptParams, peak_power_w: float | None = None):
    """Settled panel power with the irradiance-dependent efficiency: eta(E_eff) * P_mpp.

    E_eff = 1000 W/m2 * available_w / peak_power_w (default ``params.peak_power_w``) is the
    irradiance that gives this MPP power at 25 degC. Approximation: the table is computed at
    25 degC; a hot cell's lower power reads as a lower E_eff, and temperature's effect on the
    curve's shape (hence on the efficiency, which varies by < 0.1 % over 20-1000 W/m2 at the
    defaults) is ignored.
    """
    peak = params.peak_power_w if peak_power_w is None else peak_power_w
    t, tp = type(available_w), type(peak)
    if (t is float or t is _f64 or t is int) and (tp is float or tp is int):  # scalar fast path, same numbers
        p = float(available_w)
        return p * float(params.efficiency_at(STC_W_M2 * p / peak))
    p = np.asarray(available_w, dtype=float)
    out = p * params.efficiency_at(STC_W_M2 * p / peak)
    return float(out) if out.ndim == 0 else out


def unsettled_power_w(previous_w, settled_w, elapsed_s, settling_s: float):
    """Panel power ``elapsed_s`` after a change of operating point (linear climb)."""
    if isinstance(elapsed_s, float) and isinstance(settled_w, float) and isinstance(previous_w, float):
        if settling_s <= 0 or elapsed_s >= settling_s:
            return settled_w
        frac = max(elapsed_s / settling_s, 0.0)
        return previous_w + (settled_w - previous_w) * frac
    if settling_s <= 0:
        return np.asarray(settled_w, dtype=float)
    frac = np.clip(np.asarray(elapsed_s, dtype=float) / settling_s, 0.0, 1.0)
    return np.asarray(previous_w, dtype=float) + (np.asarray(settled_w, dtype=float)
                                                  - np.asarray(previous_w, dtype=float)) * frac


def battery_side_w(panel_w, charger_efficiency: float):
    """Power the charger delivers toward the battery: eta_charger * P_panel (floats or arrays)."""
    return charger_efficiency * panel_w


def panel_for_battery_side_w(battery_side_w, charger_efficiency: float):
    """Inverse of :func:`battery_side_w`: the panel power that delivers ``battery_side_w``."""
    return battery_side_w / charger_efficiency


def charger_loss_w(panel_w, charger_efficiency: float):
    """Power lost in the charger: P_panel * (1 - eta_charger)."""
    return panel_w * (1.0 - charger_efficiency)
