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
from .config.loading import load_scenario
from .schema.scenario import Scenario
from .batch.sizing import size
from .batch.sweep import run_sweep
from .config.sweepfile import load_sweep
from .sim.run import run


__all__ = ["__version__", "ScenarioError", "Scenario", "load_scenario", "load_sweep", "run", "run_sweep", "size"]
