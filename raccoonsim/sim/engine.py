"""The engine: the only module that knows SimPy.

Processes
    controller  drives the policy generator: Measure -> a reading, Move -> the motion,
                Wait -> a timeout. On a brownout the policy is dropped; when the pack has
                recovered above ``battery.restart_soc`` the robot reboots and a fresh policy
                starts from its initial conditions, as the firmware would.
    motion      a move at cruise speed: sets the bus's motion, waits the travel time.
    days        wakes at each day boundary so the bus closes the day (a row group).

Decisions are events; the energy between them is integrated by the power bus
(:mod:`raccoonsim.bus`) on the environment grid. The MPPT's settling (50 ms) is left out of
the energy integral (under one part in 10^4 of a minute) but a reading taken before it has
settled sees it.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd
import simpy

from ..hardware import battery as bat
from ..hardware import converters as conv
from ..hardware import motor as mot
from ..control import registry
from ..control.protocol import Clock, Measure, Move, Wait, World
from ..power.bus import PowerBus, event_row
from ..environment.faults import FaultSchedule
from .mission import MissionState, need_until_sun_j, next_sun_s, should_start, task_energy_j
from ..environment.field import PowerField
from ..hardware.wire import WireGeometry
from ..errors import ScenarioError
from ..outputs.writer import RunWriter, provenance, read_checkpoint
from ..schema.scenario import Scenario


@dataclass
class RunResult:
    summary: dict[str, Any]
    out_dir: Path | None
    bus: PowerBus = field(repr=False)


class Engine:
    """Wires the scenario's components into SimPy processes and runs them."""

    SUN_TABLE_S = 120.0  # spacing of the computed sun's table that shade_map's Clock reads [s]
    MISSION_SUN_S = 600.0  # the mission's "next sun" is looked up on every 5th entry of it [s]

    def __init__(self, sc: Scenario, source: str | None = None):
        self.sc = sc
        self.source = source
        root = np.random.SeedSequence(sc.seed)
        # one child per component, in a fixed order: adding one never changes the others
        self.seeds = dict(zip(("canopy", "weather", "sensors", "policy"), root.spawn(4)))
        self.field = PowerField(sc, np.random.default_rng(self.seeds["canopy"]), self.seeds["weather"])
        self.wire = WireGeometry.from_wire(sc.wire)
        self.motor = mot.MotorParams.from_scenario(sc.robot, rail_v=sc.converters.boost_output_v)
        self.faults = FaultSchedule.from_scenario(sc)
        self.mission = MissionState.from_scenario(sc.mission, self.field.end_s)
        self._sun_table: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._controller_proc = None
        self._motion_proc = None

    def run(self, out_dir: Path | None = None, progress: Callable[[int, int], None] | None = None,
            resume: bool = False) -> RunResult:
        """Run the scenario; with ``out_dir``, write its outputs there, a checkpoint at each
        day's end. ``resume``: ``out_dir`` holds an interrupted run of the same scenario; the
        days it finished are simulated again without writing (the run is deterministic: the
        same scenario and seed give the same rows) and the state at its last checkpoint is
        checked against the one recorded, then the run goes on writing from the next day."""
        sc = self.sc
        wall0 = _time.perf_counter()
        meta = provenance(sc.to_dict(), self.source)
        scenario_sha = _sha(meta["scenario"])
        ck = None
        if resume:
            ck = read_checkpoint(out_dir) if out_dir is not None else None
            if ck is None:
                raise ScenarioError(str(out_dir), None, "nothing to resume: no checkpoint (run without --resume)")
            if ck.get("scenario_sha256") != scenario_sha:
                raise ScenarioError(str(out_dir), None, "cannot resume: it was written by another scenario "
                                                        "(or other --set/--days); run without --resume")
        writer = (RunWriter(out_dir, sc.site.timezone, meta, resume_day=ck["day"] if ck else None,
                            start=self.field.start) if out_dir is not None else None)
        n_days = self.field.n_days()

        def on_day(day: int, cols: dict, events: list) -> None:
            if writer is not None:
                state = {"scenario_sha256": scenario_sha, "state_sha256": _state_digest(bus, writer, events)}
                if ck is not None and day <= ck["day"]:  # replaying what the interrupted run wrote
                    if day == ck["day"] and state["state_sha256"] != ck["state_sha256"]:
                        raise _ResumeMismatch()
                else:
                    writer.write_day(cols, events, day)
                    writer.checkpoint(day, state)
            if progress is not None:
                progress(day + 1, n_days)

        bus = PowerBus(sc, self.field, on_day, np.random.default_rng(self.seeds["sensors"]), self.wire,
                       faults=self.faults)
        env = simpy.Environment()
        self._controller_proc = env.process(self._controller(env, bus))
        env.process(self._days(env, bus))
        if self.faults:
            env.process(self._fault_marks(env, bus))
            for t in self.faults.resets:
                env.process(self._reset(env, bus, t))
        complete = False
        try:
            try:
                env.run(until=bus.end_s)
            except _ResumeMismatch:  # (raised inside a SimPy process: a plain exception, mapped here)
                raise ScenarioError(str(out_dir), None, "cannot resume: simulating the written days again does "
                                                        "not reproduce the checkpoint's state (another version "
                                                        "or other input files?)") from None
            bus.advance(bus.end_s)
            if self.faults.fades:
                bus.fade_capacity(self.faults.capacity_factor(bus.end_s), bus.end_s)
            if writer is not None and bus.events:  # events after the last row (the run's end)
                writer.write_events(bus.events)
                bus.events = []
            complete = True
        finally:
            bus.flush()
            self.field.close()  # keep the shading bins computed, even for an interrupted run
            summary = self._summary(bus, _time.perf_counter() - wall0, complete)
            if writer is not None:
                writer.close(summary)
        return RunResult(summary, out_dir, bus)

    # ---- processes ---------------------------------------------------------------------
    def _days(self, env: simpy.Environment, bus: PowerBus):
        while True:
            yield env.timeout(86400.0 - (env.now % 86400.0))
            bus.advance(env.now)
            if self.faults.fades:
                bus.fade_capacity(self.faults.capacity_factor(env.now), env.now)

    def _motion(self, env: simpy.Environment, bus: PowerBus, target_m: float):
        """A move to ``target_m``; stalls and gusts (faults) stop it where the robot is: a stall
        ends it, a gust pauses it until the gust has passed."""
        faults = self.faults
        try:
            while True:
                if faults.stalled(env.now):
                    bus.events.append(event_row(env.now, "motor_stall", bus))
                    return bus.position_m
                gust_end = faults.gust_end(env.now)
                if gust_end is not None:
                    bus.events.append(event_row(env.now, "gust_pause", bus))
                    yield env.timeout(gust_end - env.now)
                    continue
                bus.advance(env.now)  # the bus's clock to now: the move starts here
                dur = bus.start_motion(target_m, self.motor)
                if dur <= 0:
                    return bus.position_m
                cut = min(faults.next_stall(env.now), faults.next_gust(env.now)) - env.now
                if cut < dur:
                    yield env.timeout(cut)
                    bus.stop_motion(env.now)
                    continue  # stalled: reported and ended above; a gust: paused above, then on
                yield env.timeout(dur)
                bus.finish_motion()
                return bus.position_m
        except simpy.Interrupt:  # a reset of the logic rail: the motor driver stops too
            bus.stop_motion(env.now)
            return bus.position_m

    def _reset(self, env: simpy.Environment, bus: PowerBus, t_s: float):
        """A ``brownout`` fault: the logic rail resets at ``t_s`` and the policy restarts."""
        if t_s >= bus.end_s:
            return
        yield env.timeout(t_s - env.now)
        bus.advance(env.now)
        bus.events.append(event_row(env.now, "fault_reset", bus))
        if bus.alive:  # a robot already browned out reboots when its pack recovers anyway
            if self._motion_proc is not None and self._motion_proc.is_alive:
                self._motion_proc.interrupt("reset")
            if self._controller_proc is not None and self._controller_proc.is_alive:
                self._controller_proc.interrupt("reset")

    def _fault_marks(self, env: simpy.Environment, bus: PowerBus):
        """An event row where each windowed fault starts and ends."""
        marks = []
        for kind, w in self.faults.windows:
            marks += [(w.t0_s, f"{kind}_start"), (w.t1_s, f"{kind}_end")]
        for t, name in sorted(marks):
            if t >= bus.end_s:
                break
            if t > env.now:
                yield env.timeout(t - env.now)
            bus.events.append(event_row(env.now, name, bus))

    def _controller(self, env: simpy.Environment, bus: PowerBus):
        sc = self.sc
        while True:
            world = self._world(env, bus) if registry.needs_world(sc.policy.kind) else None
            clock = self._clock(env) if registry.needs_clock(sc.policy.kind) else None
            policy = registry.make_policy(sc.policy, sc.wire.length_m, bus.position_m, world=world, clock=clock)
            gen = policy.run()
            boot = bus.boots
            try:
                yield from self._drive(env, bus, policy, gen, boot)
            except simpy.Interrupt:  # a logic reset: a fresh policy from its initial conditions
                gen.close()
                bus.events.append(event_row(env.now, "policy_restart", bus))
                continue

    def _drive(self, env: simpy.Environment, bus: PowerBus, policy, gen, boot: int):
        """Run the policy while the robot is alive; on a brownout wait until it restarts."""
        sc = self.sc
        result: Any = None
        faults = bool(self.faults)
        mission = self.mission.active
        motor = self.motor
        while bus.alive:
            now = env.now
            bus.advance(now)
            if not bus.alive or bus.boots != boot:  # browned out (and maybe back): reboot
                break
            bus.state_label = policy.state.value
            cmd = gen.send(result)
            if policy.events:
                for d in policy.events:  # decisions taken before this command, stamped now
                    bus.events.append(event_row(now, d.decision, bus, d))
                policy.events.clear()
            bus.state_label = policy.state.value
            if isinstance(cmd, Measure):
                result = bus.measure(now)
            elif isinstance(cmd, Move):
                if faults:
                    self._motion_proc = env.process(self._motion(env, bus, cmd.target_m))
                    result = yield self._motion_proc
                else:  # nothing can stop or interrupt the move: _motion without faults, inline
                    dur = bus.start_motion(cmd.target_m, motor)  # (the bus is at now already)
                    if dur > 0:
                        yield env.timeout(dur)
                        bus.finish_motion()
                    result = bus.position_m
            elif isinstance(cmd, Wait):
                if cmd.duration_s > 0:
                    if mission:
                        yield from self._wait_with_mission(env, bus, cmd.duration_s)
                    else:
                        yield env.timeout(cmd.duration_s)
                result = None
            else:  # pragma: no cover - a policy bug, not user input
                raise TypeError(f"unknown command {cmd!r}")
        gen.close()
        # dead: poll until the pack has recovered, then reboot with a fresh policy
        while not bus.alive:
            yield env.timeout(sc.policy.check_period_s)
            bus.advance(env.now)

    # ---- the mission (raccoonsim.mission) ------------------------------------------------
    def _wait_with_mission(self, env: simpy.Environment, bus: PowerBus, duration_s: float):
        """The policy's wait, with the mission's due tasks taken in it."""
        t_end = env.now + duration_s
        while True:
            nxt = self.mission.next_time()
            if nxt >= t_end - 1e-9:
                if t_end > env.now:
                    yield env.timeout(t_end - env.now)
                return
            if nxt > env.now:
                yield env.timeout(nxt - env.now)
            bus.advance(env.now)
            if not bus.alive:
                if t_end > env.now:
                    yield env.timeout(t_end - env.now)
                return
            task = self.mission.pop(env.now)
            if task is not None:
                yield from self._task(env, bus, task)

    def _move_power(self, x0_m: float, x1_m: float) -> tuple[float, float]:
        """A move's duration [s] and mean power at the motor rail [W] (motor.py's profile)."""
        ms = mot.move_profile(x0_m, x1_m, self.wire, self.motor)
        return float(ms.duration_s), float(ms.mean_power_w)

    def _move_cost(self, bus: PowerBus, x0_m: float, x1_m: float) -> tuple[float, float]:
        """A move's duration [s] and battery-side energy [J]: the rail's power through the boost
        (the mission's budget)."""
        dur, w = self._move_power(x0_m, x1_m)
        return dur, float(conv.drawn_w(w, bus.boost)) * dur

    def _move_cost_rail(self, x0_m: float, x1_m: float) -> tuple[float, float]:
        """A move's duration [s] and energy at the motor rail [J]: the motor term of ``raccoonsim
        compare``'s net energy, hence what the oracle and shade_map plan with."""
        dur, w = self._move_power(x0_m, x1_m)
        return dur, w * dur

    def _sun(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The computed sun every SUN_TABLE_S over the run and two days beyond (one call, kept):
        (t_s, unwrapped azimuth [rad], apparent elevation [deg]), for the mission's "next sun"
        and shade_map's Clock."""
        if self._sun_table is None:
            from ..environment import solar

            site = self.sc.site
            t = np.arange(0.0, self.field.end_s + 2 * 86400.0, self.SUN_TABLE_S)
            sp = solar.solar_position(pd.DatetimeIndex(self.field.start + pd.to_timedelta(t, unit="s")),
                                      site.latitude_deg, site.longitude_deg, site.altitude_m)
            self._sun_table = (t, np.unwrap(np.radians(sp["azimuth"].to_numpy(dtype=float))),
                               sp["apparent_elevation"].to_numpy(dtype=float))
        return self._sun_table

    def _next_sun_s(self, t_s: float) -> float:
        t, _, el = self._sun()
        k = int(round(self.MISSION_SUN_S / self.SUN_TABLE_S))  # the mission looks every 10 min
        return next_sun_s(t[::k], el[::k], t_s, self.sc.mission.sun_elevation_deg)

    def _task(self, env: simpy.Environment, bus: PowerBus, task):
        m = self.sc.mission
        name = "uplink" if task.kind == "uplink" else "sample"
        what = "uplink" if task.kind == "uplink" else f"station {task.station}"
        if self.mission.announce(task):
            bus.events.append(event_row(env.now, f"{name}_due", bus, detail=what))
        if m.arbitration == "energy_aware":
            bus.sync()  # the pack's state now, not the deferred integration's
            lo = bus.logic_w
            task_j, dur = task_energy_j(
                task.kind, m.stations[task.station].position_m if task.kind == "sample" else None, bus.position_m, m,
                lambda a, b: self._move_cost(bus, a, b),
                lambda w: float(conv.drawn_w(lo + w, bus.buck) - conv.drawn_w(lo, bus.buck)))
            after = env.now + dur
            need_j = need_until_sun_j(float(conv.drawn_w(lo, bus.buck)), after, self._next_sun_s(after))
            stored = bat.stored_energy_j(bus.bstate, bus.bp, include_rc=False)
            reserve = 3600.0 * bat.stored_energy_wh(m.reserve_soc, bus.bp, bus.bstate.capacity_ah)
            margin_wh = (stored - task_j - need_j - reserve) / 3600.0
            if not should_start(stored, task_j, need_j, reserve):
                self.mission.defer(task, env.now)
                bus.events.append(event_row(env.now, f"{name}_deferred", bus, detail=(
                    f"{what}: reserve; stored {stored / 3600:.3f} Wh, task {task_j / 3600:.3f} Wh, need until "
                    f"sun {need_j / 3600:.3f} Wh, reserve {reserve / 3600:.3f} Wh, margin {margin_wh:.3f} Wh")))
                return
        bus.events.append(event_row(env.now, f"{name}_started", bus, detail=what))
        if task.kind == "uplink":
            bus.advance(env.now)
            bus.set_payload(m.radio_power_w)
            yield env.timeout(m.radio_energy_j / m.radio_power_w)
            bus.advance(env.now)
            bus.set_payload(0.0)
        else:
            back = bus.position_m
            self._motion_proc = env.process(self._motion(env, bus, m.stations[task.station].position_m))
            yield self._motion_proc
            bus.advance(env.now)
            bus.set_payload(m.sample_power_w)
            yield env.timeout(m.sample_duration_s)
            bus.advance(env.now)
            bus.set_payload(0.0)
            self._motion_proc = env.process(self._motion(env, bus, back))
            yield self._motion_proc
        if bus.alive:
            self.mission.finish(task, env.now)
            bus.events.append(event_row(env.now, f"{name}_done", bus, detail=what))
        else:  # browned out during the task: not done, due again
            bus.events.append(event_row(env.now, f"{name}_failed", bus, detail=f"{what}: brownout"))

    def _world(self, env: simpy.Environment, bus: PowerBus):
        """The oracle's read-only view: the clock, the day's true field, the harvest and the move costs."""
        from ..hardware import mppt as mppt_mod

        return World(lambda: float(env.now), bus.day_field_at, lambda a: mppt_mod.tracked_power_at_w(a, bus.mp),
                     self._move_cost_rail)

    def _clock(self, env: simpy.Environment):
        """The clock and the computed sun, as a robot that knows its site would have them."""
        # the tabulated sun, interpolated linearly: a robot's firmware would tabulate it too;
        # over 2 min the elevation's curvature is < 0.01 deg
        t, az, el = self._sun()

        def sun_deg(t_s: float) -> tuple[float, float]:
            u = min(max(float(t_s) / self.SUN_TABLE_S, 0.0), t.size - 1.000001)
            i = int(u)
            f = u - i
            a = math.degrees(az[i] + (az[i + 1] - az[i]) * f) % 360.0
            return a, float(el[i] + (el[i + 1] - el[i]) * f)

        return Clock(lambda: float(env.now), sun_deg, self._move_cost_rail)

    # ---- summary -----------------------------------------------------------------------
    def _summary(self, bus: PowerBus, wall_s: float, complete: bool) -> dict[str, Any]:
        led = bus.ledger
        wh = 1.0 / 3600.0
        stored0 = bat.stored_energy_j(bus.bstate0, bus.bp) * wh
        stored1 = bat.stored_energy_j(bus.bstate, bus.bp) * wh
        harvested = led.harvested_j * wh
        consumed = (led.logic_j + led.motor_j) * wh
        losses = (led.sensor_loss_j + led.charger_loss_j + led.converter_loss_j + led.battery_loss_j) * wh
        delta = stored1 - stored0
        err = harvested - (consumed + losses + delta)
        energy_positive = bool(bus.brownouts == 0 and bus.motor_stops == 0 and bus.min_soc > 0.0
                               and bus.min_voltage_v > bus.bp.v_min)
        return {
            "name": self.sc.name,
            "policy": self.sc.policy.kind,
            "complete": complete,
            "sim_days": bus.t_s / 86400.0,
            "wall_s": wall_s,
            "available_wh": led.available_j * wh,
            "harvested_wh": harvested,
            "curtailed_wh": led.curtailed_j * wh,
            "consumed_wh": consumed,
            "logic_wh": led.logic_j * wh,
            "motor_wh": led.motor_j * wh,
            "sensor_loss_wh": led.sensor_loss_j * wh,
            "charger_loss_wh": led.charger_loss_j * wh,
            "converter_loss_wh": led.converter_loss_j * wh,
            "battery_loss_wh": led.battery_loss_j * wh,
            "stored_start_wh": stored0,
            "stored_end_wh": stored1,
            "delta_stored_wh": delta,
            "energy_balance_error_wh": err,
            "energy_balance_rel": err / harvested if harvested > 0 else 0.0,
            "initial_soc": bus.soc0,
            "final_soc": bus.soc,
            "min_soc": bus.min_soc,
            "min_voltage_v": bus.min_voltage_v,
            "brownouts": bus.brownouts,
            "motor_undervoltage_stops": bus.motor_stops,
            "mppt_settling_s": bus.mp.settling_s,
            "mppt_tracking_efficiency": bus.mp.tracking_efficiency,
            "final_capacity_ah": bus.bstate.capacity_ah,
            "equivalent_full_cycles": bat.equivalent_full_cycles(bus.bstate, bus.bp),
            "brownout_s": bus.brownout_s,
            "distance_m": bus.distance_m,
            "payload_wh": led.payload_j * wh,
            **self.mission.summary(bus.t_s),
            "moving_s": bus.moving_s,
            "energy_positive": energy_positive,
        }


def _sha(obj: Any) -> str:
    import hashlib
    import json

    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def _state_digest(bus: PowerBus, writer: RunWriter, events: list) -> str:
    """A hash of the state at a day's end that a resumed run must reproduce: the pack, the
    ledger, the robot, the sensor's random generator, and how many rows and events exist."""
    st = bus.bstate
    led = bus.ledger
    state = {
        "battery": [st.soc, list(st.v_rc), st.capacity_ah, st.throughput_ah, st.charging_enabled],
        "ledger": [getattr(led, f) for f in sorted(vars(led))],
        "robot": [bus.position_m, bus.alive, bus.boots, bus.brownouts, bus.distance_m, bus.motor_stops],
        "rng": bus.sensor.rng.bit_generator.state,
        "rows": bus.t_s,
        "events": len(events),
    }
    return _sha(state)


class _ResumeMismatch(Exception):
    """A resumed run's replay did not reproduce the checkpoint's state."""
