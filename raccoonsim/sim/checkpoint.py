"""What a resumed run checks: the scenario's digest, and the state's at each day's end.

A run writing its outputs records, at each simulated day's end, ``checkpoint.json``
(:meth:`raccoonsim.outputs.writer.RunWriter.checkpoint`) with two SHA-256 digests of canonical
JSON (keys sorted, anything not JSON as its ``str``): the resolved scenario's, and the
state's that the next day starts from (:func:`state_digest`). The run is deterministic, so
``--resume`` simulates the written days again without writing and requires the same state
digest at the checkpoint's day before it writes on.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from ..errors import ScenarioError
from ..outputs.writer import check_parts, read_checkpoint
from ..power.bus import PowerBus


def sha256_of(obj: Any) -> str:
    """The SHA-256 (hex) of ``obj`` as JSON with sorted keys (``default=str``)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def state_digest(bus: PowerBus, events: list) -> str:
    """The digest of the state at a day's end that a resumed run must reproduce.

    Parameters
    ----------
    bus : raccoonsim.power.bus.PowerBus
        The run's bus at the day's end: the pack (SOC, RC voltages, capacity, throughput,
        charging), the ledger, the robot (position, alive, boots, brownouts, distance, motor
        stops), the sensor's random generator and the bus's time.
    events : list
        The day's event rows (their count is part of the state).

    Returns
    -------
    str
        :func:`sha256_of` that state.
    """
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
    return sha256_of(state)


def resume_point(out_dir: Path | None, scenario_sha: str) -> dict[str, Any]:
    """The checkpoint of the interrupted run in ``out_dir`` that a run of ``scenario_sha`` may
    continue, or :class:`ScenarioError` (no checkpoint, another scenario's, a finished run's,
    or parts that do not cover its days or do not match their digests).

    Returns
    -------
    dict
        ``day`` (the last day written), ``scenario_sha256`` and ``state_sha256``.
    """
    ck = read_checkpoint(out_dir) if out_dir is not None else None
    if ck is None:
        raise ScenarioError(str(out_dir), None, "nothing to resume: no checkpoint (run without --resume)")
    if ck.get("scenario_sha256") != scenario_sha:
        raise ScenarioError(str(out_dir), None, "cannot resume: it was written by another scenario "
                                                "(or other --set/--days); run without --resume")
    if ck.get("finished"):
        raise ScenarioError(str(out_dir), None, "nothing to resume: the run is finished")
    check_parts(out_dir, ck)
    return ck


class ResumeMismatch(Exception):
    """A resumed run's replay did not reproduce the checkpoint's state."""


def replay_mismatch_error(out_dir: Path | None) -> ScenarioError:
    """The user's error for a :class:`ResumeMismatch`."""
    return ScenarioError(str(out_dir), None, "cannot resume: simulating the written days again does not "
                                             "reproduce the checkpoint's state (another version or other "
                                             "input files?)")
