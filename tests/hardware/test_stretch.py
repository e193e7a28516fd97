"""run_stretch (vectorised smooth stretches) against N sequential battery.step calls."""

from __future__ import annotations

import dataclasses
import timeit

import numpy as np
import pytest

from raccoonsim.hardware import battery as bat
from raccoonsim.hardware.stretch import run_path, run_stretch
from raccoonsim.schema.scenario import Scenario

DT = 60.0
RTOL = 1e-10
# a term that is itself rounding noise of the scalar step (e.g. the RC energy change in a
# steady state, the stored-energy difference of a step near zero power) is compared to the
# step's energy turnover and to the pack's stored energy (e_stored_j is the difference of
# two ~27 kJ numbers: one ulp is ~4e-12 J, 1e-10 of a 0.04 J rest step):
# |diff| <= RTOL |ref| + FLOOR * turnover + ULP_PACK * stored
FLOOR = 1e-13
ULP_PACK = 1e-15
PLAIN = ("soc", "power_w", "voltage_v", "voltage_end_v", "current_a")
ENERGY = ("e_terminal_j", "e_stored_j", "e_rc_stored_j", "loss_r0_j", "loss_rc_j", "loss_coulombic_j",
          "loss_self_discharge_j", "loss_fade_j")


def params(**kw) -> bat.BatteryParams:
    return dataclasses.replace(bat.BatteryParams.from_scenario(Scenario().battery), **kw)


VARIANTS = {
    "default_1rc": params(),
    "2rc_fade_sd": params(rc_resistance_ohm=(0.04, 0.03), rc_time_constant_s=(30.0, 1000.0),
                          fade_per_full_cycle=0.01, self_discharge_per_month=0.05),
    "no_rc": params(rc_resistance_ohm=(0.0, 0.0)),
    "2rc_fast_tau": params(rc_resistance_ohm=(0.05, 0.02), rc_time_constant_s=(2.0, 200.0),
                           coulombic_efficiency=0.98),
}


def sequential(st, power, p, v_floor, dt=DT):
    """battery.step in a row up to (and including) the first step that is not smooth."""
    out = []
    n = len(power)
    dts = np.broadcast_to(np.asarray(dt, dtype=float), (n,))
    floors = np.broadcast_to(np.asarray(v_floor, dtype=float), (n,))
    for x, d, f in zip(power, dts, floors):
        r = bat.step(st, float(x), float(d), p, v_floor=float(f))
        out.append(r)
        if r.limited or not r.feasible or r.state.charging_enabled != st.charging_enabled:
            return out, len(out) - 1
        st = r.state
    return out, len(out)


def compare(st, power, p, v_floor=4.0, *, exact_stop=True, dt=DT):
    """Run both; check k_stop and every kept step; return (result, scalar results, worst errors)."""
    res = run_stretch(st, power, dt, p, v_floor)
    ref, k_ref = sequential(st, power, p, v_floor, dt)
    if exact_stop:
        assert res.k_stop == k_ref, (res.k_stop, k_ref, res.reason)
    else:
        assert res.k_stop <= k_ref
    worst = {}
    for k in range(res.k_stop):
        r = ref[k]
        turnover = (abs(r.e_terminal_j) + abs(r.e_stored_j) + abs(r.e_rc_stored_j) + r.loss_j) * FLOOR
        turnover += ULP_PACK * bat.stored_energy_j(r.state, p)
        for f in PLAIN:
            a, b = getattr(res, f)[k], getattr(r, f)
            err = abs(a - b) / max(abs(b), 1e-300)
            assert abs(a - b) <= RTOL * abs(b), (f, k, a, b)
            worst[f] = max(worst.get(f, 0.0), err)
        for f in ENERGY:
            a, b = getattr(res, f)[k], getattr(r, f)
            assert abs(a - b) <= RTOL * abs(b) + turnover, (f, k, a, b, turnover)
            worst[f] = max(worst.get(f, 0.0), abs(a - b) / max(abs(b), turnover / RTOL, 1e-300))
        assert abs(res.loss_j[k] - r.loss_j) <= RTOL * abs(r.loss_j) + turnover
        assert not res.limited[k] and res.feasible[k]
    if res.k_stop:
        last, s = ref[res.k_stop - 1].state, res.state
        assert abs(s.soc - last.soc) <= RTOL * abs(last.soc)
        assert abs(s.capacity_ah - last.capacity_ah) <= RTOL * last.capacity_ah
        assert abs(s.throughput_ah - last.throughput_ah) <= RTOL * max(last.throughput_ah, 1e-12)
        for v_a, v_b in zip(s.v_rc, last.v_rc):
            assert abs(v_a - v_b) <= 1e-12 + RTOL * abs(v_b)
        assert s.charging_enabled == last.charging_enabled
        sr = res.step_result(res.k_stop - 1)
        assert sr.state == s and sr.feasible and not sr.limited
    else:
        assert res.state is st
    return res, ref, worst


