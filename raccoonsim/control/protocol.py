"""The policy protocol: the commands a policy yields, the decisions it records, what it may read.

A policy is a generator that yields commands and receives their results:

    yield Measure()        -> the measured panel power [W], or None (the sensor gave nothing)
    yield Move(target_m)   -> the position reached [m]
    yield Wait(duration_s) -> None

It never touches SimPy (the engine, :mod:`raccoonsim.sim.engine`, drives it; a test drives it
with a ten-line fake), and it appends one :class:`Decision` to ``policy.events`` per decision
it takes, which the engine stamps with the time and writes to ``events.parquet``.

Two read-only handles exist for the policies that need more than their own readings: a
:class:`World` (the true field: the oracle only) and a :class:`Clock` (the clock and the
computed sun: shade_map). :mod:`raccoonsim.control.registry` hands each policy what it asks for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Callable, Generator, Union

import numpy as np

from ..schema.scenario import Policy as PolicyParams


class State(str, Enum):
    """What the policy is doing (the ``state`` column of the events)."""

    STARTUP = "startup"
    SLEEP = "sleep"
    HOLD = "hold"
    SEARCH = "search"
    RETURN = "return"
    SWEEP = "sweep"
    MOVE = "move"

    label: str  # the value as a plain attribute: read for every row and decision, without the Enum descriptor


def _set_labels() -> None:
    for member in State:
        member.label = member.value


_set_labels()

@dataclass(frozen=True)
class Measure:
    """Ask for a reading of the panel power; the reply is the power [W], or None if the sensor failed."""


@dataclass(frozen=True)
class Move:
    """Ask to move to ``target_m`` [m from anchor A]; the reply is the position reached [m]."""

    target_m: float


@dataclass(frozen=True)
class Wait:
    """Ask to wait ``duration_s`` [s]."""

    duration_s: float


Command = Union[Measure, Move, Wait]
PolicyGen = Generator[Command, object, None]


@dataclass(frozen=True)
class Decision:
    """One row of the events table: what the policy decided, in which state, and its bookkeeping."""

    decision: str
    state: str
    position_m: float
    measured_w: float
    g_best_w: float
    x_best_m: float
    step_m: float
    inertia: float

    def as_row(self) -> dict:
        """The decision as a dict of its fields."""
        # the fields are scalars and strings: a shallow copy (asdict deep-copies, 40 us a row)
        return dict(self.__dict__)


class PolicyBase:
    """What every policy shares: its parameters (``p``), the wire, its position and state, the
    events it records, and the helpers that yield the protocol's requests."""

    def __init__(self, params: PolicyParams, length_m: float, start_m: float):
        self.p = params
        self.length_m = float(length_m)
        self.position_m = float(start_m)
        self.state = State.STARTUP
        self.events: list[Decision] = []
        self.g_best_w = 0.0
        self.x_best_m = self.position_m
        self.step_m = params.initial_step_m
        self.inertia = params.initial_inertia
        self.last_measured_w = math.nan

    def _record(self, decision: str, measured_w: float = math.nan) -> None:
        self.events.append(Decision(decision, self.state.label, self.position_m, measured_w, self.g_best_w,
                                    self.x_best_m, self.step_m, self.inertia))

    def _measure(self):
        """A reading; a failed one (None: the sensor gave nothing usable) is never a power:
        it is recorded, and retried after ``retry_wait_s`` (``max_retries`` times), then every
        ``check_period_s`` until the sensor answers. The policy's state waits meanwhile."""
        failures = 0
        while True:
            p = yield Measure()
            if p is not None:
                self.last_measured_w = float(p)
                return float(p)
            failures += 1
            self._record("reading_failed")
            yield Wait(self.p.retry_wait_s if failures <= self.p.max_retries else self.p.check_period_s)

    def _move(self, target_m: float):
        reached = yield Move(float(target_m))
        self.position_m = float(reached)
        return self.position_m


@dataclass(frozen=True)
class World:
    """What the oracle may read of the simulated world (never write).

    now_s        the simulated clock [s since the run's start]
    day_field    the :class:`raccoonsim.field.DayField` of the day holding time ``t_s``
    harvest_w    settled tracked panel power [W] for available MPP power [W] (arrays)
    move_cost    (x0_m, x1_m) -> (duration_s, energy_j at the motor rail) of a move
    """

    now_s: Callable[[], float]
    day_field: Callable[[float], object]
    harvest_w: Callable[[np.ndarray], np.ndarray]
    move_cost: Callable[[float, float], tuple[float, float]]


@dataclass(frozen=True)
class Clock:
    """What the robot itself knows: its clock, its site's computed sun and its own motor.

    now_s      the simulated clock [s since the run's start]
    sun_deg    t_s -> (azimuth_deg, elevation_deg) of the sun, computed (not measured)
    move_cost  (x0_m, x1_m) -> (duration_s, energy_j at the motor rail) of a move: the robot's
               own motor model, the same one the oracle plans with
    """

    now_s: Callable[[], float]
    sun_deg: Callable[[float], tuple[float, float]]
    move_cost: Callable[[float, float], tuple[float, float]] | None = None
