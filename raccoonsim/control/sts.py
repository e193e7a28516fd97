"""The paper's solar-tracking algorithm (STS), as a policy (the protocol: :mod:`raccoonsim.control.protocol`).

The paper's STS (RaccoonBot paper, section "Solar Tracking Algorithm"), as built here:

1. Wake up every ``check_period_s`` and measure P0 where the robot is.
2. P0 <= ``power_threshold_w``: no sun around -> SLEEP, and reinitialise with the initial
   conditions (G_best = 0, step = ``initial_step_m``: the purple block).
3. Condition A: P0 < G_best * (1 - ``drop_fraction``) or G_best = 0 -> SEARCH.
   Otherwise HOLD where it is until the next wake-up.
4. SEARCH: G_best, x_best <- P0, x; I <- ``initial_inertia``; then repeat
     x_i = x_{i-1} + direction * step * I                               (paper eq. 2)
     constrain x_i to the wire (see below); move; wait ``wait_s`` (T_p, for the MPPT);
     measure P_i;
     if P_i > G_best: G_best, x_best <- P_i, x_i  (keep going the same way)
     elif P_i < P0: reverse direction and damp I <- I * zeta           (paper eq. 3)
     else (P_i >= P0, not a new best): keep the direction
     P0 <- P_i
   until |step * I| < ``min_step_m`` (open in the paper: our end-of-search rule) or
   ``max_iterations`` moves.
5. RETURN to x_best, HOLD there. Later searches entered on condition A use
   ``reinit_step_m`` (the red block) until a sleep resets the step to ``initial_step_m``.

Boundaries (the paper's boundary flowchart is a missing figure; our choice): a target
beyond an end of the wire is clamped to that end; if the robot already stands at that end,
the step is not taken, the direction reverses and I is damped, as for any reversal
(a reflection that also shrinks the step, so a search pressed against an end converges).
"""

from __future__ import annotations

import math

from ..schema.scenario import Policy as PolicyParams
from .protocol import PolicyBase, PolicyGen, State, Wait


class PaperSTS(PolicyBase):
    """The paper's mobile solar-tracking algorithm; see the module docstring."""

    def __init__(self, params: PolicyParams, length_m: float, start_m: float):
        super().__init__(params, length_m, start_m)
        self.direction = 1 if self.position_m < self.length_m else -1
        self.searches = 0

    # -- transitions, one function each --------------------------------------------------
    def condition_a(self, p0_w: float) -> bool:
        """Paper eq. (1): P0 < G_best - 0.2 G_best, or G_best == 0."""
        return p0_w < self.g_best_w * (1.0 - self.p.drop_fraction) or self.g_best_w == 0.0

    def to_sleep(self, p0_w: float) -> None:
        """No sun around: sleep and reinitialise with the initial conditions (purple block)."""
        self.state = State.SLEEP
        self.g_best_w = 0.0
        self.step_m = self.p.initial_step_m
        self.inertia = self.p.initial_inertia
        self.direction = 1 if self.position_m < self.length_m else -1
        self._record("sleep", p0_w)

    def to_hold(self, p0_w: float) -> None:
        """Stay: the reading is close enough to G_best."""
        self.state = State.HOLD
        self._record("hold", p0_w)

    def constrain(self, target_m: float) -> tuple[float, bool]:
        """Clamp to the wire; (target, bounced) where bounced means 'already at that end'."""
        clamped = min(self.length_m, max(0.0, target_m))
        bounced = abs(clamped - self.position_m) < 1e-9 and clamped != target_m
        return clamped, bounced

    def reverse(self, measured_w: float, why: str) -> None:
        """Change of direction, damping the inertia: I <- I * zeta (paper eq. 3)."""
        self.direction = -self.direction
        self.inertia *= self.p.damping
        self._record(why, measured_w)

    # -- the search (the gray block) ------------------------------------------------------
    def search(self, p0_w: float):
        """The search: steps of step * I along the direction (paper eq. 2), reversing and damping I
        when the power falls (eq. 3), until the step is below ``min_step_m``; then back to the best
        position seen."""
        self.state = State.SEARCH
        self.searches += 1
        self.g_best_w, self.x_best_m = p0_w, self.position_m
        self.inertia = self.p.initial_inertia
        self._record("search_start", p0_w)
        p0 = p0_w
        for _ in range(self.p.max_iterations):
            delta = self.step_m * self.inertia
            if abs(delta) < self.p.min_step_m:
                break
            target, bounced = self.constrain(self.position_m + self.direction * delta)
            if bounced:
                self.reverse(p0, "bounce")
                continue
            yield from self._move(target)
            yield Wait(self.p.wait_s)
            p_i = yield from self._measure()
            if p_i > self.g_best_w:
                self.g_best_w, self.x_best_m = p_i, self.position_m
                self._record("new_best", p_i)
            elif p_i < p0:
                self.reverse(p_i, "reverse")
            else:
                self._record("keep", p_i)
            p0 = p_i
        self._record("converged", p0)
        self.state = State.RETURN
        if abs(self.position_m - self.x_best_m) > 1e-9:
            yield from self._move(self.x_best_m)
            self._record("returned", math.nan)
        self.step_m = self.p.reinit_step_m  # later searches: the red block's finer step
        self.state = State.HOLD

    def run(self) -> PolicyGen:
        """Every ``check_period_s``: sleep in the dark, search on condition A, else hold."""
        while True:
            p0 = yield from self._measure()
            if p0 <= self.p.power_threshold_w:
                self.to_sleep(p0)
            elif self.condition_a(p0):
                yield from self.search(p0)
            else:
                self.to_hold(p0)
            yield Wait(self.p.check_period_s)
