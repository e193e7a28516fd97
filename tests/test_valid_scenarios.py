"""Valid input, drawn across the whole schema: every scenario the schema accepts either is refused
up front as one located error (a cross-check: exit 2) or runs to its end with sound outputs.

Each example starts from the shipped default, made short (one or two simulated days), and sets
one to five keys, each to a value drawn inside the range the schema allows for it (its bounds,
its choices: the five policies, the weather models, the converter and sensor models), sometimes
with an injected fault of a random kind. The run must then end with a closed energy balance,
finite numbers, SOC in [0, 1], the battery never below ``battery.v_min`` by more than
round-off, and the robot on the wire. A ``ScenarioError`` (what the CLI prints on one line and
exits 2 with) is an acceptable outcome; any other exception is what the CLI calls "a bug in
raccoonsim" (exit 3) and fails the test.

The draws that only change how long a run takes are bounded so that a case takes about a
second: the grid step is at least 10 s, the field at most 1.5 million values a day, the
synthetic canopy's cells at least 0.25 m. ``derandomize=True``: CI sees the same 200 cases every
time; ``RACCOONSIM_VALID_CASES=N`` runs N of them (with a fresh random seed if
``RACCOONSIM_VALID_SEED`` is set), by hand.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import annotated_types as at
import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import raccoonsim
from raccoonsim.config.loading import read_yaml, scenario_from_dict
from raccoonsim.errors import ScenarioError
from raccoonsim.schema.scenario import FAULT_KINDS, Scenario, field_model

DEFAULT = Path(__file__).resolve().parents[1] / "scenarios" / "crystal-cove-28d.yaml"

N_CASES = int(os.environ.get("RACCOONSIM_VALID_CASES", "200"))
SEED = os.environ.get("RACCOONSIM_VALID_SEED")
LOG = os.environ.get("RACCOONSIM_VALID_LOG")  # a file each drawn case is appended to, before it runs

#: keys not drawn: names, dates, zones and paths (strings other tests cover), lists of sections
SKIP = {"name", "site.timezone", "simulation.start", "simulation.duration_days", "weather.path",
        "weather.csv_timezone", "canopy.path", "wire.anchor_a_xy_m", "wire.anchor_b_xy_m", "panel.cec_module",
        "canopy.leaf_fall_start", "canopy.leaf_fall_end", "canopy.leaf_out_start", "canopy.leaf_out_end",
        "weather.clouds.transition_per_hour", "converters.boost_curve", "converters.buck_boost_curve",
        "mission.stations", "faults"}


def _leaves(model=Scenario, prefix=""):
    for name, f in model.model_fields.items():
        sub = field_model(model, name)
        if sub is not None and get_origin(f.annotation) is not list:
            yield from _leaves(sub, f"{prefix}{name}.")
        elif prefix + name not in SKIP:
            yield prefix + name, f


LEAVES = dict(_leaves())


def _bounds(f) -> tuple[float, float, bool, bool]:
    lo, hi, lo_open, hi_open = -math.inf, math.inf, False, False
    for m in f.metadata:
        if isinstance(m, at.Ge):
            lo = m.ge
        elif isinstance(m, at.Gt):
            lo, lo_open = m.gt, True
        elif isinstance(m, at.Le):
            hi = m.le
        elif isinstance(m, at.Lt):
            hi, hi_open = m.lt, True
    return lo, hi, lo_open, hi_open


@st.composite
def _value(draw, key: str):
    f = LEAVES[key]
    ann = f.annotation
    args = [a for a in get_args(ann) if a is not type(None)]
    if get_origin(ann) is Literal:
        return draw(st.sampled_from(get_args(ann)))
    base = args[0] if args and get_origin(ann) is not None else ann
    lo, hi, lo_open, hi_open = _bounds(f)
    default = f.default if isinstance(f.default, (int, float)) and not isinstance(f.default, bool) else 1.0
    if not math.isfinite(lo):
        lo = -abs(default) * 10 - 10
    if not math.isfinite(hi):
        hi = max(abs(default), 1.0) * 1000.0 + lo
    if base is int:
        a, b = math.ceil(lo + (1 if lo_open else 0)), math.floor(hi - (1 if hi_open else 0))
        return draw(st.one_of(st.sampled_from([a, b]), st.integers(a, b)))
    eps = 1e-9 * max(1.0, abs(hi - lo))
    a, b = lo + (eps if lo_open else 0.0), hi - (eps if hi_open else 0.0)
    pick = [st.sampled_from([a, b, float(default) if a <= default <= b else a]), st.floats(a, b)]
    if a > 0 and b / a > 100:  # wide positive ranges: every decade
        pick.append(st.floats(math.log10(a), math.log10(b)).map(lambda e: min(max(10.0 ** e, a), b)))
    return float(draw(st.one_of(*pick)))


def _bounded_cost(data: dict[str, Any]) -> None:
    """Keep a case to about a second (the module docstring says which draws are bounded)."""
    sim = data["simulation"]
    sim["step_s"] = max(float(sim.get("step_s", 60.0)), 10.0)
    length = float(data.get("wire", {}).get("length_m", 30.0))
    rows = 86400.0 / sim["step_s"]
    positions = length / float(sim.get("position_step_m", 0.25))
    if rows * positions > 1.5e6:
        sim["position_step_m"] = min(10.0, length * rows / 1.5e6)
    canopy = data.setdefault("canopy", {})
    canopy["cell_size_m"] = max(float(canopy.get("cell_size_m", 0.5)), 0.25)


@st.composite
def cases(draw):
    data = read_yaml(DEFAULT)
    data["simulation"]["duration_days"] = draw(st.sampled_from([1.0, 2.0, 0.3]))
    keys = draw(st.lists(st.sampled_from(sorted(LEAVES)), min_size=1, max_size=5, unique=True))
    sets = {}
    for key in keys:
        value = draw(_value(key))
        node = data
        *path, leaf = key.split(".")
        for p in path:
            node = node.setdefault(p, {})
        node[leaf] = value
        sets[key] = value
    if draw(st.integers(0, 3)) == 0:
        kind = draw(st.sampled_from(sorted(FAULT_KINDS)))
        fault = {"kind": kind, "start_day": draw(st.floats(0.0, 1.5))}
        data.setdefault("faults", []).append(fault)
        sets["faults"] = fault
    _bounded_cost(data)
    return data, sets


def _check_run(sc: Scenario, result, out) -> None:
    s = result.summary
    assert s["complete"]
    for k, v in s.items():
        if isinstance(v, float):
            assert math.isfinite(v), k
    harvested = s["harvested_wh"]
    assert abs(s["energy_balance_error_wh"]) <= 1e-9 * max(harvested, 1.0) + 1e-9
    assert 0.0 <= s["final_soc"] <= 1.0 and 0.0 <= s["min_soc"] <= 1.0
    ts = pd.read_parquet(out / "timeseries.parquet")
    num = ts.select_dtypes("number")
    assert np.isfinite(num.to_numpy()).all()
    assert ts["soc"].between(0.0, 1.0).all()
    assert ts["position_m"].between(-1e-9, sc.wire.length_m + 1e-9).all()
    floor = min(sc.battery.v_min, sc.converters.buck_boost_min_input_v)
    assert ts["battery_voltage_v"].min() >= floor - 1e-6, (ts["battery_voltage_v"].min(), floor)


@settings(max_examples=N_CASES, deadline=None, derandomize=SEED is None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])
@given(case=cases())
def test_every_valid_scenario_runs_or_is_refused_up_front(case, tmp_path_factory):
    data, sets = case
    if LOG:
        with open(LOG, "a") as fh:
            fh.write(repr(sets) + "\n")
    try:
        sc = scenario_from_dict(data, "drawn.yaml")
    except ScenarioError as exc:
        event(f"refused: {exc.key}")
        return  # refused before any run: one located line, exit 2
    out = tmp_path_factory.mktemp("valid") / "run"
    try:
        result = raccoonsim.run(sc, out_dir=out)
    except ScenarioError:
        return  # e.g. a drawn combination the run can only refuse once it is built: still exit 2
    except Exception as exc:  # what the CLI would call a bug (exit 3)
        pytest.fail(f"{type(exc).__name__}: {exc} with {sets}")
    event("ran")
    _check_run(sc, result, out)
