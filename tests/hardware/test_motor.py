"""The drive (motor.py) and the wire's catenary (wire.py) against hand-computed and analytic values.

Every expected number is worked out here (arithmetic in the comments) or computed by an
independent method (scipy root finding and quadrature), never taken from the code under test.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq, fsolve

from raccoonsim.hardware import motor as mot
from raccoonsim.hardware import speed_loop
from raccoonsim.hardware import wire as wire_mod
from raccoonsim.schema.geometry import catenary_length_m
from raccoonsim.schema.scenario import Robot, Wire
from raccoonsim.hardware.wire import WireGeometry

G = 9.80665
DEG40 = math.radians(40.0)


@pytest.fixture(scope="module")
def p() -> mot.MotorParams:
    # the hand numbers below were worked out for kp 0.3, ki 3.0 (the shipped gains are gentler)
    return mot.MotorParams.from_scenario(Robot(pid_kp=0.3, pid_ki=3.0))


# ---- hand numbers with the defaults (m 1.5 kg, mu 0.05, N 28, eta 0.35, r 0.02 m, kt = ke 0.2,
# R 8 ohm, I0 0.03 A, v 1/60 m/s, 12 V rail) ----------------------------------------------------
# level:  F = 0.05 * 1.5 * 9.80665 = 0.73549875 N
#         tau_L = F r / (N eta) = 0.73549875 * 0.02 / 9.8 = 0.0015010179 N m
#         I = tau_L / kt + I0 = 0.0075050893 + 0.03 = 0.0375050893 A
#         omega = v N / r = (1/60) * 28 / 0.02 = 23.333333 rad/s
#         V_m = I R + ke omega = 0.3000407 + 4.6666667 = 4.9667074 V
#         duty = 4.9667074 / 12 = 0.4138923,   P = V_m I = 4.9667074 * 0.0375050893 = 0.1862768 W
I_LEVEL = 0.05 * 1.5 * G * 0.02 / (28 * 0.35) / 0.2 + 0.03
OMEGA = (1 / 60) * 28 / 0.02
V_LEVEL = I_LEVEL * 8 + 0.2 * OMEGA
P_LEVEL = V_LEVEL * I_LEVEL
DUTY_LEVEL = V_LEVEL / 12.0


def test_hand_numbers_are_what_the_comments_say():
    assert I_LEVEL == pytest.approx(0.0375050893, rel=1e-8)
    assert OMEGA == pytest.approx(23.333333, rel=1e-7)
    assert V_LEVEL == pytest.approx(4.9667074, rel=1e-7)
    assert DUTY_LEVEL == pytest.approx(0.4138923, rel=1e-6)
    assert P_LEVEL == pytest.approx(0.1862768, rel=1e-6)


def test_level_travel_draws_the_hand_calculated_power(p):
    duty, i, pw = (float(x) for x in mot.steady_state(0.0, 1, p))
    assert i == pytest.approx(I_LEVEL, rel=1e-12)
    assert duty == pytest.approx(DUTY_LEVEL, rel=1e-12)
    assert pw == pytest.approx(P_LEVEL, rel=1e-12)
    # rail power V_rail * duty * I is the motor's V_m * I (ideal H-bridge)
    assert pw == pytest.approx(12.0 * duty * i, rel=1e-12)
    # same toward A on a level wire
    assert float(mot.motor_electrical_power_w(0.0, -1, p)) == pytest.approx(P_LEVEL, rel=1e-12)
    # energy per metre: 0.1862768 W * 60 s/m = 11.17661 J/m
    assert float(mot.energy_per_m_j(0.0, 1, p)) == pytest.approx(P_LEVEL * 60.0, rel=1e-12)


def test_energy_per_metre_rises_with_slope_and_descent_is_like_level(p):
    slopes = np.radians([0.0, 10.0, 20.0, 30.0, 40.0])
    up = mot.energy_per_m_j(slopes, 1, p)
    down = mot.energy_per_m_j(slopes, -1, p)
    assert np.all(np.diff(up) > 0.0), up
    # climbing 40 deg: F = mu m g cos40 + m g sin40 = 0.563427 + 9.455388 = 10.018814 N (see below)
    # descending 40 deg: the self-locking worm takes gravity; F = mu m g cos40 = 0.56343 N, less
    # than the level 0.73550 N: the descent costs a little less than level travel, never more
    assert np.all(down <= up[0] + 1e-12)
    # I(40 down) = 0.563427 * 0.02 / 9.8 / 0.2 + 0.03 = 0.0357492 A; V = 0.285994 + 4.666667 = 4.952661 V
    # P = 4.952661 * 0.0357492 = 0.1770538 W, against 0.1862768 W level: 5 % less
    assert float(mot.motor_electrical_power_w(DEG40, -1, p)) == pytest.approx(0.1770538, rel=1e-6)
    assert down[-1] / up[0] == pytest.approx(0.1770538 / 0.1862768, rel=1e-6)
    # a wire sloping down toward B: moving toward A is the climb
    assert float(mot.energy_per_m_j(-DEG40, -1, p)) == pytest.approx(float(up[-1]), rel=1e-12)
    assert float(mot.energy_per_m_j(-DEG40, 1, p)) == pytest.approx(float(down[-1]), rel=1e-12)


def test_forty_degree_climb_at_cruise_with_duty_below_one(p):
    # F = 0.05*1.5*9.80665*cos40 + 1.5*9.80665*sin40 = 0.563427 + 9.455388 = 10.018814 N
    f = 0.05 * 1.5 * G * math.cos(DEG40) + 1.5 * G * math.sin(DEG40)
    assert f == pytest.approx(10.018814, abs=1e-6)
    assert float(mot.drive_force_n(DEG40, 1, p)) == pytest.approx(f, rel=1e-12)
    # tau_L = 10.018814 * 0.02 / 9.8 = 0.0204466 N m; I = 0.1022328 + 0.03 = 0.1322328 A
    # V_m = 1.057863 + 4.666667 = 5.724529 V; duty = 0.477044; P = 5.724529 * 0.1322328 = 0.756971 W
    i = f * 0.02 / 9.8 / 0.2 + 0.03
    v_m = i * 8 + 0.2 * OMEGA
    duty, cur, pw = (float(x) for x in mot.steady_state(DEG40, 1, p))
    assert duty < 1.0, f"40 deg climb needs duty {duty}"
    assert duty == pytest.approx(v_m / 12, rel=1e-12) and duty == pytest.approx(0.477044, rel=1e-5)
    assert cur == pytest.approx(i, rel=1e-12)
    assert pw == pytest.approx(0.756971, rel=1e-6), f"40 deg climb at 1 m/min draws {pw:.4f} W"
    # and the loop holds it: a simulated climb ends at 1 m/min with that duty, never saturated
    tr = speed_loop.simulate_move(0.05, DEG40, 1, p)
    assert tr.speed_m_s[-1] * 60 == pytest.approx(1.0, rel=1e-4)
    assert tr.duty[-1] == pytest.approx(0.477044, rel=1e-4)
    assert tr.duty.max() < 1.0


def test_max_speed_on_the_level_is_about_two_and_a_half_times_cruise(p):
    # duty 1: omega = (12 - I R) / ke = (12 - 0.3000407) / 0.2 = 58.499796 rad/s
    # v = omega r / N = 58.499796 * 0.02 / 28 = 0.0417856 m/s = 2.507134 m/min
    want = (12.0 - I_LEVEL * 8) / 0.2 * 0.02 / 28 * 60
    assert want == pytest.approx(2.507134, rel=1e-6)
    got = float(mot.max_speed_m_s(0.0, 1, p)) * 60
    assert got == pytest.approx(want, rel=1e-12), f"max speed on the level {got:.4f} m/min"
    # the paper: 1 m/min is under half of the maximum
    assert 2.0 <= got <= 3.0, f"max speed on the level {got:.3f} m/min = {got:.2f} x cruise"


def test_cruise_unreachable_runs_at_full_duty(p):
    # a 5 V rail: 40 deg climb max speed = (5 - 1.057863) / 0.2 * 0.02 / 28 * 60 = 0.844744 m/min
    q = dataclasses.replace(p, rail_v=5.0)
    v = float(mot.cruise_speed_m_s(DEG40, 1, q)) * 60
    assert v == pytest.approx(0.844744, rel=1e-6)
    duty, i, pw = (float(x) for x in mot.steady_state(DEG40, 1, q))
    assert duty == 1.0
    assert pw == pytest.approx(5.0 * i, rel=1e-12)


def test_pid_step_response_reaches_cruise_and_the_steady_duty(p):
    tr = speed_loop.simulate_move(0.1, 0.0, 1, p)  # 6 s of travel
    v = tr.speed_m_s * 60
    t = tr.t_s
    inside = np.abs(v - 1.0) <= 0.02
    last_out = t[np.where(~inside)[0][-1] + 1]  # from here on, within 2 %
    assert last_out < 1.0, f"within 2 % of 1 m/min only after {last_out:.3f} s"
    assert v.max() <= 1.02, f"overshoot to {v.max():.4f} m/min"
    assert np.all(v >= 0.0)
    # steady duty = the hand value 0.4138923 (analytic steady state)
    assert tr.duty[-1] == pytest.approx(DUTY_LEVEL, rel=1e-6)
    assert tr.power_w[-1] == pytest.approx(P_LEVEL, rel=1e-6)
    assert tr.position_m[-1] == pytest.approx(0.1, abs=1e-12)
    assert np.all(np.diff(tr.position_m) >= 0.0)


def test_pid_anti_windup_after_a_saturated_stretch(p):
    # 20 kg: a 40 deg climb needs I = (0.05*20*g*cos40 + 20*g*sin40) * 0.02/9.8/0.2 + 0.03 = 1.3935 A,
    # I R = 11.148 V, max speed (12 - 11.148)/0.2 * 0.02/28 * 60 = 0.183 m/min: the loop saturates.
    # After 0.02 m (~6.5 s at 0.18 m/min, ~10 s with the start) the wire turns level. Without
    # anti-windup the integral would hold ~0.82 m/min * 9.7 s = 8 m/min s, i.e. ki S = 24 duty,
    # and keep the duty at 1 (2.35 m/min) for ~(8 - 0.5) / 1.35 = 5.5 s after the transition.
    h = dataclasses.replace(p, mass_kg=20.0)
    i40 = (0.05 * 20 * G * math.cos(DEG40) + 20 * G * math.sin(DEG40)) * 0.02 / 9.8 / 0.2 + 0.03
    assert float(mot.max_speed_m_s(DEG40, 1, h)) * 60 == pytest.approx((12 - 8 * i40) / 0.2 * 0.02 / 28 * 60,
                                                                        rel=1e-12)
    tr = speed_loop.simulate_move(0.2, lambda s: DEG40 if s < 0.02 else 0.0, 1, h)
    v = tr.speed_m_s * 60
    j = int(np.argmax(tr.position_m >= 0.02))
    assert tr.duty[j - 1] > 0.9  # saturated just before the transition
    after = tr.t_s >= tr.t_s[j]
    out = np.where(after & (np.abs(v - 1.0) > 0.02))[0]
    settle = tr.t_s[out[-1]] - tr.t_s[j]
    assert settle < 2.0, f"back within 2 % only {settle:.2f} s after the transition"
    assert v[after].max() < 1.5


def test_proportional_gain_has_the_discrete_stability_limit(p):
    # zero-order hold: v_(k+1) = alpha v_k + b duty_k + c, alpha = exp(-T / tau_m), b = (1 - alpha) K,
    # K = V_rail / ke * r / N * 60 = 12 / 0.2 * 0.02 / 28 * 60 = 2.5714 m/min per unit duty,
    # tau_m = J_eq R / kt^2 = 2.218659e-5 * 8 / 0.04 = 4.43732 ms, alpha = exp(-2.25361) = 0.10502.
    # PI with S_k = S_(k-1) + T e_k: (z - alpha)(z - 1) + b (kp (z - 1) + ki T z) = 0; a root at
    # z = -1 when 2 + 2 alpha - 2 b kp - b ki T = 0: K kp = (1 + alpha)/(1 - alpha) - K ki T / 2
    # = 1.23468 - 0.03857 = 1.19611, kp = 0.46515
    k_gain = 12 / 0.2 * 0.02 / 28 * 60
    alpha = math.exp(-0.01 / (2.218659e-5 * 8 / 0.04))
    assert alpha == pytest.approx(0.10502, abs=1e-5)
    kp_max = ((1 + alpha) / (1 - alpha) - k_gain * 3.0 * 0.01 / 2) / k_gain
    assert kp_max == pytest.approx(0.46515, abs=1e-4)

    def settled(kp):
        tr = speed_loop.simulate_move(0.05, 0.0, 1, dataclasses.replace(p, pid_kp=kp))  # 3 s
        late = tr.t_s > 2.0
        return bool(np.all(np.abs(tr.speed_m_s[late] * 60 - 1.0) < 0.02))

    assert settled(0.9 * kp_max)  # rings, but dies out
    assert not settled(1.1 * kp_max)  # the ring grows until the duty saturates


def test_long_move_energy_is_steady_state_plus_a_bounded_transient(p):
    dist = 2.0  # 120 s at cruise
    tr = speed_loop.simulate_move(dist, 0.0, 1, p)
    t_steady = dist / (1 / 60)  # 120 s
    e_steady = P_LEVEL * t_steady  # 0.1862768 * 120 = 22.35322 J
    extra_e = tr.total_energy_j - e_steady
    extra_t = tr.duration_s - t_steady
    # lag, by hand: the plant is fast (tau_m = J_eq R / kt^2 = 2.2187e-5 * 8 / 0.04 = 4.4 ms) next to
    # the loop, so v = K (duty - duty_off) with K = V_rail / ke * r / N * 60 = 12/0.2*0.02/28*60
    # = 2.5714 m/min; with PI: (1 + K kp) e = (1 + off) - K ki int(e), off = I R / ke * r/N * 60
    # = 0.0643 m/min: e(0+) = 1.0643 / 1.7714 = 0.601 m/min, decaying with T = 1.7714 / 7.714 = 0.2296 s
    # -> lag = e(0+) T / (1 m/min) = 0.138 s
    k_gain = 12 / 0.2 * 0.02 / 28 * 60
    off = I_LEVEL * 8 / 0.2 * 0.02 / 28 * 60
    t_cl = (1 + k_gain * 0.3) / (k_gain * 3.0)
    lag = (1 + off) / (1 + k_gain * 0.3) * t_cl
    assert lag == pytest.approx(0.138, abs=1e-3)
    assert extra_t == pytest.approx(lag, rel=0.15)
    # energy: rail energy = 1/2 J_eq omega^2 + (tau_L + tau_0) * angle + R int(I^2), and the angle is
    # the steady one, so extra >= 1/2 J_eq omega^2 = 0.5 * 2.21866e-5 * 23.333^2 = 6.04e-3 J.
    # Upper estimate: that, plus the copper loss of the steady current over the lag
    # (I^2 R T = 0.01125 W * 0.23 s = 2.6e-3 J), plus the start kick: at the first sample the duty is
    # kp + ki T = 0.33 into a motor at rest, at most (0.33 * 12)^2 / 8 = 1.96 W for one period (0.0196 J)
    j_eq = 2e-5 + 1.5 * 0.02 ** 2 / (28 ** 2 * 0.35)
    kinetic = 0.5 * j_eq * OMEGA ** 2
    assert kinetic == pytest.approx(6.04e-3, rel=1e-2)
    upper = kinetic + I_LEVEL ** 2 * 8 * t_cl + (0.33 * 12) ** 2 / 8 * 0.01
    assert kinetic <= extra_e <= upper, f"transient extra energy {extra_e:.5f} J"
    assert tr.total_energy_j == pytest.approx(e_steady, rel=2e-3)


@pytest.mark.parametrize("x0, x1", [(2.0, 5.0), (5.0, 2.0), (1.0, 1.05)])
def test_move_profile_matches_simulate_move_on_a_straight_sloped_wire(p, x0, x1):
    # 20 m span, anchors 8 m and 12 m: slope atan(4 / 20) = 11.31 deg
    g = WireGeometry.from_span(20.0, 8.0, 12.0, 0.0)
    d = 1 if x1 > x0 else -1
    tr = speed_loop.simulate_move(abs(x1 - x0), math.atan(0.2), d, p)
    ms = speed_loop.move_profile(x0, x1, g, p)
    assert ms.distance_m == pytest.approx(abs(x1 - x0))
    assert ms.duration_s == pytest.approx(tr.duration_s, rel=0.01)
    assert ms.energy_j == pytest.approx(tr.total_energy_j, rel=0.01)
    assert ms.mean_power_w == pytest.approx(tr.total_energy_j / tr.duration_s, rel=0.01)
    duty_mean = float(np.sum(tr.duty[:-1] * np.diff(tr.t_s))) / tr.duration_s
    assert ms.mean_duty == pytest.approx(duty_mean, rel=0.01)


def test_move_profile_matches_simulate_move_on_a_catenary(p):
    g = WireGeometry.from_span(30.0, 8.0, 12.0, 1.5)  # lowest point inside the span (see below)
    x0, x1 = 3.0, 6.0  # across the vertex: descending, then climbing
    tr = speed_loop.simulate_move(x1 - x0, lambda s: float(g.slope_at(x0 + s)), 1, p)
    ms = speed_loop.move_profile(x0, x1, g, p)
    assert ms.duration_s == pytest.approx(tr.duration_s, rel=0.01)
    assert ms.energy_j == pytest.approx(tr.total_energy_j, rel=0.01)


def test_a_load_beyond_the_stall_torque_raises(p):
    # stall torque at duty 1: kt V / R = 0.2 * 12 / 8 = 0.3 N m. 200 kg on 40 deg:
    # F = 0.05*200*g*cos40 + 200*g*sin40 = 75.12 + 1260.72 = 1335.8 N, tau_L + tau_0 = 1335.8 * 0.02 / 9.8
    # + 0.006 = 2.732 N m > 0.3 N m; while 20 kg (0.279 N m) still moves
    heavy = dataclasses.replace(p, mass_kg=200.0)
    assert float(mot.max_speed_m_s(DEG40, 1, heavy)) == 0.0
    with pytest.raises(ValueError, match="stall"):
        speed_loop.simulate_move(0.1, DEG40, 1, heavy)
    with pytest.raises(ValueError, match="cannot move"):
        speed_loop.move_profile(0.0, 3.0, WireGeometry.from_span(20.0, 8.0, 25.0, 0.0), heavy)  # 40.4 deg
    assert float(mot.max_speed_m_s(DEG40, 1, dataclasses.replace(p, mass_kg=20.0))) > 0.0


def test_holding_still_costs_nothing(p):
    g = WireGeometry.from_span(20.0, 8.0, 12.0, 0.0)
    ms = speed_loop.move_profile(4.0, 4.0, g, p)
    assert (ms.duration_s, ms.energy_j, ms.mean_power_w) == (0.0, 0.0, 0.0)


def test_move_duration_and_params(p):
    assert float(mot.move_duration_s(-7.8, p)) == pytest.approx(468.0)  # 7.8 m at 1 m/min
    # J_eq = 2e-5 + 1.5 * 0.02^2 / (28^2 * 0.35) = 2e-5 + 2.18659e-6 = 2.218659e-5 kg m2
    assert p.equivalent_inertia_kg_m2 == pytest.approx(2.218659e-5, rel=1e-6)
    assert p.rail_v == 12.0 and p.pid_period_s == 0.01
    with pytest.raises(TypeError):  # the slope no longer lives in MotorParams
        mot.MotorParams.from_scenario(Robot(), 0.1)


# =====================================================================================
# the catenary
# =====================================================================================
def _catenary_by_fsolve(span, ha, hb, sag):
    """Independent solution: z(x) = ha + a (cosh((x - xv)/a) - cosh(xv/a)) through B with the sag,
    started from the parabola with the same sag (a0 = D^2 / (8 f), xv0 = D/2 - dh D / (8 f))."""
    dh = hb - ha

    def z(x, a, xv):
        return ha + a * (np.cosh((x - xv) / a) - np.cosh(xv / a))

    def eqs(u):
        a, xv = u
        return [z(span, a, xv) - hb, z(span / 2, a, xv) - (0.5 * (ha + hb) - sag)]

    a0, xv0 = span ** 2 / (8 * sag), span / 2 - dh * span / (8 * sag)
    a, xv = fsolve(eqs, [a0, xv0], xtol=1e-10)
    assert max(abs(r) for r in eqs([a, xv])) < 1e-11  # converged (residual in metres)
    return a, xv, (lambda x: z(x, a, xv))


@pytest.mark.parametrize("span, ha, hb, sag", [(30.0, 8.0, 8.0, 1.0), (30.0, 8.0, 12.0, 1.5),
                                                (30.0, 8.0, 12.0, 0.3), (20.0, 10.0, 6.0, 2.0)])
def test_catenary_against_an_independent_solution(span, ha, hb, sag):
    g = WireGeometry.from_span(span, ha, hb, sag)
    a, xv, z = _catenary_by_fsolve(span, ha, hb, sag)
    assert g.catenary_a_m == pytest.approx(a, rel=1e-8)
    assert g.vertex_x_m == pytest.approx(xv, rel=1e-8, abs=1e-8)
    # arc length: integral of sqrt(1 + z'^2) = cosh((x - xv) / a)
    length, _ = quad(lambda x: math.sqrt(1 + math.sinh((x - xv) / a) ** 2), 0.0, span, epsabs=1e-12)
    assert g.length_m == pytest.approx(length, rel=1e-10)
    # slopes at the anchors: z'(x) = sinh((x - xv) / a)
    assert float(g.slope_at(0.0)) == pytest.approx(math.atan(math.sinh(-xv / a)), rel=1e-9, abs=1e-12)
    assert float(g.slope_at(g.length_m)) == pytest.approx(math.atan(math.sinh((span - xv) / a)), rel=1e-9)
    # points along the arc: the arc length to x(s) is s, the height is z(x(s))
    for s in (0.0, 0.3 * length, 0.5 * length, 0.9 * length, length):
        x, zz = (float(v) for v in g.point_at(s))
        arc, _ = quad(lambda u: math.cosh((u - xv) / a), 0.0, x, epsabs=1e-12)
        assert arc == pytest.approx(s, abs=1e-9)
        assert zz == pytest.approx(z(x), abs=1e-9)
        assert float(g.s_at_x(x)) == pytest.approx(s, abs=1e-9)
        assert float(g.slope_at(s)) == pytest.approx(math.atan(math.sinh((x - xv) / a)), abs=1e-12)
    # mid-span sag, measured vertically from the chord at x = D / 2
    assert float(g.height_at_x(span / 2)) == pytest.approx(0.5 * (ha + hb) - sag, abs=1e-9)
    # the anchors
    np.testing.assert_allclose(g.point_at(np.array([0.0, g.length_m])), [[0.0, span], [ha, hb]], atol=1e-9)


def test_level_catenary_by_hand_and_symmetric():
    # level, D = 30, f = 1: a (cosh(15 / a) - 1) = 1 (parabola: a ~ D^2 / 8f = 112.5)
    a = brentq(lambda a: a * (math.cosh(15 / a) - 1) - 1.0, 50.0, 500.0, xtol=1e-14)
    assert a == pytest.approx(112.5, rel=0.01)
    g = WireGeometry.from_span(30.0, 8.0, 8.0, 1.0)
    assert g.catenary_a_m == pytest.approx(a, rel=1e-10)
    # L = 2 a sinh(D / 2a) ~ D + 8 f^2 / (3 D) = 30.0889
    assert g.length_m == pytest.approx(2 * a * math.sinh(15 / a), rel=1e-12)
    assert g.length_m == pytest.approx(30.0889, abs=1e-3)
    assert float(g.slope_at(0.0)) == pytest.approx(-math.atan(math.sinh(15 / a)), rel=1e-12)
    s = np.linspace(0.0, g.length_m, 11)
    np.testing.assert_allclose(g.slope_at(s), -g.slope_at(g.length_m - s), atol=1e-12)
    x, z = g.point_at(s)
    x2, z2 = g.point_at(g.length_m - s)
    np.testing.assert_allclose(z, z2, atol=1e-12)
    np.testing.assert_allclose(x, 30.0 - x2, atol=1e-9)
    s_low, z_low = g.lowest_point()
    assert s_low == pytest.approx(g.length_m / 2, abs=1e-9) and z_low == pytest.approx(7.0, abs=1e-12)


def test_sag_zero_is_the_straight_line():
    g = WireGeometry.from_span(20.0, 8.0, 10.0, 0.0)
    # chord sqrt(400 + 4) = 20.09975; slope atan(2/20) = 0.0996687 rad
    assert g.length_m == pytest.approx(math.sqrt(404.0), rel=1e-14)
    s = np.array([0.0, 5.0, 20.09975124224178])
    np.testing.assert_allclose(g.slope_at(s), math.atan(0.1), rtol=1e-14)
    x, z = g.point_at(s)
    np.testing.assert_allclose(x, s * 20.0 / math.sqrt(404.0), rtol=1e-14)
    np.testing.assert_allclose(z, 8.0 + s * 2.0 / math.sqrt(404.0), rtol=1e-14)
    # and a tiny sag is close to it
    t = WireGeometry.from_span(20.0, 8.0, 10.0, 1e-6)
    assert t.length_m == pytest.approx(g.length_m, abs=1e-9)
    np.testing.assert_allclose(t.point_at(s)[1], z, atol=2e-6)
    # from the scenario: no anchors, length_m is the chord, the span follows
    w = Wire(length_m=math.sqrt(404.0), height_a_m=8.0, height_b_m=10.0)
    assert WireGeometry.from_wire(w).span_m == pytest.approx(20.0, rel=1e-12)


def test_length_given_solves_the_span():
    # level D = 30, f = 1 has L = 2 a sinh(15 / a) (a from brentq, independent): give L, get D back
    a = brentq(lambda a: a * (math.cosh(15 / a) - 1) - 1.0, 50.0, 500.0, xtol=1e-14)
    length = 2 * a * math.sinh(15 / a)
    w = Wire(length_m=length, height_a_m=8.0, height_b_m=8.0, sag_m=1.0)
    g = WireGeometry.from_wire(w)
    assert g.span_m == pytest.approx(30.0, rel=1e-9)
    assert g.length_m == pytest.approx(length, rel=1e-12)
    assert catenary_length_m(30.0, 0.0, 1.0) == pytest.approx(length, rel=1e-12)


def test_sloped_sagging_wire_has_an_inner_lowest_point_when_the_sag_is_large():
    # parabola estimate of the vertex: xv = D/2 - dh D / (8 f) = 15 - 4*30/(8 f):
    # f = 1.5 -> xv = 5 m (inside), f = 0.3 -> xv = -35 m (outside: lowest point at A)
    big = WireGeometry.from_span(30.0, 8.0, 12.0, 1.5)
    s_low, z_low = big.lowest_point()
    assert 0.0 < s_low < big.length_m
    assert z_low < 8.0
    assert float(big.slope_at(0.0)) < 0.0 < float(big.slope_at(big.length_m))
    small = WireGeometry.from_span(30.0, 8.0, 12.0, 0.3)
    assert small.lowest_point() == (0.0, pytest.approx(8.0))
    assert np.all(small.slope_at(np.linspace(0.0, small.length_m, 50)) > 0.0)


def test_impossible_geometry_raises():
    # level, 8 m anchors, 30 m span: a sag of 9 m would put the middle 1 m below the ground
    with pytest.raises(ValueError, match="touch the ground"):
        WireGeometry.from_span(30.0, 8.0, 8.0, 9.0)
    # an arc shorter than the chord
    with pytest.raises(ValueError, match="chord"):
        WireGeometry.from_length(3.0, 8.0, 12.0, 0.0)
    # 20 m of wire cannot sag 12 m: two hanging strands of 12 m are already 24 m
    with pytest.raises(ValueError, match="too short"):
        WireGeometry.from_length(20.0, 8.0, 8.0, 12.0)
    # anchors 30 m apart with a 1 m sag need 30.0889 m of wire, not the chord's 30 m
    w = Wire.model_construct(length_m=30.0, height_a_m=8.0, height_b_m=8.0, sag_m=1.0, azimuth_deg=90.0,
                             anchor_a_xy_m=(0.0, 0.0), anchor_b_xy_m=(30.0, 0.0))
    msg = wire_mod.check(w)
    assert msg is not None and "length_m" in msg and "30.089" in msg
    with pytest.raises(ValueError, match="length_m"):
        WireGeometry.from_wire(w)
    # the same anchors with the right length are fine
    ok = Wire.model_construct(length_m=30.0889, height_a_m=8.0, height_b_m=8.0, sag_m=1.0, azimuth_deg=90.0,
                              anchor_a_xy_m=(0.0, 0.0), anchor_b_xy_m=(30.0, 0.0))
    assert wire_mod.check(ok) is None
    assert wire_mod.check(Wire.model_construct(length_m=30.0, height_a_m=8.0, height_b_m=8.0, sag_m=9.0,
                                               azimuth_deg=90.0, anchor_a_xy_m=None, anchor_b_xy_m=None))


@pytest.mark.parametrize("heights", [(8.0, 8.0), (8.0, 12.0)])
def test_on_a_straight_wire_a_move_depends_only_on_its_length_and_direction(p, heights):
    """The bus memoises move profiles by (length, direction) on a wire without curvature: the
    slope is then the same number everywhere, so a move from any start is exactly the move of
    the same length and direction from 0."""
    g = WireGeometry.from_span(20.0, heights[0], heights[1], 0.0)
    assert g.curvature_1_m == 0.0
    for x0, x1 in ((6.0, 6.3), (9.7, 11.65), (13.25, 5.45), (12.7, 14.649999999999999), (3.1, 2.9)):
        length = abs(x1 - x0)
        assert speed_loop.move_profile(x0, x1, g, p) == speed_loop.move_profile(0.0, math.copysign(length, x1 - x0), g, p)


def test_a_moves_rail_cost_is_move_profiles_time_and_mean_power(p):
    geom = WireGeometry.from_wire(Wire(height_b_m=6.0, sag_m=0.5))
    for x0, x1 in ((2.0, 25.0), (25.0, 2.0), (10.0, 10.4)):
        ms = speed_loop.move_profile(x0, x1, geom, p)
        assert speed_loop.move_rail_power(x0, x1, geom, p) == (ms.duration_s, ms.mean_power_w)
        dur, e = speed_loop.move_rail_cost(x0, x1, geom, p)
        assert dur == ms.duration_s
        assert e == ms.mean_power_w * ms.duration_s  # P T, the same product the planners used
        assert e == pytest.approx(ms.energy_j, rel=1e-12)
    assert speed_loop.move_rail_cost(7.0, 7.0, geom, p) == (0.0, 0.0)
