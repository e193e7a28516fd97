"""``oracle``: the upper bound the other policies are scored against.

Knows the true power field of the day ahead (a read-only :class:`World` handle the engine
gives it, and to no other policy) and plans the day by dynamic programming; see
:func:`plan_day`. Its net energy is an upper bound for every other policy up to the
grid's resolution and within the assumptions stated there.
"""

from __future__ import annotations

import math

import numpy as np

from ..schema.scenario import Policy as PolicyParams
from .planning import Plan, plan_day
from .protocol import PolicyBase, PolicyGen, State, Wait, World


class Oracle(PolicyBase):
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
        """The world's move cost from ``x0`` to ``x1``, memoised."""
        key = (x0, x1)
        if key not in self._costs:
            self._costs[key] = self.world.move_cost(x0, x1)
        return self._costs[key]

    def plan(self) -> tuple[Plan, float]:
        """Plan from now to the end of today's field on the true harvest: (the plan, the day's start [s])."""
        now = self.world.now_s()
        day = self.world.day_field(now)
        positions = np.asarray(day.positions_m)
        dx = float(positions[-1] - positions[0]) / (positions.size - 1)
        harvest = np.asarray(self.world.harvest_w(np.asarray(day.pv_mpp_w)), dtype=float)
        t_end = day.t0_s + day.n_steps * day.step_s
        plan = plan_day(harvest, day.step_s, dx, now - day.t0_s, t_end - day.t0_s, self.position_m, self.grid_m,
                        self.p.oracle_epoch_s, self._cost)
        self.plans.append(plan)
        return plan, day.t0_s

    def _wait_until(self, t_s: float):
        """Wait until ``t_s`` [s] (nothing if it has passed)."""
        dt = t_s - self.world.now_s()
        if dt > 1e-9:
            yield Wait(dt)

    def run(self) -> PolicyGen:
        """Plan the day, make its moves at their epochs, and plan again at the next day's first wake."""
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