@pytest.fixture(params=list(VARIANTS))
def p(request):
    return VARIANTS[request.param]


# ---- smooth stretches -----------------------------------------------------------------
def test_night_discharge(p):
    st = bat.BatteryState.initial(p, 0.8)
    res, _, _ = compare(st, np.full(1000, -0.14), p)
    assert res.k_stop == 1000 and res.reason == ""


def test_night_discharge_from_a_loaded_state(p):
    """Start with RC voltages and throughput (a state from a previous day)."""
    st = bat.BatteryState(0.55, (-0.012, 0.004 if p.rc_resistance_ohm[1] > 0 else 0.0), p.capacity_ah * 0.999,
                          3.7, True)
    res, _, _ = compare(st, np.full(1440, -0.14), p)
    assert res.k_stop == 1440


def test_charge_below_limits(p):
    st = bat.BatteryState.initial(p, 0.3)
    res, _, _ = compare(st, np.full(60, 3.0), p)
    assert res.k_stop == 60


def test_mixed_sign(p):
    rng = np.random.default_rng(7)
    st = bat.BatteryState.initial(p, 0.6)
    power = rng.uniform(-3.0, 3.0, 1000)
    power[::17] = 0.0  # rests
    res, _, _ = compare(st, power, p)
    assert res.k_stop == 1000


def test_smooth_day_profile(p):
    """A night load plus a PV bump that crosses zero twice (knots crossed on the way)."""
    st = bat.BatteryState.initial(p, 0.25)
    x = np.linspace(0.0, 1.0, 900)
    power = -0.14 + 1.2 * np.sin(np.pi * x) ** 2
    res, _, _ = compare(st, power, p)
    assert res.k_stop == 900


# ---- stretches that run into a limit --------------------------------------------------
def test_runs_into_cc(p):
    st = bat.BatteryState.initial(p, 0.3)
    power = np.linspace(6.0, 12.0, 40)
    res, ref, _ = compare(st, power, p)
    assert 0 < res.k_stop < 40 and res.reason == "cc" and ref[res.k_stop].limit == "cc"


def test_runs_into_cv(p):
    st = bat.BatteryState.initial(p, 0.3)
    res, ref, _ = compare(st, np.full(1000, 5.0), p)
    assert 0 < res.k_stop < 1000 and res.reason == "cv" and ref[res.k_stop].limit == "cv"


def test_runs_into_full():
    p = params(r0_ohm=0.001, rc_resistance_ohm=(0.0, 0.0))  # CV then binds only at SOC ~1
    st = bat.BatteryState.initial(p, 0.9)
    res, ref, _ = compare(st, np.full(200, 6.0), p)
    assert 0 < res.k_stop < 200 and res.reason == "full" and ref[res.k_stop].limit == "full"


def test_termination_off_and_reenable(p):
    """Charge into CV with the scalar step until it terminates; then a charge request is
    refused ('off') at once, and a discharge stretch ends where the charger re-enables."""
    st = bat.BatteryState.initial(p, 0.97)
    for _ in range(2000):
        r = bat.step(st, 5.0, DT, p)
        st = r.state
        if r.terminated:
            break
    assert not st.charging_enabled
    res, ref, _ = compare(st, np.full(10, 2.0), p)
    assert res.k_stop == 0 and ref[0].limit == "off"
    res, ref, _ = compare(st, np.full(3000, -3.0), p)
    assert 0 < res.k_stop < 3000 and res.reason == "enable"
    assert ref[res.k_stop].state.charging_enabled and ref[res.k_stop].feasible
    # with charging off the discharge steps themselves are smooth
    res, _, _ = compare(st, np.full(20, -0.14), p)
    assert res.k_stop == 20


