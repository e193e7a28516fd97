"""Persistent monitoring under an energy budget: sampling stations, payload and radio, and the
energy-aware arbitration (scenario section ``mission``).

The robot runs its solar policy and its mission together. A station is due ``interval_s``
after it was last sampled (the deployment counts as a sample); an uplink every
``uplink_interval_s``. A due task is taken at the policy's next wait (a search is never cut).

Arbitration (``mission.arbitration``):

- ``always``: every task when due (the naive baseline).
- ``energy_aware``: a discrete-time energy barrier, after the SlothBot's persistification
  (Notomista & Egerstedt, control barrier functions on stored energy). Before a task, with E
  the energy stored now, the task's predicted energy E_task (the travel there and back at the
  motor's battery-side power, the payload or radio through the 5 V converter) and the logic's
  need E_need until the next expected sun (the next time the computed sun rises above
  ``sun_elevation_deg``; canopy and clouds ignored), the task starts only if

      E - E_task - E_need >= E(reserve_soc)

  and is otherwise deferred, with the margin in the event row, and looked at again after
  ``retry_s``. Harvest during the task is not counted (conservative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..environment.solar import SunTable
from ..hardware import battery as bat
from ..hardware import converters as conv
from ..hardware import motor as mot
from ..hardware import speed_loop
from ..schema.scenario import Mission


def move_battery_cost(x0_m: float, x1_m: float, geometry, motor: mot.MotorParams,
                      boost: conv.ConverterParams) -> tuple[float, float]:
    """A move's duration and battery-side energy: the rail's mean power through the boost.

    E = P_in(P) T, with T and the mean rail power P of :func:`raccoonsim.hardware.speed_loop.move_rail_power`
    and P_in the boost's input power (:func:`raccoonsim.hardware.converters.drawn_w`).

    Parameters
    ----------
    x0_m, x1_m : float
        Where the move starts and ends [m].
    geometry : raccoonsim.hardware.wire.WireGeometry
        The wire.
    motor : raccoonsim.hardware.motor.MotorParams
        The drive.
    boost : raccoonsim.hardware.converters.ConverterParams
        The motor rail's converter.

    Returns
    -------
    tuple of float
        (duration [s], battery-side energy [J]).
    """
    dur, w = speed_loop.move_rail_power(x0_m, x1_m, geometry, motor)
    return dur, float(conv.drawn_w(w, boost)) * dur


def task_energy_j(kind: str, station_m: float | None, x0_m: float, mission: Mission,
                  move_cost: Callable[[float, float], tuple[float, float]],
                  payload_draw_w: Callable[[float], float]) -> tuple[float, float]:
    """A task's predicted battery-side energy E_task and its duration, from the robot at ``x0_m``.

    A sample: E_task = P_extra(sample_power_w) sample_duration_s + E(x0 -> station) +
    E(station -> x0), each move's energy and time from ``move_cost`` (no move closer than
    1 nm). An uplink: T = radio_energy_j / radio_power_w, E_task = P_extra(radio_power_w) T.

    Parameters
    ----------
    kind : str
        ``"sample"`` or ``"uplink"``.
    station_m : float or None
        The station's position [m] (a sample's).
    x0_m : float
        The robot's position [m].
    mission : raccoonsim.schema.scenario.Mission
        The payload's and the radio's powers and durations.
    move_cost : callable
        ``(a_m, b_m) -> (duration [s], battery-side energy [J])`` of a move.
    payload_draw_w : callable
        A load's extra battery-side draw [W] for its power at the rail [W].

    Returns
    -------
    tuple of float
        (E_task [J], duration [s]).
    """
    if kind == "uplink":
        duration_s = mission.radio_energy_j / mission.radio_power_w
        return payload_draw_w(mission.radio_power_w) * duration_s, duration_s
    energy_j = payload_draw_w(mission.sample_power_w) * mission.sample_duration_s
    duration_s = mission.sample_duration_s
    for a, b in ((x0_m, station_m), (station_m, x0_m)):
        if abs(b - a) > 1e-9:
            move_s, move_j = move_cost(a, b)
            energy_j += move_j
            duration_s += move_s
    return energy_j, duration_s


def need_until_sun_j(logic_draw_w: float, after_s: float, sun_s: float, horizon_s: float = 3 * 86400.0) -> float:
    """The logic's battery-side need until the next expected sun, E_need = P min(max(t_sun - t, 0), H).

    None if the sun is up; at most ``horizon_s`` of it (no sun in sight is not an infinite need).

    Parameters
    ----------
    logic_draw_w : float
        The logic's battery-side draw P [W].
    after_s : float
        From when t [s] (the task's end).
    sun_s : float
        The next expected sun t_sun [s] (``inf``: none in the table).
    horizon_s : float
        The longest need counted H [s].

    Returns
    -------
    float
        E_need [J].
    """
    return logic_draw_w * min(max(sun_s - after_s, 0.0), horizon_s)


def should_start(stored_j: float, task_j: float, need_j: float, reserve_j: float) -> bool:
    """The energy barrier E - E_task - E_need >= E(reserve_soc): the task keeps the reserve
    after itself and the logic's need until the next sun (all in J)."""
    return stored_j - task_j - need_j >= reserve_j


@dataclass(frozen=True)
class Arbitration:
    """The energy barrier's decision on one task, with the numbers its event row prints [J]."""

    start: bool
    stored_j: float
    task_j: float
    need_j: float
    reserve_j: float

    @property
    def margin_wh(self) -> float:
        """(E - E_task - E_need - E(reserve_soc)) / 3600 [Wh]: >= 0 when the task may start."""
        return (self.stored_j - self.task_j - self.need_j - self.reserve_j) / 3600.0

    def deferred_detail(self, what: str) -> str:
        """The ``*_deferred`` event row's detail: every term of the barrier in Wh."""
        return (f"{what}: reserve; stored {self.stored_j / 3600:.3f} Wh, task {self.task_j / 3600:.3f} Wh, need "
                f"until sun {self.need_j / 3600:.3f} Wh, reserve {self.reserve_j / 3600:.3f} Wh, margin "
                f"{self.margin_wh:.3f} Wh")


@dataclass
class Task:
    kind: str  # "sample" or "uplink"
    station: int | None
    due_s: float
    retry_s: float = -math.inf  # a deferred task is looked at again from here on
    announced: bool = False  # its task_due row written

    @property
    def event(self) -> str:
        """The stem of the task's event rows: ``uplink`` or ``sample`` (``sample_due``, ...)."""
        return "uplink" if self.kind == "uplink" else "sample"

    @property
    def label(self) -> str:
        """What the task's event rows name: ``uplink`` or ``station N``."""
        return "uplink" if self.kind == "uplink" else f"station {self.station}"


def arbitrate(task: Task, now_s: float, position_m: float, mission: Mission, *, logic_w: float,
              buck: conv.ConverterParams, boost: conv.ConverterParams, bstate: bat.BatteryState,
              battery_params: bat.BatteryParams,
              geometry, motor: mot.MotorParams, sun: SunTable) -> Arbitration:
    """The energy-aware arbitration of ``task`` at ``now_s`` (the module's barrier).

    E is the pack's stored energy without the RC capacitors' (``stored_energy_j(...,
    include_rc=False)``); E_task from :func:`task_energy_j` with the moves at their battery-side
    cost (:func:`move_battery_cost`) and the payload's extra draw through the buck,
    P_in(P_logic + P) - P_in(P_logic); E_need from :func:`need_until_sun_j` at the logic's
    battery-side draw P_in(P_logic) from the task's end until the table's next sun above
    ``mission.sun_elevation_deg`` (looked up every 10 min); the reserve E(reserve_soc) at the pack's
    present capacity.

    Parameters
    ----------
    task : Task
        The task due.
    now_s : float
        Now [s since the run's start].
    position_m : float
        The robot's position [m].
    mission : raccoonsim.schema.scenario.Mission
        The mission's parameters.
    logic_w : float
        The logic rail's load [W].
    buck, boost : raccoonsim.hardware.converters.ConverterParams
        The logic's and the motor's converters.
    bstate : raccoonsim.hardware.battery.BatteryState
        The pack's state now.
    battery_params : raccoonsim.hardware.battery.BatteryParams
        The pack.
    geometry : raccoonsim.hardware.wire.WireGeometry
        The wire.
    motor : raccoonsim.hardware.motor.MotorParams
        The drive.
    sun : raccoonsim.environment.solar.SunTable
        The run's computed sun.

    Returns
    -------
    Arbitration
        Whether the task starts now, and E, E_task, E_need and the reserve [J].
    """
    station_m = mission.stations[task.station].position_m if task.kind == "sample" else None
    task_j, dur = task_energy_j(
        task.kind, station_m, position_m, mission, lambda a, b: move_battery_cost(a, b, geometry, motor, boost),
        lambda w: float(conv.drawn_w(logic_w + w, buck) - conv.drawn_w(logic_w, buck)))
    after = now_s + dur
    need_j = need_until_sun_j(float(conv.drawn_w(logic_w, buck)), after,
                              sun.next_sun_s(after, mission.sun_elevation_deg))
    stored = bat.stored_energy_j(bstate, battery_params, include_rc=False)
    reserve = 3600.0 * bat.stored_energy_wh(mission.reserve_soc, battery_params, bstate.capacity_ah)
    return Arbitration(should_start(stored, task_j, need_j, reserve), stored, task_j, need_j, reserve)


@dataclass
class MissionState:
    """The mission's schedule and record: what is due, what was done, when each station was sampled."""

    params: Mission
    end_s: float
    sampled_s: list[list[float]] = field(default_factory=list)
    due: int = 0
    done: int = 0
    deferred: int = 0
    tasks: list[Task] = field(default_factory=list)

    @classmethod
    def from_scenario(cls, params: Mission, end_s: float) -> MissionState:
        """Every station due ``interval_s`` after the start, the uplink ``uplink_interval_s``."""
        state = cls(params, end_s, [[0.0] for _ in params.stations])
        state.tasks = [Task("sample", i, station.interval_s) for i, station in enumerate(params.stations)]
        if params.stations:
            state.tasks.append(Task("uplink", None, params.uplink_interval_s))
        return state

    @property
    def active(self) -> bool:
        return bool(self.params.stations)

    def next_time(self) -> float:
        """When the next task may be taken (its due time, or its retry time if deferred)."""
        return min((max(t.due_s, t.retry_s) for t in self.tasks), default=math.inf)

    def pop(self, now_s: float) -> Task | None:
        """The most overdue task that may be taken now."""
        ready = [t for t in self.tasks if max(t.due_s, t.retry_s) <= now_s + 1e-6]
        return min(ready, key=lambda t: t.due_s) if ready else None

    def announce(self, task: Task) -> bool:
        if task.announced:
            return False
        task.announced = True
        self.due += 1
        return True

    def finish(self, task: Task, now_s: float) -> None:
        self.done += 1
        interval = (self.params.stations[task.station].interval_s if task.kind == "sample"
                    else self.params.uplink_interval_s)
        if task.kind == "sample":
            self.sampled_s[task.station].append(now_s)
        task.due_s = now_s + interval
        task.retry_s = -math.inf
        task.announced = False

    def defer(self, task: Task, now_s: float) -> None:
        self.deferred += 1
        task.retry_s = now_s + self.params.retry_s

    def summary(self, end_s: float) -> dict[str, float]:
        """``tasks_due``, ``tasks_done``, ``task_completion``, ``max_gap_s`` (the longest time any
        station went unsampled, the run's end included), ``tasks_deferred``."""
        gaps = [float(np.max(np.diff(np.append(s, end_s)))) for s in self.sampled_s]
        # a task due within the run but not reached (the run ended first) still counts as due
        due = self.due + sum(1 for t in self.tasks if not t.announced and t.due_s <= end_s)
        return {"tasks_due": due, "tasks_done": self.done,
                "task_completion": self.done / due if due else 1.0,
                "tasks_deferred": self.deferred,
                "max_gap_s": max(gaps) if gaps else 0.0}

