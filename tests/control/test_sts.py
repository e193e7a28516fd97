"""The policies (paper STS, stationary) driven by a small fake robot, no SimPy.

The fake answers Measure with ``profile(position, clock)``, Move with the target (and
records it), and Wait by advancing its clock. Expected paths are traced by hand from the
algorithm in raccoonsim/sts.py's docstring.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from raccoonsim.control import protocol, registry, stationary, sts
from raccoonsim.schema.scenario import Policy

L = 30.0  # wire length [m]


class FakeRobot:
    """Drives a policy generator; ``cycles(n)`` runs until n wake-up Waits (check_period_s)."""

    def __init__(self, policy, profile):
        self.policy, self.profile = policy, profile
        self.gen = policy.run()
        self.x, self.t, self.reply = policy.position_m, 0.0, None
        self.log: list = []  # every command, in order

    def cycles(self, n: int = 1, max_commands: int = 100_000) -> list:
        start = len(self.log)
        for _ in range(max_commands):
            cmd = self.gen.send(self.reply)
            self.log.append(cmd)
            if isinstance(cmd, protocol.Measure):
                self.reply = float(self.profile(self.x, self.t))
            elif isinstance(cmd, protocol.Move):
                self.x = self.reply = cmd.target_m
            elif isinstance(cmd, protocol.Wait):
                self.t += cmd.duration_s
                self.reply = None
                if cmd.duration_s == self.policy.p.check_period_s:
                    n -= 1
                    if n == 0:
                        return self.log[start:]
        raise AssertionError("the policy did not come back to its wake-up Wait")


def moves(cmds) -> list[float]:
    return [c.target_m for c in cmds if isinstance(c, protocol.Move)]


def gaussian(peak=17.3, sigma=5.0):
    # 0.1 W of diffuse light everywhere (above the 0.05 W threshold) plus a sunfleck;
    # strictly decreasing with the distance from the peak
    return lambda x, t: 0.1 + 0.9 * math.exp(-0.5 * ((x - peak) / sigma) ** 2)


def sts_policy(start=2.0, **kw):
    pol = registry.make_policy(Policy(**kw), L, start)
    assert isinstance(pol, sts.PaperSTS)
    return pol


# -------------------------------------------------------------------------------------
def test_finds_global_maximum_of_unimodal_profile():
    pol = sts_policy(2.0)
    bot = FakeRobot(pol, gaussian())
    cmds = bot.cycles(1)
    # Hand trace (step 7.8, I = 1, damping 0.5, min step 0.25), distance d to 17.3:
    #  2 -> 9.8 (best) -> 17.6 (best, d .3) -> 25.4 (d 8.1, worse: reverse, I .5)
    #  -> 21.5 (d 4.2, better than last: keep) -> 17.6 (= best: keep) -> 13.7 (d 3.6: reverse, I .25)
    #  -> 15.65 (keep) -> 17.6 (keep) -> 19.55 (d 2.25: reverse, I .125)
    #  -> 18.575 (keep) -> 17.6 (keep) -> 16.625 (d .675: reverse, I .0625)
    #  -> 17.1125 (d .1875: new best) -> 17.6 (worse: reverse, I .03125)
    #  next |step * I| = 7.8 * 0.03125 = 0.24375 < 0.25: converged; return to 17.1125
    want = [9.8, 17.6, 25.4, 21.5, 17.6, 13.7, 15.65, 17.6, 19.55, 18.575, 17.6, 16.625, 17.1125, 17.6,
            17.1125]
    np.testing.assert_allclose(moves(cmds), want, atol=1e-9)
    assert abs(bot.x - 17.3) <= pol.p.min_step_m
    assert pol.x_best_m == bot.x == pol.position_m
    assert pol.state == protocol.State.HOLD
    assert pol.g_best_w == pytest.approx(gaussian()(17.1125, 0.0), rel=1e-12)
    decisions = [e.decision for e in pol.events]
    assert decisions[0] == "search_start"
    assert "converged" in decisions and decisions[-1] == "returned"


@pytest.mark.parametrize("start, peak", [(2.0, 17.3), (28.0, 6.4), (15.0, 1.2), (0.0, 29.0)])
def test_converges_near_peak_from_various_starts(start, peak):
    pol = sts_policy(start)
    bot = FakeRobot(pol, gaussian(peak))
    bot.cycles(1)
    # the search shrinks the step to below 0.25 m around the best point it saw; a
    # unimodal peak is then within about one last step (0.25 m) of x_best
    assert abs(bot.x - peak) <= pol.p.min_step_m + 0.05
    assert pol.x_best_m == bot.x


def test_waits_for_the_mppt_after_each_search_move():
    pol = sts_policy(2.0)
    bot = FakeRobot(pol, gaussian())
    cmds = bot.cycles(1)
    idx = [i for i, c in enumerate(cmds) if isinstance(c, protocol.Move)]
    for i in idx[:-1]:  # every search move (the last one is the return)
        assert cmds[i + 1] == protocol.Wait(pol.p.wait_s)
        assert isinstance(cmds[i + 2], protocol.Measure)


def test_sleeps_below_threshold():
    pol = sts_policy(4.0)
    bot = FakeRobot(pol, lambda x, t: 0.03)
    cmds = bot.cycles(5)
    assert moves(cmds) == []
    assert pol.state == protocol.State.SLEEP
    assert len(pol.events) == 5
    assert all(e.decision == "sleep" and e.state == "sleep" for e in pol.events)
    assert all(e.measured_w == 0.03 for e in pol.events)
    # the clock advanced by 5 wake-up periods: 5 * 1500 s
    assert bot.t == pytest.approx(5 * 1500.0)


def test_threshold_is_inclusive():
    # P0 <= 0.05 W sleeps (paper: P0 > 0.05 W means sun around)
    pol = sts_policy(4.0)
    bot = FakeRobot(pol, lambda x, t: 0.05)
    assert moves(bot.cycles(2)) == []
    assert pol.state == protocol.State.SLEEP


@pytest.mark.parametrize("inertia", [1.0, 1.5])
def test_reenters_after_a_20_percent_drop(inertia):
    pol = sts_policy(2.0, initial_inertia=inertia)
    base = gaussian()
    scale = {"k": 1.0}
    bot = FakeRobot(pol, lambda x, t: scale["k"] * base(x, t))
    bot.cycles(1)
    x_best, g_best = pol.x_best_m, pol.g_best_w
    assert abs(x_best - 17.3) < 1.0
    # same light: hold, no move
    assert moves(bot.cycles(1)) == []
    assert pol.events[-1].decision == "hold"
    # 19 % drop: 0.81 G > 0.8 G -> still hold
    scale["k"] = 0.81
    assert moves(bot.cycles(1)) == []
    assert pol.events[-1].decision == "hold"
    assert pol.g_best_w == g_best
    # 21 % drop: 0.79 G < 0.8 G -> condition A, a new search with the re-init step
    scale["k"] = 0.79
    n_events = len(pol.events)
    cmds = bot.cycles(1)
    m = moves(cmds)
    assert len(m) >= 1
    # first move: reinit_step_m * initial_inertia = 2.25 * I (2.25 or 3.375 m) from x_best
    assert abs(m[0] - x_best) == pytest.approx(2.25 * inertia, abs=1e-9)
    new = pol.events[n_events:]
    assert new[0].decision == "search_start"
    assert new[0].step_m == 2.25
    assert new[0].measured_w == pytest.approx(0.79 * g_best, rel=1e-12)


def test_hold_after_search_does_not_move_for_many_cycles():
    pol = sts_policy(2.0)
    bot = FakeRobot(pol, gaussian())
    bot.cycles(1)
    x = bot.x
    assert moves(bot.cycles(10)) == []
    assert bot.x == x
    assert [e.decision for e in pol.events[-10:]] == ["hold"] * 10


@pytest.mark.parametrize("start", [2.0, 15.0, 28.0, 0.0, 30.0])
@pytest.mark.parametrize("rising_to", ["B", "A"])
def test_keeps_inside_the_wire(start, rising_to):
    if rising_to == "B":
        profile, end = (lambda x, t: 0.1 + x / L), L
    else:
        profile, end = (lambda x, t: 1.1 - x / L), 0.0
    pol = sts_policy(start)
    bot = FakeRobot(pol, profile)
    cmds = bot.cycles(3)  # one search then holds
    m = moves(cmds)
    assert m, "the search should move at least once"
    assert all(0.0 <= x <= L for x in m)
    assert abs(bot.x - end) <= pol.p.min_step_m
    assert pol.x_best_m == bot.x


def test_bounce_at_the_end_trace():
    # linear rising to B, start 2 (hand trace, step 7.8):
    #  9.8, 17.6, 25.4 (all new bests), 33.2 -> clamped to 30 (new best);
    #  next 37.8 -> clamped 30 = here: bounce, reverse, I .5
    #  26.1 (worse: reverse, I .25), 28.05 (better than last: keep), 30 (= best: keep),
    #  31.95 -> 30 = here: bounce, I .125; 29.025 (worse: reverse, I .0625);
    #  29.5125 (keep); 30 (keep); bounce, I .03125 -> 0.24375 < 0.25: converged at x_best 30
    pol = sts_policy(2.0)
    bot = FakeRobot(pol, lambda x, t: 0.1 + x / L)
    cmds = bot.cycles(1)
    want = [9.8, 17.6, 25.4, 30.0, 26.1, 28.05, 30.0, 29.025, 29.5125, 30.0]
    np.testing.assert_allclose(moves(cmds), want, atol=1e-9)
    assert bot.x == 30.0
    bounces = [e for e in pol.events if e.decision == "bounce"]
    assert [b.inertia for b in bounces] == [0.5, 0.125, 0.03125]


def test_initial_search_uses_initial_step_and_again_after_sleep():
    light = {"on": True}
    g = gaussian()
    pol = sts_policy(2.0)
    bot = FakeRobot(pol, lambda x, t: g(x, t) if light["on"] else 0.0)
    m1 = moves(bot.cycles(1))
    # first move 7.8 m: 2 -> 9.8
    assert m1[0] == pytest.approx(2.0 + 7.8, abs=1e-12)
    x1 = bot.x
    light["on"] = False
    # night: sleeps, which resets the step to initial_step_m
    assert moves(bot.cycles(1)) == []
    assert pol.events[-1].decision == "sleep"
    assert pol.step_m == 7.8 and pol.g_best_w == 0.0
    # morning: G_best = 0 -> search with the initial step again; direction reset toward B
    light["on"] = True
    n_events = len(pol.events)
    m3 = moves(bot.cycles(1))
    assert m3[0] - x1 == pytest.approx(7.8, abs=1e-9)
    assert pol.events[n_events].decision == "search_start"
    assert pol.events[n_events].step_m == 7.8


def test_initial_step_not_reset_without_sleep():
    # a control for the test above: a re-search without a sleep in between uses 2.25 m
    scale = {"k": 1.0}
    g = gaussian()
    pol = sts_policy(2.0)
    bot = FakeRobot(pol, lambda x, t: scale["k"] * g(x, t))
    bot.cycles(1)
    x1 = bot.x
    scale["k"] = 0.5
    m = moves(bot.cycles(1))
    assert abs(m[0] - x1) == pytest.approx(2.25, abs=1e-9)


def test_damping_on_reversal():
    pol = sts_policy(2.0, damping=0.3)
    bot = FakeRobot(pol, gaussian())
    cmds = bot.cycles(1)
    # 2 -> 9.8 -> 17.6 -> 25.4 (worse than 17.6: reverse, I = 1 * 0.3)
    # -> 25.4 - 7.8 * 0.3 = 25.4 - 2.34 = 23.06
    m = moves(cmds)
    np.testing.assert_allclose(m[:4], [9.8, 17.6, 25.4, 23.06], atol=1e-9)
    # every reversal multiplies I by 0.3; nothing else changes it within a search
    ev = pol.events
    assert ev[0].decision == "search_start" and ev[0].inertia == 1.0
    n_rev = 0
    for prev, cur in zip(ev, ev[1:]):
        if cur.decision in ("reverse", "bounce"):
            n_rev += 1
            assert cur.inertia == pytest.approx(prev.inertia * 0.3, rel=1e-12)
        else:
            assert cur.inertia == prev.inertia
    assert n_rev >= 2
    # the search ends once 7.8 * 0.3^n < 0.25: 7.8 * 0.027 = 0.21 -> after n = 3 reversals
    assert n_rev == 3
    assert ev[-1].inertia == pytest.approx(0.3 ** 3, rel=1e-12)


def test_stationary_never_moves():
    pol = registry.make_policy(Policy(kind="stationary"), L, 4.0)
    assert isinstance(pol, stationary.Stationary)
    g = gaussian()

    def profile(x, t):  # bright, dark, bright with the peak elsewhere: nothing tempts it
        k = int(t // 1500.0) % 3
        return [g(x, t), 0.0, gaussian(25.0)(x, t)][k]

    bot = FakeRobot(pol, profile)
    cmds = bot.cycles(12)
    assert not any(isinstance(c, protocol.Move) for c in cmds)
    assert bot.x == 4.0 and pol.position_m == 4.0
    assert len(pol.events) == 12
    assert all(e.decision == "hold" for e in pol.events)
    assert pol.events[0].measured_w == pytest.approx(g(4.0, 0.0), rel=1e-12)
    assert pol.events[1].measured_w == 0.0


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_search_terminates_on_noisy_profile(seed):
    rng = np.random.default_rng(seed)
    pol = sts_policy(5.0)
    bot = FakeRobot(pol, lambda x, t: rng.uniform(0.06, 1.0))
    for _ in range(20):
        cmds = bot.cycles(1, max_commands=10 * pol.p.max_iterations + 10)
        # at most max_iterations search moves plus the return to x_best
        assert len(moves(cmds)) <= pol.p.max_iterations + 1
        assert all(0.0 <= x <= L for x in moves(cmds))
        assert pol.state in (protocol.State.HOLD, protocol.State.SLEEP)
    assert pol.searches >= 1


def test_max_iterations_bounds_a_search():
    # every reading higher than the one before: every move is a new best, no reversal;
    # with max_iterations 3 the search stops after 3 moves: 2 -> 9.8 -> 17.6 -> 25.4,
    # already at x_best, so no return move
    count = {"n": 0}

    def rising(x, t):
        count["n"] += 1
        return 0.1 + 0.01 * count["n"]

    pol = sts_policy(2.0, max_iterations=3)
    bot = FakeRobot(pol, rising)
    cmds = bot.cycles(1)
    np.testing.assert_allclose(moves(cmds), [9.8, 17.6, 25.4], atol=1e-9)
    assert pol.x_best_m == pytest.approx(25.4, abs=1e-9)
    assert [e.decision for e in pol.events] == ["search_start", "new_best", "new_best", "new_best", "converged"]
