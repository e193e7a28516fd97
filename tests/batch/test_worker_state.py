"""A worker runs many scenarios in one process: a run's results must not depend on the runs before it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from raccoonsim.batch.cluster import run_task
from raccoonsim.config.sweepfile import plan_sweep

ROOT = Path(__file__).resolve().parents[2]
CLOUDS = ROOT / "scenarios" / "crystal-cove-clouds-28d.yaml"
VOLATILE = {"wall_s", "provenance"}


def _plan(seeds: list[int]):
    return plan_sweep({"scenario": str(CLOUDS), "days": 2, "grid": {"weather.seed": seeds}})


def _facts(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in VOLATILE}


def test_a_run_after_others_in_one_process_is_the_run_alone(tmp_path):
    plan = _plan([3, 4])
    after = [run_task(r.scenario, None, False) for r in plan.runs]  # as a worker does, one after another
    assert all(o["error"] is None for o in after)
    # the second seed alone, in a fresh interpreter
    code = ("import json, sys; from raccoonsim.batch.cluster import run_task; "
            "print(json.dumps(run_task(json.loads(sys.stdin.read()), None, False)['summary']))")
    alone = subprocess.run([sys.executable, "-c", code], input=json.dumps(plan.runs[1].scenario), text=True,
                           capture_output=True, check=True, cwd=ROOT)
    got = json.loads(alone.stdout.strip().splitlines()[-1])
    assert _facts(json.loads(json.dumps(after[1]["summary"]))) == _facts(got)
