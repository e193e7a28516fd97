"""The commands that run many scenarios on Dask: ``sweep`` and ``size``."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any, Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from ..config.sweepfile import DEFAULT_MAX_RUNS
from ..errors import ScenarioError
from .app import DAYS_HELP, SCHEDULER_HELP, SET_HELP, WORKERS_HELP, app, console, terminate_as_interrupt


@app.command()
def sweep(
    sweep_file: Path = typer.Argument(..., help="Sweep YAML file (see docs/sweeps.md)."),
    out: Path = typer.Option(..., "--out", "-o", help="Output directory; rerunning into it resumes the sweep."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help=SCHEDULER_HELP),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help=WORKERS_HELP),
    days: Optional[float] = typer.Option(None, "--days", help="Override the sweep's days (simulation.duration_days)."),
    timeseries: bool = typer.Option(False, "--timeseries", help="Also write each run's time series and events "
                                                               "(DIR/runs/, DIR/events/, partitioned by run_id)."),
    retry_failed: bool = typer.Option(False, "--retry-failed", help="Run again the runs recorded with an error."),
    warm_cache: bool = typer.Option(False, "--warm-cache", help="Run one run per distinct canopy before the rest "
                                                               "of its runs (its shading table computed once)."),
    max_runs: int = typer.Option(DEFAULT_MAX_RUNS, "--max-runs", min=1,
                                 help="Refuse a sweep of more runs than this (counted before any is planned)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> int:
    """Run every combination of a sweep file on Dask; one row per run in DIR/summary.parquet."""
    from ..batch.sweep import load_sweep, run_sweep

    plan = load_sweep(sweep_file, days=days, max_runs=max_runs)  # every run's scenario validated before any starts
    err = console(stderr=True)
    if plan.duplicates:
        err.print(f"note: {plan.duplicates} combinations repeat a run already in the sweep; each runs once")
    try:
        with terminate_as_interrupt(), contextlib.ExitStack() as stack:
            progress = None
            if not quiet:
                bar = stack.enter_context(Progress(
                    TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("runs"),
                    TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=err))
                task = bar.add_task(sweep_file.stem, total=len(plan.runs))

                def progress(done: int, total: int) -> None:
                    bar.update(task, completed=done, total=total)
            res = run_sweep(plan, out, scheduler=scheduler, workers=workers, timeseries=timeseries,
                            retry_failed=retry_failed, warm_cache=warm_cache, progress=progress)
    except KeyboardInterrupt:
        err.print(f"interrupted: the finished runs are kept in {out}/rows/ and {out}/summary.parquet; "
                  "rerun the same command to run the rest")
        return 130
    table = res.summary
    positive = int(table["energy_positive"].fillna(False).astype(bool).sum()) if "energy_positive" in table else 0
    console().print(f"{res.total} runs: {res.computed} run now, {res.skipped} already done, {res.failed} failed; "
                    f"{positive} energy-positive", markup=False)
    console().print(f"wrote {res.summary_path}", markup=False)
    return 1 if res.failed else 0


def _why(s: dict[str, Any]) -> str:
    return (f"min SOC {s['min_soc']:.3f}, min voltage {s['min_voltage_v']:.2f} V, brownouts {s['brownouts']}, "
            f"motor undervoltage stops {s['motor_undervoltage_stops']}")


@app.command()
def size(
    scenario: Path = typer.Argument(..., help="Scenario YAML file."),
    vary: str = typer.Option(..., "--vary", help="The numeric key to size, e.g. battery.capacity_ah."),
    range_: str = typer.Option(..., "--range", help="LO,HI: the interval searched, e.g. 1,20."),
    min_soc: Optional[float] = typer.Option(None, "--min-soc", min=0.0, max=1.0,
                                            help="Also require the SOC to stay at or above this."),
    tol: Optional[float] = typer.Option(None, "--tol", help="Width of the final bracket (default: 1 % of HI - LO; "
                                                            "1 for an integer key)."),
    days: Optional[float] = typer.Option(None, "--days", help=DAYS_HELP),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help=SCHEDULER_HELP),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help=WORKERS_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document on stdout instead of the text "
                                                       "(for CI; exit codes unchanged)."),
) -> int:
    """The smallest value of a key for which the run stays energy-positive (parallel bisection on Dask)."""
    from ..batch.sizing import parse_range
    from ..batch.sizing import size as api_size
    from ..config.sweepfile import key_type

    kind = key_type(vary)
    if kind is None:
        raise ScenarioError("--vary", vary, "not a numeric scenario key (see docs/scenario.md)")
    lo, hi = parse_range(range_, kind is int)
    r = api_size(scenario, vary, lo, hi, min_soc=min_soc, tol=tol, days=days, overrides=set_,
                 scheduler=scheduler, workers=workers)
    need = "energy-positive" + (f" with SOC >= {min_soc:g}" if min_soc is not None else "")
    if as_json:
        from dataclasses import asdict

        from .machine import print_json

        print_json({"command": "size", "scenario": str(scenario), "requirement": need, **asdict(r)})
        return 1 if r.status == "hi_fails" else 0
    out = console()
    if r.status == "hi_fails":
        s = r.fail_summary
        out.print(f"{vary}: even {hi:g} is not {need} ({_why(s)}); "
                  f"try a higher top of the range", markup=False)
        return 1
    s = r.summary
    out.print(f"{vary} = {r.value:.6g}", markup=False)
    if r.status == "lo_passes":
        out.print(f"  the bottom of the range, {lo:g}, already passes: {need}, min SOC {s['min_soc']:.3f}",
                  markup=False)
        return 0
    f = r.fail_summary
    out.print(f"  passes at {r.value:.6g}: {need}, min SOC {s['min_soc']:.3f}, min voltage {s['min_voltage_v']:.2f} V",
              markup=False)
    out.print(f"  fails at {r.fail_value:.6g} ({_why(f)}); bracket "
              f"width {r.value - r.fail_value:.3g} <= tol {r.tol:.3g}; {r.runs} runs in {r.rounds} rounds on "
              f"{r.workers} workers", markup=False)
    if not r.monotone:
        out.print("  warning: a probe above the answer failed; passing is not monotone in this key here",
                  markup=False)
    return 0
