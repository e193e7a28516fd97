"""The scenario's sections for the robot and its work: ``robot``, ``policy`` and ``mission``
(with its ``stations``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from .base import PAPER, Section, param


class Station(Section):
    """A place on the wire to sample at least every ``interval_s``."""

    position_m: float = param(10.0, "m", "-", "Where the station is, along the wire from anchor A.", ge=0)
    interval_s: float = param(7200.0, "s", "-", "Longest time the station may go unsampled.", ge=60, le=30 * 86400)


class Mission(Section):
    """Monitoring: sampling stations, the payload, the radio, and the energy-aware arbitration."""

    stations: list[Station] = Field(default_factory=list, description="Sampling stations (none: no mission).",
                                    json_schema_extra={"unit": "-", "source": "-"})
    sample_duration_s: float = param(120.0, "s", "assumption: a soil-moisture or camera reading",
                                     "How long one sample takes at a station.", gt=0, le=86400)
    sample_power_w: float = param(0.5, "W", "assumption: a small sensor payload at 5 V",
                                  "Payload power while sampling, at the 5 V rail.", ge=0, le=100)
    radio_energy_j: float = param(30.0, "J", "assumption: a LoRa/cellular uplink of a few kB",
                                  "Energy of one uplink at the 5 V rail.", ge=0, le=1e5)
    radio_power_w: float = param(1.0, "W", "assumption: a small radio transmitting",
                                 "Radio power during an uplink (duration = energy / power).", gt=0, le=100)
    uplink_interval_s: float = param(21600.0, "s", "the issue: an uplink every six hours",
                                     "Time between uplinks.", ge=60, le=30 * 86400)
    reserve_soc: float = param(0.3, "-", "assumption: keep a third of the pack for a night and a dull day",
                               "SOC the energy-aware arbitration keeps, on top of the need until the next sun.",
                               ge=0, lt=1)
    arbitration: Literal["always", "energy_aware"] = param(
        "energy_aware", "-", "the issue (Notomista and Egerstedt: persistification by an energy barrier)",
        "`always`: every task when due. `energy_aware`: start a task only if the stored energy stays above "
        "`reserve_soc` plus the need until the next expected sun after it; otherwise defer it.")
    sun_elevation_deg: float = param(10.0, "deg", "assumption: below it the canopy leaves little to harvest",
                                     "The next expected sun: the next time the sun rises above this elevation.",
                                     ge=0, le=60)
    retry_s: float = param(1800.0, "s", "assumption", "Wait before looking again at a deferred task.", gt=0, le=86400)


class Robot(Section):
    """The robot's mechanics on the wire."""

    mass_kg: float = param(1.5, "kg", "assumption: a RaccoonBot-sized robot", "Robot mass.", gt=0, le=100)
    speed_m_s: float = param(1.0 / 60.0, "m/s", PAPER + ": 1 m/min, held by a PID loop",
                             "Cruise speed along the wire.", gt=0, le=5)
    friction_coefficient: float = param(0.05, "-", "assumption: rolling friction mostly in the support pulleys",
                                        "Pulley friction force as a fraction of the weight's normal component.", ge=0, le=2)
    gear_ratio: float = param(28.0, "-", PAPER + ": 28:1 worm gear", "Gear reduction from motor to wheels.", gt=0)
    gear_efficiency: float = param(0.35, "-", "assumption: a self-locking worm gear is below 50 % efficient",
                                   "Forward efficiency of the worm gear.", gt=0, le=1)
    wheel_radius_m: float = param(0.02, "m", "assumption", "Drive wheel radius.", gt=0, le=1)
    motor_torque_constant_n_m_a: float = param(
        0.2, "N m/A", "assumption: a 12 V gearmotor whose free speed at 12 V drives the robot at ~2.5 m/min "
        "(the paper: 1 m/min is under half the maximum)",
        "Torque constant (= back-EMF constant in V s/rad) at the shaft that drives the worm (a gearmotor's output).",
        gt=0, le=100)
    motor_resistance_ohm: float = param(8.0, "ohm", "assumption: small 12 V gearmotor", "Winding resistance.",
                                        gt=0, le=1000)
    motor_no_load_current_a: float = param(0.03, "A", "assumption: small 12 V gearmotor",
                                           "No-load current (the motor's own friction).", ge=0, le=10)
    motor_inertia_kg_m2: float = param(2e-5, "kg m2", "assumption: gearmotor rotor reflected to its output",
                                       "Rotor inertia at the drive shaft (the robot's mass is added, reflected).",
                                       gt=0, le=1)
    pid_kp: float = param(0.15, "1/(m/min)", "assumption: tuned so a step to 1 m/min is within 2 % in ~0.5 s, "
                          "without overshoot or ringing (the loop is unstable above ~0.46)",
                          "Speed PID: proportional gain, duty per m/min of speed error.", ge=0, le=100)
    pid_ki: float = param(4.0, "1/(m/min s)", "assumption: tuned with pid_kp", "Speed PID: integral gain.", ge=0, le=1000)
    pid_kd: float = param(0.0, "s/(m/min)", "assumption", "Speed PID: derivative gain.", ge=0, le=100)
    pid_period_s: float = param(0.01, "s", "assumption: a 100 Hz control loop",
                                "Speed PID: sample period (a start-up is simulated at a tenth of it, so at most 1 kHz).",
                                ge=0.001, le=1)
    start_m: float = param(1.0, "m", "assumption: installed near anchor A", "Position on the wire at the start of the run (from anchor A).", ge=0)