def test_runs_into_v_floor(p):
    st = bat.BatteryState.initial(p, 0.5)
    res, ref, _ = compare(st, np.full(2000, -6.0), p, v_floor=7.0)
    assert 0 < res.k_stop < 2000 and res.reason == "floor" and not ref[res.k_stop].feasible


def test_runs_into_soc0():
    """v_floor 0: the SOC limit ends the discharge (no self-discharge: exact stop)."""
    p = params(self_discharge_per_month=0.0)
    st = bat.BatteryState.initial(p, 0.03)
    res, ref, _ = compare(st, np.full(400, -2.0), p, v_floor=0.0)
    assert 0 < res.k_stop < 400 and not ref[res.k_stop].feasible


def test_soc0_with_self_discharge_stops_conservatively():
    """With self-discharge clamped at SOC 0 (the scalar step still reports a normal step
    there) run_stretch stops at the clamp, never after the scalar's refusal."""
    p = params(self_discharge_per_month=0.5)
    st = bat.BatteryState.initial(p, 2e-5)
    res, ref, _ = compare(st, np.zeros(100), p, v_floor=0.0, exact_stop=False)
    assert res.reason == "soc0" and res.k_stop < len(ref)


def test_infeasible_power(p):
    st = bat.BatteryState.initial(p, 0.5)
    power = np.full(50, -1.0)
    power[30] = -200.0  # beyond the pack's maximum power
    res, ref, _ = compare(st, power, p, v_floor=0.0)
    assert res.k_stop == 30 and not ref[30].feasible


def test_first_step_limited_and_empty(p):
    st = bat.BatteryState.initial(p, 0.5)
    res = run_stretch(st, np.full(5, 50.0), DT, p, 4.0)
    assert res.k_stop == 0 and res.reason == "cc" and res.state is st
    res = run_stretch(st, np.zeros(0), DT, p, 4.0)
    assert res.k_stop == 0 and res.n == 0


# ---- the way a caller uses it: stretches, with the scalar step at each stop -------------
def hybrid(st, power, p, v_floor):
    """run_stretch for the smooth stretches, battery.step at each k_stop: the whole path."""
    out, k = [], 0
    n = len(power)
    while k < n:
        res = run_stretch(st, power[k:], DT, p, v_floor)
        out.extend(res.step_result(j) for j in range(res.k_stop))
        k += res.k_stop
        st = res.state
        if k < n:
            r = bat.step(st, float(power[k]), DT, p, v_floor=v_floor)
            out.append(r)
            st = r.state if r.feasible else st
            k += 1
    return out


def test_run_path_equals_scalar_steps_over_days_with_split_rows(p):
    """run_path over three days of split rows (CC, CV, termination, re-enable, loads) equals
    battery.step called on every step, and stops before the first refused discharge."""
    dt = _split_rows(3 * 1440, 5)
    t = np.cumsum(dt) - dt
    day = np.clip(np.sin(2 * np.pi * (t / 86400.0 - 0.25)), 0.0, None)
    power = -0.14 + 9.0 * day ** 1.5
    power[::11] -= 1.0
    floors = np.where(power < -0.5, 4.5, 4.0)
    st = bat.BatteryState.initial(p, 0.4)
    path = run_path(st, power, dt, p, floors)
    assert path.n_done == dt.size and path.scalar_steps < dt.size / 4
    n_limited = 0
    for k in range(dt.size):
        r = bat.step(st, float(power[k]), float(dt[k]), p, v_floor=float(floors[k]))
        assert r.feasible
        assert path.limited[k] == r.limited, k
        n_limited += r.limited
        for f in ("power_w", "soc", "voltage_v", "voltage_end_v"):
            assert abs(getattr(path, f)[k] - getattr(r, f)) <= 1e-9 * abs(getattr(r, f)) + 1e-12, (f, k)
        assert abs(path.loss_j[k] - r.loss_j) <= 1e-9 * abs(r.loss_j) + 1e-9
        st = r.state
    assert n_limited > 100  # the afternoons are full: the 'off' and CV steps are exercised
    assert abs(path.state.soc - st.soc) <= 1e-12
    # a draw the pack cannot deliver: the path stops just before it
    power2 = np.full(50, -0.2)
    power2[30] = -1e4
    stop = run_path(bat.BatteryState.initial(p, 0.5), power2, 60.0, p, 4.0)
    assert stop.n_done == 30


