"""The power layer's memos give what the functions they memoise give, to the bit (a zero's sign included)."""

from __future__ import annotations

import dataclasses

import numpy as np

from raccoonsim.hardware import battery as bat
from raccoonsim.hardware import mppt as mppt_mod
from raccoonsim.hardware import sensors
from raccoonsim.power.chain import PanelChain
from raccoonsim.power.stepwise import LastStep
from raccoonsim.schema.scenario import Scenario


def _bits(x) -> bytes:
    return np.float64(x).tobytes()


def _result_bits(r: bat.StepResult) -> list:
    out = []
    for f in dataclasses.fields(r):
        v = getattr(r, f.name)
        out.append(_bits(v) if isinstance(v, float) else v)
    return out


def test_the_last_step_is_the_battery_step_for_every_argument_sequence():
    sc = Scenario()
    p = bat.BatteryParams.from_scenario(sc.battery)
    states = [bat.BatteryState.initial(p, s) for s in (0.0, 0.3, 0.95)]
    memo = LastStep()
    calls = [(st, w, 60.0, fl) for st in states for w in (0.0, -0.0, 0.4, -0.2, 0.4) for fl in (0.0, 3.0, 3.0)]
    calls += [(st, w, dt, fl) for w in (0.0, 0.4) for dt in (60.0, 30.0) for fl in (0.0, 3.0) for st in states]
    for st, w, dt, fl in calls + calls[::-1]:
        got = memo(st, w, dt, p, fl)
        want = bat.step(st, w, dt, p, v_floor=fl)
        assert _result_bits(got) == _result_bits(want)


def test_the_panel_chain_memo_is_the_chain_for_every_light_sequence():
    sc = Scenario()
    tracker = mppt_mod.MpptParams.from_scenario(sc.mppt, sc.panel)
    params = sensors.Ina219.from_scenario(sc.sensor, np.random.default_rng(0)).params
    memo, fresh = PanelChain(tracker, params), None
    lights = [0.0, -0.0, 0.0, 0.05, 0.05, 1e-6, 0.8, 0.8, 0.0, 2.1, np.float64(0.8)]
    for x in lights + lights[::-1]:
        fresh = PanelChain(tracker, params)
        assert [_bits(v) for v in memo(x)] == [_bits(v) for v in fresh(x)]
