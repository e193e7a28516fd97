"""raccoonsim: energy autonomy of solar-powered wire-traversing robots under tree canopies.

Public API::

    sc = raccoonsim.load_scenario("scenarios/crystal-cove-28d.yaml", overrides=["policy.kind=stationary"])
    result = raccoonsim.run(sc, out_dir="out/cc")
    result.summary["energy_positive"]

    plan = raccoonsim.load_sweep("sweep.yaml")            # every run validated, none started
    raccoonsim.run_sweep(plan, "out/sweep").summary       # on Dask; a DataFrame, a row per run
    raccoonsim.size("scenarios/crystal-cove-28d.yaml", "battery.capacity_ah", 0.5, 4).value
"""

from ._version import __version__
from .errors import ScenarioError
from .loading import load_scenario
from .scenario import Scenario
from .sizing import size
from .sweep import run_sweep
from .sweepfile import load_sweep


def run(scenario, out_dir=None, progress=None, source=None, resume=False):
    """Simulate ``scenario``; write outputs to ``out_dir`` if given. Returns a RunResult.

    ``resume``: ``out_dir`` holds an interrupted run of the same scenario (its checkpoint);
    continue it from the day after its last checkpoint."""
    from pathlib import Path

    from .engine import Engine
    from .output import check_summary

    result = Engine(scenario, source=source).run(Path(out_dir) if out_dir is not None else None, progress=progress,
                                                 resume=resume)
    if result.summary.get("complete"):
        check_summary(result.summary)  # written or not, a NaN or infinity is never returned as a result
    return result


__all__ = ["__version__", "ScenarioError", "Scenario", "load_scenario", "load_sweep", "run", "run_sweep", "size"]