def test_hybrid_days_match_the_scalar_path(p):
    """Three days: PV bumps (CC, CV, termination), night loads, a brownout-sized draw."""
    t = np.arange(3 * 1440) * DT
    day = np.clip(np.sin(2 * np.pi * (t / 86400.0 - 0.25)), 0.0, None)
    power = -0.14 + 9.0 * day ** 1.5
    power[2000:2060] = -9.0
    st = bat.BatteryState.initial(p, 0.4)
    path = hybrid(st, power, p, 4.0)
    ref = []
    for x in power:
        r = bat.step(st, float(x), DT, p, v_floor=4.0)
        ref.append(r)
        st = r.state if r.feasible else st
    assert len(path) == len(ref)
    for a, b in zip(path, ref):
        assert a.feasible == b.feasible and a.limited == b.limited
        turnover = (abs(b.e_terminal_j) + abs(b.e_stored_j) + abs(b.e_rc_stored_j) + b.loss_j) * FLOOR
        turnover += ULP_PACK * bat.stored_energy_j(b.state, p)
        for f in PLAIN:
            assert abs(getattr(a, f) - getattr(b, f)) <= RTOL * abs(getattr(b, f)) + 1e-13, f
        for f in ENERGY:
            assert abs(getattr(a, f) - getattr(b, f)) <= RTOL * abs(getattr(b, f)) + turnover, f
        assert a.state.charging_enabled == b.state.charging_enabled


# ---- steps of different lengths (rows split where a move starts or ends) -------------------
def _split_rows(n_rows, seed):
    """Step lengths of n_rows one-minute rows, a third of them split in two at a random point."""
    rng = np.random.default_rng(seed)
    dts = []
    for _ in range(n_rows):
        if rng.random() < 0.33:
            a = float(rng.uniform(0.5, 59.5))
            dts += [a, DT - a]
        else:
            dts.append(DT)
    return np.array(dts)


def test_variable_steps_match_the_scalar_steps(p):
    dt = _split_rows(600, 1)
    t = np.cumsum(dt) - dt
    day = np.clip(np.sin(2 * np.pi * (t / 86400.0 - 0.25)), 0.0, None)
    power = -0.14 + 1.5 * day
    power[::7] -= 2.5  # moves: a motor load on some steps
    res, _, _ = compare(bat.BatteryState.initial(p, 0.3), power, p, 4.0, dt=dt)
    assert res.k_stop == dt.size and res.reason == ""


def test_variable_steps_and_floors_stop_where_the_scalar_stops(p):
    dt = _split_rows(400, 2)
    power = np.full(dt.size, -0.2)
    power[200:] = -30.0  # a draw the pack cannot sustain above its floor for long
    floors = np.where(power < -1.0, 7.0, 4.0)
    res, _, _ = compare(bat.BatteryState.initial(p, 0.5), power, p, floors, dt=dt)
    assert 0 < res.k_stop < dt.size and res.reason in ("floor", "infeasible")


def test_variable_steps_into_cv_and_termination(p):
    dt = _split_rows(300, 3)
    st = bat.BatteryState.initial(p, 0.97)
    res, _, _ = compare(st, np.full(dt.size, 8.0), p, 4.0, dt=dt)
    assert res.reason in ("cc", "cv", "full") and res.k_stop < dt.size


def test_a_zero_length_step_ends_the_stretch_before_it(p):
    dt = np.array([60.0, 30.0, 0.0, 60.0])
    res = run_stretch(bat.BatteryState.initial(p, 0.5), [-0.2] * 4, dt, p, 4.0)
    assert res.k_stop == 2 and res.reason == "dt0"
    ref, _ = sequential(bat.BatteryState.initial(p, 0.5), [-0.2] * 2, p, 4.0, dt[:2])
    assert abs(res.soc[-1] - ref[-1].soc) <= 1e-12


def test_the_per_step_rc_scan_equals_the_recursion():
    from raccoonsim.hardware.stretch import _rc_path

    rng = np.random.default_rng(4)
    i = rng.normal(size=1000)
    e = rng.uniform(0.0, 0.999, size=1000)
    c = rng.uniform(0.0, 0.1, size=1000)
    y, ref = _rc_path(i, e, c, 0.3), []
    v = 0.3
    for k in range(1000):
        v = e[k] * v + c[k] * i[k]
        ref.append(v)
    assert np.allclose(y, ref, rtol=1e-12, atol=1e-15)