class Policy(Section):
    """Where on the wire the robot goes, and when: the solar-tracking policy."""

    kind: Literal["paper_sts", "stationary", "periodic_sweep", "oracle", "shade_map"] = param(
        "paper_sts", "-", PAPER,
        "`paper_sts`: the paper's solar-tracking algorithm. `stationary`: never moves. "
        "`periodic_sweep`: traverses the whole wire every `sweep_period_s` and parks at the best reading. "
        "`oracle`: knows the true power field and plans the day's moves by dynamic programming "
        "(an upper bound for scoring the others; see docs/policies.md). `shade_map`: learns power versus "
        "position and time of day from its own readings (exploring on the first sunny day) and plans each "
        "day on that map as the oracle plans on the truth (see docs/policies.md).")
    power_threshold_w: float = param(0.05, "W", PAPER + ": P0 > 0.05 W means sun around",
                                     "Below this measured power the robot sleeps.", ge=0)
    drop_fraction: float = param(0.2, "-", PAPER + ": condition A, 20 % below G_best",
                                 "Re-search when P0 < G_best * (1 - drop_fraction).", ge=0, le=1)
    initial_step_m: float = param(7.8, "m", PAPER + ": the 14:03 trial", "Step of a search after start-up or sleep.", gt=0)
    reinit_step_m: float = param(2.25, "m", PAPER + ": the 14:28 trial", "Step of a search re-entered on condition A.",
                                 gt=0)
    initial_inertia: float = param(1.0, "-", "open in the paper: I starts at 1", "Inertia coefficient I at a search's start.",
                                   gt=0, le=10)
    damping: float = param(0.5, "-", "open in the paper: halving on each reversal, as a bisection",
                           "Damping zeta: I <- I * zeta on each change of direction.", gt=0, lt=1)
    min_step_m: float = param(0.25, "m", "open in the paper: one field cell; smaller steps cannot see a difference",
                              "A search ends when |step * I| falls below this.", gt=0)
    max_iterations: int = param(60, "-", "assumption: a safety bound, never reached with the defaults",
                                "Upper bound on moves in one search.", ge=1, le=10000)
    wait_s: float = param(0.05, "s", PAPER + ": T_p >= 50 ms for the MPPT", "Wait after a move before measuring.", ge=0)
    check_period_s: float = param(1500.0, "s", PAPER + ": trials 25 minutes apart",
                                  "Period of the wake-ups that check P0 and condition A.", ge=1, le=86400)
    sweep_period_s: float = param(3600.0, "s", "assumption: an hour, about twice the time a sweep of the 30 m wire takes",
                                  "`periodic_sweep`: time parked between the end of one sweep and the start of the next.",
                                  gt=0, le=86400)
    sweep_step_m: float = param(1.0, "m", "assumption: narrower than a sun fleck (crowns of 2.5-5 m radius)",
                                "`periodic_sweep`: spacing of the readings along a sweep.", gt=0)
    oracle_epoch_s: float = param(300.0, "s", "assumption: finer than the 25 min wake-ups, coarser than a 1 m move (60 s)",
                                  "`oracle`: spacing of the decision epochs of its plan (the time grid).",
                                  gt=0, le=86400)
    oracle_position_step_m: float = param(1.0, "m", "assumption: narrower than a sun fleck",
                                          "`oracle`: spacing of the positions it plans over (the position grid).",
                                          gt=0)
    retry_wait_s: float = param(30.0, "s", "assumption: the firmware retries a failed reading soon, not at once",
                                "Wait before retrying a failed sensor reading.", gt=0, le=86400)
    max_retries: int = param(3, "-", "assumption",
                             "Quick retries of a failed reading; after these it retries every check_period_s.",
                             ge=0, le=1000)
    map_known_fraction: float = param(0.5, "-", "tuned: 0.3, 0.5 and 0.8 tried on the default scenario's first 7 days "
                                      "(0.8 re-explores for days; docs/policies.md)",
                                      "`shade_map`: explore (walk the wire, reading every `sweep_step_m`) while fewer "
                                      "plan positions than this hold a reading from an earlier day within `map_reach_s` "
                                      "of the time of day.",
                                      ge=0, le=1)
    map_slot_s: float = param(300.0, "s", "assumption: the oracle's epoch; a sun fleck crosses a 1 m cell in minutes",
                              "`shade_map`: width of the map's time-of-day slots (and of its holds between readings).",
                              ge=10, le=3600)
    map_reach_s: float = param(3600.0, "s", "assumption: a walk of the 30 m wire and back takes an hour",
                               "`shade_map`: how near in the time of day (either side) a past reading must be "
                               "for its position to count as known.", gt=0, le=86400)
    map_hold_fraction: float = param(0.75, "-", "tuned: 0.6, 0.75 and 0.9 tried on the default scenario's first 5 days, "
                                     "0.75 kept after the four scenarios of docs/policies.md (in sample)",
                                     "`shade_map`: while exploring, hold (a slot at a time, at most `map_hold_slots`) where a "
                                     "reading reaches this fraction of the clear-sky ceiling.", gt=0, le=2)
    map_hold_slots: int = param(6, "-", "tuned: 1, 3, 6 and 12 tried on the four scenarios of docs/policies.md "
                                "(in sample), then 3, 6 and 12 per patch on the six; 6 slots of 300 s stay within "
                                "`map_reach_s`, so the walk's map still covers the day",
                                "`shade_map`: while exploring, the most slots held in one sunny patch (moves along "
                                "it included) before walking on through it; the count restarts after a reading "
                                "below the hold level and at each end of the wire.", ge=1, le=1000)
    map_probe_drop: float = param(0.1, "-", "tuned: 0.05 and 0.1 tried on the four scenarios of docs/policies.md "
                                  "(in sample)",
                                  "`shade_map`: while following its plan, read the neighbouring plan positions when a "
                                  "sunlit reading, relative to the clear-sky ceiling, falls this far below the best "
                                  "since the last move (0: never).", ge=0, lt=1)
