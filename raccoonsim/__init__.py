"""raccoonsim: energy autonomy of solar-powered wire-traversing robots under tree canopies.

Public API (docs/api.md)::

    result = raccoonsim.run("scenarios/crystal-cove-28d.yaml", days=2, overrides={"battery.capacity_ah": 3})
    result.summary["energy_positive"]          # the summary, a dict
    result.timeseries, result.events           # DataFrames indexed by tz-aware time (nothing written)
    result.field                               # the power field, an xarray.DataArray (time x position_m)
    raccoonsim.run(sc, out="out/cc")           # also writes the Parquet files and summary.json

    sc = raccoonsim.load_scenario("scenarios/crystal-cove-28d.yaml", overrides=["policy.kind=stationary"])
    raccoonsim.compare(sc, ["paper_sts", "oracle"])            # a DataFrame, a row per policy
    raccoonsim.sweep("sweep.yaml", "out/sweep").summary        # on Dask; a DataFrame, a row per run
    raccoonsim.size("scenarios/crystal-cove-28d.yaml", "battery.capacity_ah", 0.5, 4).value
    raccoonsim.report("out/cc")                                # out/cc/report.html
"""

from ._version import __version__
from .errors import ScenarioError
from .config.loading import load_scenario
from .schema.scenario import Scenario
from .batch.compare import compare
from .batch.sizing import SizeResult, size
from .batch.sweep import SweepResult, run_sweep
from .config.sweepfile import load_sweep
from .sim.run import RunResult, run
from .outputs.report import write_report as report

#: ``run_sweep`` under the name of its command
sweep = run_sweep

__all__ = ["__version__", "ScenarioError", "Scenario", "RunResult", "SizeResult", "SweepResult", "compare",
           "load_scenario", "load_sweep", "report", "run", "run_sweep", "size", "sweep"]