# ---- timing (printed, not asserted) --------------------------------------------------------
def test_timing_report():
    p = VARIANTS["default_1rc"]
    st = bat.BatteryState.initial(p, 0.8)
    rng = np.random.default_rng(3)
    cases = {"night -0.14 W": np.full(1000, -0.14), "mixed +-3 W": rng.uniform(-3.0, 3.0, 1000)}
    for name, power in cases.items():
        def seq(power=power):
            s = st
            for x in power:
                s = bat.step(s, float(x), DT, p, v_floor=4.0).state

        res = run_stretch(st, power, DT, p, 4.0)
        assert res.k_stop == 1000
        t_vec = min(timeit.repeat(lambda power=power: run_stretch(st, power, DT, p, 4.0), number=10, repeat=5)) / 10
        t_seq = min(timeit.repeat(seq, number=2, repeat=3)) / 2
        _, _, worst = compare(st, power, p)
        print(f"\n[stretch] N=1000 {name}: vectorised {t_vec * 1e3:.3f} ms ({res.iterations} iterations), "
              f"sequential {t_seq * 1e3:.2f} ms, speed-up x{t_seq / t_vec:.1f}; "
              f"worst relative error {max(worst.values()):.1e}")


def test_the_rc_recursion_by_numpy_scan_equals_scipy_lfilter(monkeypatch):
    # the module's numpy scan against scipy's lfilter (scipy is a test dependency)
    from scipy.signal import lfilter

    from raccoonsim.hardware import stretch

    i = np.linspace(-0.5, 0.8, 500)
    with_scipy = lfilter(np.array([0.0012]), np.array([1.0, -0.97]), i, zi=np.array([0.97 * 0.01]))[0]
    without = stretch._rc_path(i, 0.97, 0.0012, 0.01)
    # v_k+1 = e v_k + c I_k, by hand for the first two steps
    assert without[0] == pytest.approx(0.97 * 0.01 + 0.0012 * i[0], rel=1e-12)
    assert without[1] == pytest.approx(0.97 * without[0] + 0.0012 * i[1], rel=1e-12)
    np.testing.assert_allclose(without, with_scipy, rtol=1e-9, atol=1e-15)


def test_the_per_step_factors_equal_the_scalar_ones(p):
    """stretch._for_dt_array is the elementwise twin of StepConstants.for_dt: the same numbers."""
    from raccoonsim.hardware.stretch import _for_dt_array

    dts = np.array([1e-4, 0.3, 7.0, 60.0, 3600.0])
    pairs, b_sum, sd, eta_dt = _for_dt_array(p, dts)
    for i, dt in enumerate(dts):
        sp, sb, ssd, seta = p.step_constants.for_dt(float(dt))
        assert len(sp) == len(pairs)
        for a, b in zip(pairs, sp):
            assert a[0] == b[0] and a[1] == b[1] and a[2] == b[2]
            for k in (3, 4, 5, 7):
                assert a[k][i] == pytest.approx(b[k], rel=1e-14, abs=1e-300)
        assert np.ndim(b_sum) == 0 or b_sum[i] == pytest.approx(sb, rel=1e-14)
        assert sd[i] == pytest.approx(ssd, rel=1e-14, abs=1e-300) and eta_dt[i] == pytest.approx(seta, rel=1e-14)


