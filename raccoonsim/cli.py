"""Command line: ``raccoonsim run | check | validate | compare | plot field | plot control``.

Thin by design: each command parses, calls the public API, prints, and returns an exit code.
``main(argv) -> int`` is the entry point the tests call; errors a user can cause become one
line on stderr and exit code 2, with no traceback and no output directory.

Exit codes: 0 ok; 1 ``check`` found a scenario that is not energy-positive; 2 bad input;
3 internal error (a bug, not the input: one line names it, ``RACCOONSIM_DEBUG=1`` shows the
traceback; a failed ``run`` leaves neither ``DIR/`` nor ``DIR.partial/``); 130 interrupted
(the days simulated so far are kept in ``DIR.partial/``).
"""

from __future__ import annotations

import contextlib
import fnmatch
import os
import shutil
import signal
import sys
from pathlib import Path
from typing import Any, Optional

import numpy as np

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from . import __version__
from .errors import ScenarioError
from .config.loading import load_scenario
from .schema.scenario import Scenario

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Energy autonomy of solar-powered wire-traversing robots under tree canopies.")

SET_HELP = "Override a scenario key, e.g. --set battery.capacity_ah=4 (value parsed as YAML); repeatable."
DAYS_HELP = "Override simulation.duration_days."


def _console(stderr: bool = False) -> Console:
    stream = sys.stderr if stderr else sys.stdout
    width = None if stream.isatty() else 120  # logs and CI: do not squeeze tables to 80 columns
    return Console(stderr=stderr, highlight=False, soft_wrap=True, width=width)


def _run_one(sc: Scenario, source: str, out_dir: Path | None, show_progress: bool, resume: bool = False):
    from . import run as api_run

    if not show_progress:
        return api_run(sc, out_dir=out_dir, source=source, resume=resume)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("days"), TimeElapsedColumn(), console=_console(stderr=True), transient=True) as bar:
        task = bar.add_task(sc.name, total=None)
        return api_run(sc, out_dir=out_dir, source=source, resume=resume,
                       progress=lambda done, total: bar.update(task, completed=done, total=total))


def summary_table(summary: dict[str, Any], title: str) -> Table:
    t = Table(title=title, show_header=True, header_style="bold")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    rows = [
        ("policy", summary["policy"]),
        ("simulated days", f"{summary['sim_days']:.2f}"),
        ("harvested", f"{summary['harvested_wh']:.2f} Wh"),
        ("consumed (logic + motor)", f"{summary['consumed_wh']:.2f} Wh"),
        ("  of which motor", f"{summary['motor_wh']:.2f} Wh"),
        ("sensor + charger + converter losses",
         f"{summary['sensor_loss_wh'] + summary['charger_loss_wh'] + summary['converter_loss_wh']:.2f} Wh"),
        ("battery loss", f"{summary['battery_loss_wh']:.3f} Wh"),
        ("change in stored energy", f"{summary['delta_stored_wh']:+.2f} Wh"),
        ("energy balance error", f"{summary['energy_balance_error_wh']:.2e} Wh"),
        ("distance travelled", f"{summary['distance_m']:.1f} m"),
        ("SOC start / min / end", f"{summary['initial_soc']:.3f} / {summary['min_soc']:.3f} / {summary['final_soc']:.3f}"),
        ("min battery voltage", f"{summary['min_voltage_v']:.2f} V"),
        ("brownouts", str(summary["brownouts"])),
        ("energy-positive", "yes" if summary["energy_positive"] else "NO"),
        ("wall time", f"{summary['wall_s']:.2f} s"),
    ]
    for k, v in rows:
        t.add_row(k, v)
    return t


