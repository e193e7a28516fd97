"""A robot that never moves: the baseline every tracking policy is measured against."""

from __future__ import annotations

from .protocol import PolicyBase, PolicyGen, State, Wait


class Stationary(PolicyBase):
    """Never moves; wakes every ``check_period_s`` to take a reading (for the record)."""

    def run(self) -> PolicyGen:
        """Hold, reading every ``check_period_s``."""
        self.state = State.HOLD
        while True:
            p0 = yield from self._measure()
            self._record("hold", p0)
            yield Wait(self.p.check_period_s)