def _random_socs(ocv, n: int, seed: int) -> np.ndarray:
    """SOCs for the lookups: the knots, a hair either side, uniform inside and beyond the table."""
    sk = ocv.arrays.soc
    rng = np.random.default_rng(seed)
    return np.concatenate([sk, np.nextafter(sk, np.inf), np.nextafter(sk, -np.inf), sk + 1e-9, sk - 1e-9,
                           rng.uniform(0.0, 1.0, n), rng.uniform(-0.05, 1.05, n // 10)])


@pytest.mark.parametrize("window", [(4.0, 8.2), (5.0, 8.4)])
def test_the_kernels_ocv_lookups_are_the_ocv_tables_methods(window):
    """Each OCV lookup the kernels write out (numba cannot call OcvTable) gives exactly what the
    OcvTable method it mirrors gives, on thousands of random SOCs, at and around the knots and
    beyond the table: table_ocv = at, table_mean = mean, table_ocv_and_integral = (at,
    integral), table_interp = voltage_v, and step_mean_ocv (the stretch's per-step mean OCV)
    = mean for steps inside the table."""
    from raccoonsim.hardware import stretch_kernels as kern
    from raccoonsim.hardware.ocv import OcvTable

    base = params()
    lo, hi = window
    ocv = OcvTable(base.soc_knots, tuple(lo + (v - 4.0) * (hi - lo) / 4.2 for v in base.ocv_knots_v))
    sk, vk, dv, ds, cum, _ = ocv.stacked
    socs = _random_socs(ocv, 4000, 5)
    ends = np.random.default_rng(6).permutation(socs)
    for a, b in zip(socs, ends):
        a, b = float(a), float(b)
        assert kern.table_ocv(sk, vk, dv, ds, a) == ocv.at(a)
        assert kern.table_mean(sk, vk, dv, ds, a, b) == ocv.mean(a, b)
        assert kern.table_mean(sk, vk, dv, ds, a, a + 1e-4) == ocv.mean(a, a + 1e-4)  # mostly inside a segment
        assert kern.table_ocv_and_integral(sk, vk, dv, ds, cum, a) == (ocv.at(a), ocv.integral(a))
        assert kern.table_interp(sk, vk, a) == ocv.voltage_v(a)
    # the stretch's mean OCV per step, on SOC paths inside the table (steps within a segment,
    # across knots, both directions, zero-length)
    rng = np.random.default_rng(7)
    for path in (np.sort(rng.uniform(0.0, 1.0, 3000)), rng.uniform(0.0, 1.0, 3000),
                 np.clip(0.5 + np.cumsum(rng.normal(0.0, 3e-3, 3000)), 0.0, 1.0),
                 np.repeat(rng.uniform(0.0, 1.0, 1500), 2)):
        n = path.size - 1
        kseg, m = np.empty(n, np.int64), np.empty(n)
        kern.step_mean_ocv(sk, vk, dv, ds, cum, n, path, kseg, m)
        want = np.array([ocv.mean(float(path[k]), float(path[k + 1])) for k in range(n)])
        np.testing.assert_array_equal(m, want)
        np.testing.assert_array_equal(kseg, np.clip(np.searchsorted(sk, np.minimum(path[:-1], path[1:]), "right") - 1,
                                                    0, sk.size - 2))


def test_the_kernels_take_the_ocv_tables_arrays(p):
    """The iteration is handed p.ocv.stacked itself (no copy of the table of its own)."""
    from raccoonsim.hardware.stretch import _kernel_inputs

    assert _kernel_inputs(p).table is p.ocv.stacked
    assert not p.ocv.stacked.flags.writeable


def test_the_cache_falls_back_to_the_temporary_directory_on_a_read_only_install(monkeypatch):
    """numba refuses cache=True where no cache directory is writable (RuntimeError): the kernels
    are then cached under the system's temporary directory, and compiled uncached if that fails
    too; numba's configured cache directory is left as it was."""
    import tempfile

    import numba

    from raccoonsim.hardware.stretch_kernels import cached_njit

    before = numba.config.CACHE_DIR
    calls = []

    def fake_njit(temp_ok):
        def njit(**options):
            calls.append((options.get("cache", False), numba.config.CACHE_DIR))
            if options.get("cache") and (not temp_ok or numba.config.CACHE_DIR == before):
                raise RuntimeError("cannot cache function: no locator available")
            return lambda f: ("compiled", options.get("cache", False), f)
        return njit

    def kernel(x):
        return x + 1

    monkeypatch.setattr(numba, "njit", fake_njit(True))
    assert cached_njit(nogil=True)(kernel) == ("compiled", True, kernel)
    tmp = calls[-1][1]
    assert [c for c, _ in calls] == [True, True] and tmp.startswith(tempfile.gettempdir()) and "raccoonsim-numba" in tmp
    assert numba.config.CACHE_DIR == before
    calls.clear()
    monkeypatch.setattr(numba, "njit", fake_njit(False))
    assert cached_njit(nogil=True)(kernel) == ("compiled", False, kernel)
    assert [c for c, _ in calls] == [True, True, False] and numba.config.CACHE_DIR == before


# ---- the jitted kernels -------------------------------------------------------------------
_KERNEL_CASES = r'''
import json
import numpy as np
from raccoonsim.hardware import battery as bat
from raccoonsim.schema.scenario import Scenario
from raccoonsim.hardware.stretch import run_stretch
import dataclasses

def cases():
    base = bat.BatteryParams.from_scenario(Scenario().battery)
    two = dataclasses.replace(base, rc_resistance_ohm=(0.04, 0.03), rc_time_constant_s=(30.0, 1000.0),
                              fade_per_full_cycle=0.01, self_discharge_per_month=0.05)
    none = dataclasses.replace(base, rc_resistance_ohm=(0.0, 0.0))
    rng = np.random.default_rng(11)
    out = []
    for p in (base, two, none):
        for soc, power, dt, floor, enabled in (
                (0.8, np.full(300, -0.14), 60.0, 4.0, True),            # a night
                (0.3, rng.uniform(-3.0, 3.0, 300), 60.0, 4.0, True),    # mixed, across knots
                (0.5, -0.2 + 0.05 * rng.standard_normal(200), rng.uniform(1.0, 60.0, 200),
                 rng.choice([4.0, 6.5], 200), True),                    # split rows, two floors
                (0.8, np.full(300, 2.0), 60.0, 4.0, True),              # into CC / CV / full
                (0.99, np.full(300, -1.5), 60.0, 4.0, False),           # charging off: 'enable'
                (0.05, np.full(300, -2.0), 60.0, 6.0, True)):           # into the floor / SOC 0
            st = dataclasses.replace(bat.BatteryState.initial(p, soc), charging_enabled=enabled)
            r = run_stretch(st, power, dt, p, floor)
            out.append([r.k_stop, r.reason, r.iterations, r.soc.tolist(), r.current_a.tolist(),
                        r.voltage_v.tolist(), r.loss_j.tolist(), r.e_stored_j.tolist(), r.v_rc.ravel().tolist()])
    return out
'''


def test_the_jitted_kernels_equal_the_same_code_interpreted():
    """The kernels compiled (as every run uses them) against the same source run by the Python
    interpreter (NUMBA_DISABLE_JIT=1, a fresh process): the same stops and iterations, the same
    numbers to round-off; and they are compiled at all (a numba dispatcher, not Python)."""
    import json
    import os
    import subprocess
    import sys

    import numba

    from raccoonsim.hardware import stretch_kernels as kern

    for f in (kern.iterate, kern.paths, kern.violations, kern.newton_update, kern.check_inputs):
        assert isinstance(f, numba.core.registry.CPUDispatcher), f
    ns: dict = {}
    exec(_KERNEL_CASES, ns)
    jitted = ns["cases"]()
    assert kern.iterate.signatures  # it ran compiled
    code = _KERNEL_CASES + "\nprint(json.dumps(cases()))\n"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    interpreted = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(jitted) == len(interpreted)
    reasons = set()
    for a, b in zip(jitted, interpreted):
        assert a[:3] == b[:3], (a[:3], b[:3])
        reasons.add(a[1])
        for x, y in zip(a[3:], b[3:]):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)
    assert {"", "floor", "enable"} <= reasons and reasons & {"cc", "cv", "full"}, reasons


def test_an_interrupt_inside_a_kernel_is_a_keyboard_interrupt():
    """Ctrl-C (a Python signal handler raising KeyboardInterrupt) while a kernel runs: numba's
    dispatcher returns with the handler's exception set, which CPython turns into a SystemError;
    run_stretch raises the KeyboardInterrupt itself (the CLI's clean interrupt relies on it)."""
    import signal

    if not hasattr(signal, "setitimer"):
        pytest.skip("no interval timer on this platform")
    p = VARIANTS["default_1rc"]
    st = bat.BatteryState.initial(p, 0.8)
    power = np.full(1000, -0.14)
    run_stretch(st, power, DT, p, 4.0)

    def handler(*_):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, handler)
    rng = np.random.default_rng(5)
    try:
        for _ in range(40):
            signal.setitimer(signal.ITIMER_REAL, float(rng.uniform(0.0005, 0.005)))
            with pytest.raises(KeyboardInterrupt):
                for _ in range(100000):
                    run_stretch(st, power, DT, p, 4.0)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