@contextlib.contextmanager
def _terminate_as_interrupt():
    """SIGTERM (a CI runner or a batch system stopping the job) ends a run like Ctrl-C does."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        previous = None
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


class _RunFailed(Exception):
    """A run that raised: the scenario it ran, and the error (for main's one line)."""

    def __init__(self, scenario: str, error: BaseException):
        self.scenario, self.error = scenario, error
        super().__init__(f"{scenario}: {error}")


RUN_FILES = {"timeseries.parquet", "events.parquet", "summary.json", "summary.json.tmp", "overview.png",
             "report.html", "parts", "checkpoint.json", "checkpoint.json.tmp", ".timeseries.parquet.tmp",
             ".events.parquet.tmp"}
RUN_FILE_PATTERNS = ("control-move-*.png",)  # written into a run directory by `plot control`


def _check_replaceable(d: Path) -> None:
    """A directory a run may overwrite: absent, empty, or holding only a run's own files."""
    if not d.exists():
        return
    if not d.is_dir():
        raise ScenarioError(str(d), None, "--out exists and is not a directory")
    foreign = sorted(p.name for p in d.iterdir() if p.name not in RUN_FILES
                     and not any(fnmatch.fnmatch(p.name, pat) for pat in RUN_FILE_PATTERNS))
    if foreign:
        raise ScenarioError(str(d), None, f"--out holds files that are not a raccoonsim run's "
                                          f"(e.g. {foreign[0]!r}); choose another directory")


@app.command()
def run(
    scenario: Path = typer.Argument(..., help="Scenario YAML file."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output directory (default: out/<scenario file stem>)."),
    days: Optional[float] = typer.Option(None, "--days", help=DAYS_HELP),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar and no summary table."),
    plot: bool = typer.Option(True, "--plot/--no-plot", help="Also draw overview.png (power field, SOC, energy per day)."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted run (DIR.partial/) from its last "
                                "checkpoint, with the same scenario, --set and --days."),
) -> int:
    """Simulate a scenario; write timeseries.parquet, events.parquet, summary.json and overview.png."""
    sc = load_scenario(scenario, set_, days=days)
    out_dir = out if out is not None else Path("out") / scenario.stem
    partial = out_dir.with_name(out_dir.name + ".partial")
    for d in (out_dir, partial):  # only ever replace what an earlier run wrote
        _check_replaceable(d)
    if resume:
        from .outputs.writer import read_checkpoint

        if read_checkpoint(partial) is None:
            raise ScenarioError(str(partial), None, "--resume: no interrupted run to continue here "
                                                    "(no checkpoint); run without --resume")
    elif partial.exists():
        shutil.rmtree(partial)
    try:
        with _terminate_as_interrupt():
            result = _run_one(sc, str(scenario), partial, show_progress=not quiet, resume=resume)
            if plot:
                from .outputs.plots import overview_png

                overview_png(partial, result.bus.first_day)
    except KeyboardInterrupt:
        _console(stderr=True).print(f"interrupted: the days simulated so far are in {partial}/ "
                                    f"(continue with --resume)")
        return 130
    except Exception as exc:  # a failed run leaves no output; only an interrupted one keeps its days
        if resume and isinstance(exc, ScenarioError):
            raise  # the interrupted run's days stay, for another try
        shutil.rmtree(partial, ignore_errors=True)
        if isinstance(exc, ScenarioError):
            raise
        raise _RunFailed(str(scenario), exc) from exc
    summary = result.summary
    if out_dir.exists():
        shutil.rmtree(out_dir)
    partial.rename(out_dir)
    if not quiet:
        _console().print(summary_table(summary, f"{sc.name}  ({scenario})"))
    written = "timeseries.parquet, events.parquet, summary.json" + (", overview.png" if plot else "")
    _console().print(f"wrote {out_dir}/{written}")
    return 0


@app.command()
def check(
    scenarios: list[Path] = typer.Argument(..., help="Scenario YAML files."),
    min_soc: float = typer.Option(0.0, "--min-soc", min=0.0, max=1.0,
                                  help="A run passes only if its SOC stays above this throughout."),
    days: Optional[float] = typer.Option(None, "--days", help=DAYS_HELP),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
) -> int:
    """Run each scenario; exit 0 if every one stays energy-positive, 1 if any does not."""
    loaded = [(p, load_scenario(p, set_, days=days)) for p in scenarios]  # all validated before any runs
    table = Table(title="raccoonsim check", header_style="bold")
    for col in ("scenario", "policy", "days", "min SOC", "min V", "brownouts", "Δ stored Wh", "result"):
        table.add_column(col, justify="right" if col not in ("scenario", "policy", "result") else "left")
    failed = 0
    for path, sc in loaded:
        s = _run_one(sc, str(path), None, show_progress=sys.stderr.isatty()).summary
        ok = bool(s["energy_positive"] and s["min_soc"] > min_soc)
        failed += not ok
        table.add_row(str(path), s["policy"], f"{s['sim_days']:.1f}", f"{s['min_soc']:.3f}",
                      f"{s['min_voltage_v']:.2f}", str(s["brownouts"]), f"{s['delta_stored_wh']:+.2f}",
                      "pass" if ok else "FAIL")
    _console().print(table)
    _console().print(f"{len(loaded) - failed} of {len(loaded)} scenarios energy-positive "
                     f"(SOC above {min_soc:g} and no brownout throughout)")
    return 1 if failed else 0


@app.command()
def validate(
    scenarios: list[Path] = typer.Argument(..., help="Scenario YAML files."),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
) -> int:
    """Check scenario files (schema, cross-checks, the files they name); no run is simulated."""
    bad = 0
    for path in scenarios:
        try:
            sc = load_scenario(path, set_)
        except ScenarioError as exc:
            _console(stderr=True).print(f"error: {exc.one_line()}", markup=False)
            bad += 1
            continue
        _console().print(f"ok: {path} ({sc.name})", markup=False)
    return 2 if bad else 0


@app.command()
def compare(
    scenario: Path = typer.Argument(..., help="Scenario YAML file."),
    policies: str = typer.Option("paper_sts,stationary,periodic_sweep,oracle", "--policies",
                                 help="Comma-separated policy kinds to run on the same scenario."),
    days: Optional[float] = typer.Option(None, "--days", help=DAYS_HELP),
    out: Optional[Path] = typer.Option(None, "--out", "-o",
                                       help="Output directory (default: out/<scenario file stem>-compare)."),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
) -> int:
    """Run several policies on the same scenario; write comparison.parquet and comparison.png."""
    from .batch import compare as cmp
    from .outputs.writer import provenance
    from .control.registry import POLICIES

    kinds = [k.strip() for k in policies.split(",") if k.strip()]
    unknown = [k for k in kinds if k not in POLICIES]
    if not kinds or unknown:
        what = f"unknown policy {unknown[0]!r}" if unknown else "no policy given"
        raise ScenarioError("--policies", None, f"{what}; choose from {', '.join(POLICIES)}")
    if len(set(kinds)) != len(kinds):
        raise ScenarioError("--policies", None, "a policy is named twice")
    sc = load_scenario(scenario, set_, days=days)
    out_dir = out if out is not None else Path("out") / f"{scenario.stem}-compare"
    if out_dir.exists() and not out_dir.is_dir():
        raise ScenarioError(str(out_dir), None, "--out exists and is not a directory")
    err = _console(stderr=True)
    df = cmp.compare(sc, kinds, source=str(scenario),
                     on_done=lambda k, s: err.print(f"{k}: {s['sim_days']:.1f} days in {s['wall_s']:.1f} s"))
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = provenance(sc.to_dict(), str(scenario))
    meta["policies"] = kinds
    cmp.write_parquet(df, out_dir / "comparison.parquet", meta)
    cmp.comparison_png(df, out_dir / "comparison.png", f"{sc.name}: {sc.simulation.duration_days:g} days")
    t = Table(title=f"{sc.name}  ({scenario}, {sc.simulation.duration_days:g} days)", header_style="bold")
    heads = ["policy", "harvested Wh", "motor Wh", "net Wh", "of oracle", "distance m", "min SOC", "energy-positive",
             "curtailed Wh"]
    for h in heads:
        t.add_column(h, justify="left" if h == "policy" else "right")
    for r in df.itertuples():
        frac = "-" if np.isnan(r.oracle_fraction) else f"{r.oracle_fraction:.1%}"
        t.add_row(r.policy, f"{r.harvested_wh:.2f}", f"{r.motor_wh:.3f}", f"{r.net_wh:.2f}", frac,
                  f"{r.distance_m:.0f}", f"{r.min_soc:.3f}", "yes" if r.energy_positive else "NO",
                  f"{r.curtailed_wh:.2f}")
    _console().print(t)
    if sc.mission.stations:
        tm = Table(title="mission", header_style="bold")
        for h in ("policy", "tasks due", "done", "completion", "longest gap h"):
            tm.add_column(h, justify="left" if h == "policy" else "right")
        for r in df.itertuples():
            tm.add_row(r.policy, str(r.tasks_due), str(r.tasks_done), f"{r.task_completion:.1%}",
                       f"{r.max_gap_s / 3600:.1f}")
        _console().print(tm)
    _console().print("net = harvested + curtailed - motor - logic (what the positions offered, less the loads at their rails)")
    _console().print(f"wrote {out_dir}/comparison.parquet, comparison.png")
    return 0


SCHEDULER_HELP = "Address of a running Dask scheduler (e.g. tcp://10.0.0.5:8786); default: a local cluster."
WORKERS_HELP = "Worker processes of the local cluster (default: one per core)."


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
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> int:
    """Run every combination of a sweep file on Dask; one row per run in DIR/summary.parquet."""
    from .batch.sweep import load_sweep, run_sweep

    plan = load_sweep(sweep_file, days=days)  # every run's scenario validated before any starts
    err = _console(stderr=True)
    if plan.duplicates:
        err.print(f"note: {plan.duplicates} combinations repeat a run already in the sweep; each runs once")
    try:
        with _terminate_as_interrupt(), contextlib.ExitStack() as stack:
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
    _console().print(f"{res.total} runs: {res.computed} run now, {res.skipped} already done, {res.failed} failed; "
                     f"{positive} energy-positive", markup=False)
    _console().print(f"wrote {res.summary_path}", markup=False)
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
) -> int:
    """The smallest value of a key for which the run stays energy-positive (parallel bisection on Dask)."""
    from .batch.sizing import parse_range
    from .batch.sizing import size as api_size
    from .config.sweepfile import key_type

    kind = key_type(vary)
    if kind is None:
        raise ScenarioError("--vary", vary, "not a numeric scenario key (see docs/scenario.md)")
    lo, hi = parse_range(range_, kind is int)
    r = api_size(scenario, vary, lo, hi, min_soc=min_soc, tol=tol, days=days, overrides=set_,
                 scheduler=scheduler, workers=workers)
    need = "energy-positive" + (f" with SOC >= {min_soc:g}" if min_soc is not None else "")
    out = _console()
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


plot_app = typer.Typer(no_args_is_help=True, help="Figures of a scenario's environment (PNG).")
app.add_typer(plot_app, name="plot")


@plot_app.command("field")
def plot_field(
    scenario: Path = typer.Argument(..., help="Scenario YAML file."),
    day: Optional[str] = typer.Option(None, "--day", help="Local date YYYY-MM-DD (default: the run's first day)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="PNG file (default: field-<scenario>-<date>.png)."),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
) -> int:
    """Draw one day's power field (available panel power over time and wire position)."""
    import numpy as np
    import pandas as pd

    from .config.loading import scenario_from_dict
    from .environment.field import field_of_day
    from .outputs.plots import field_png

    sc = load_scenario(scenario, set_)
    tz = sc.site.timezone
    first = sc.start_timestamp().normalize()
    if day is None:
        date = first
    else:
        try:
            date = pd.Timestamp(day)
            if date.tzinfo is not None or date != date.normalize():
                raise ValueError
        except (ValueError, TypeError):
            raise ScenarioError("--day", None, f"expected a date YYYY-MM-DD, got {day!r}") from None
        date = date.tz_localize(tz)
    index = int(round((date - first).total_seconds() / 86400.0))
    n_days = int(np.ceil(sc.simulation.duration_days))
    if not 0 <= index < n_days or sc.start_timestamp() != first:
        # a date outside the run (or a run that starts mid-day): that day on its own
        data = sc.to_dict()
        data["simulation"].update(start=f"{date:%Y-%m-%d}", duration_days=1)
        sc = scenario_from_dict(data, source=str(scenario))
        from .config.loading import check_input_files

        check_input_files(sc, str(scenario))
        index = 0
    fd = field_of_day(sc, index)  # the run's own seeds: the same stand and clouds as a run
    path = out if out is not None else Path(f"field-{scenario.stem}-{date:%Y-%m-%d}.png")
    field_png(fd, path, f"{sc.name}: power field on {date:%Y-%m-%d} ({sc.weather.model} sky, "
                        f"canopy {sc.canopy.source})", start_m=sc.robot.start_m)
    _console().print(f"wrote {path}")
    return 0


@plot_app.command("control")
def plot_control(
    run_dir: Path = typer.Argument(..., help="A run's output directory (from raccoonsim run)."),
    move: int = typer.Option(1, "--move", "-m", min=1, help="Which move of the run, counted from 1."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="PNG file (default: RUN_DIR/control-move-N.png)."),
) -> int:
    """Draw the speed loop over one move of a run: duty cycle, speed and rail power over time."""
    import pandas as pd

    from .hardware import motor as mot
    from .config.loading import scenario_from_dict
    from .outputs.writer import read_metadata
    from .outputs.plots import control_png, moves_from_events
    from .hardware.wire import WireGeometry

    ev_path = run_dir / "events.parquet"
    if not ev_path.is_file():
        raise ScenarioError(str(run_dir), None, "not a run directory (no events.parquet)")
    sc = scenario_from_dict(read_metadata(ev_path)["scenario"], source=str(ev_path))
    moves = moves_from_events(pd.read_parquet(ev_path))
    if move > len(moves):
        raise ScenarioError("--move", None, f"the run made {len(moves)} moves; there is no move {move}")
    t0, x0, x1 = moves[move - 1]
    geom = WireGeometry.from_wire(sc.wire)
    p = mot.MotorParams.from_scenario(sc.robot, rail_v=sc.converters.boost_output_v)
    d = 1.0 if x1 > x0 else -1.0
    trace = mot.simulate_move(abs(x1 - x0), lambda s: float(geom.slope_at(x0 + d * s)), d, p)
    when = sc.start_timestamp() + pd.Timedelta(seconds=t0)
    path = out if out is not None else run_dir / f"control-move-{move}.png"
    control_png(trace, sc.robot.speed_m_s, path,
                f"move {move} of {len(moves)}: {x0:.2f} m -> {x1:.2f} m at {when:%Y-%m-%d %H:%M} ({sc.name})")
    _console().print(f"wrote {path}")
    return 0


@app.command()
def report(
    run_dir: Path = typer.Argument(..., help="A run's output directory (from raccoonsim run)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="HTML file (default: RUN_DIR/report.html)."),
) -> int:
    """Write a self-contained HTML report of a finished run: SOC and voltage, energy per day, position
    over the power field, the STS searches' convergence, the summary."""
    from .outputs.report import write_report

    path = write_report(run_dir, out)
    _console().print(f"wrote {path}", markup=False)
    return 0


@app.callback(invoke_without_command=True)
def _root(version: bool = typer.Option(False, "--version", help="Print the version and exit.")) -> None:
    if version:
        typer.echo(f"raccoonsim {__version__}")
        raise typer.Exit(0)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI on ``argv``; return the exit code (never raises for user errors)."""
    cmd = typer.main.get_command(app)
    try:
        rv = cmd.main(args=list(sys.argv[1:] if argv is None else argv), prog_name="raccoonsim",
                      standalone_mode=False)
    except ScenarioError as exc:
        _console(stderr=True).print(f"error: {exc.one_line()}", markup=False)
        return 2
    except typer.Exit as exc:
        return int(exc.exit_code)
    except (typer.Abort, KeyboardInterrupt):
        return 130
    except Exception as exc:  # noqa: BLE001 - usage errors (click's or typer's own), else a bug: one line
        if not (hasattr(exc, "format_message") and hasattr(exc, "exit_code")):
            return _internal_error(exc)
        msg = " ".join(str(exc.format_message()).split())
        if msg:  # an empty message: the help was printed for a bare command
            ctx = getattr(exc, "ctx", None)
            hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
            _console(stderr=True).print(f"error: {msg}{hint}", markup=False)
        return int(exc.exit_code)
    return int(rv or 0)


def _internal_error(exc: Exception) -> int:
    """A bug, not bad input: one line saying so (exit 3), or the traceback with RACCOONSIM_DEBUG=1."""
    if os.environ.get("RACCOONSIM_DEBUG"):
        raise exc.error if isinstance(exc, _RunFailed) else exc
    where = ""
    if isinstance(exc, _RunFailed):
        where, exc = f"{exc.scenario}: the run failed, no output written: ", exc.error  # type: ignore[assignment]
    text = " ".join(str(exc).split()) or "(no message)"
    _console(stderr=True).print(f"error: {where}internal error: {type(exc).__name__}: {text} "
                                f"(a bug in raccoonsim, not in the input; RACCOONSIM_DEBUG=1 shows the traceback)",
                                markup=False)
    return 3


def entry() -> None:  # console script
    sys.exit(main())
