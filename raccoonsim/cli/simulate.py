"""The commands that simulate scenarios one at a time: ``run``, ``check``, ``validate``, ``compare``."""

from __future__ import annotations

import fnmatch
import shutil
import sys
from pathlib import Path
from typing import Any, Optional

import numpy as np
import typer
from rich import box
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from ..config.loading import load_scenario
from ..errors import ScenarioError
from ..schema.scenario import Scenario
from . import defaults
from .app import DAYS_HELP, SET_HELP, RunFailed, app, console, terminate_as_interrupt


JSON_HELP = "Print one JSON document on stdout instead of the table (for CI; exit codes unchanged)."
#: a scenario's entry in ``check --json``, beside ``scenario`` and ``passed`` (summary.json's keys)
CHECK_KEYS = ("name", "policy", "sim_days", "min_soc", "final_soc", "min_voltage_v", "brownouts",
              "motor_undervoltage_stops", "delta_stored_wh", "harvested_wh", "consumed_wh", "energy_positive",
              "wall_s")


def _run_one(sc: Scenario, source: str, out_dir: Path | None, show_progress: bool, resume: bool = False):
    from .. import run as api_run

    if not show_progress:
        return api_run(sc, out_dir=out_dir, source=source, resume=resume)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("days"), TimeElapsedColumn(), console=console(stderr=True), transient=True) as bar:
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
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output directory (default: out/<scenario file stem>; "
                                   "with --set or --days, out/<stem>-<policy>-<hash of them>)."),
    days: Optional[float] = typer.Option(None, "--days", help=DAYS_HELP),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar and no summary table."),
    plot: bool = typer.Option(True, "--plot/--no-plot", help="Also draw overview.png (power field, SOC, energy per day)."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted run (DIR.partial/) from its last "
                                "checkpoint, with the same scenario, --set and --days."),
) -> int:
    """Simulate a scenario; write timeseries.parquet, events.parquet, summary.json and overview.png."""
    sc = load_scenario(scenario, set_, days=days)
    out_dir = out if out is not None else defaults.run_dir(scenario, sc.policy.kind, set_, days)
    partial = out_dir.with_name(out_dir.name + ".partial")
    for d in (out_dir, partial):  # only ever replace what an earlier run wrote
        _check_replaceable(d)
    if resume:
        from ..outputs.writer import read_checkpoint

        if read_checkpoint(partial) is None:
            raise ScenarioError(str(partial), None, "--resume: no interrupted run to continue here "
                                                    "(no checkpoint); run without --resume")
    elif partial.exists():
        shutil.rmtree(partial)
    try:
        with terminate_as_interrupt():
            result = _run_one(sc, str(scenario), partial, show_progress=not quiet, resume=resume)
            if plot:
                from ..outputs.plots import overview_png

                overview_png(partial, result.bus.first_day)
    except KeyboardInterrupt:
        console(stderr=True).print(f"interrupted: the days simulated so far are in {partial}/ "
                                   f"(continue with --resume)")
        return 130
    except Exception as exc:  # a failed run leaves no output; only an interrupted one keeps its days
        if resume and isinstance(exc, ScenarioError):
            raise  # the interrupted run's days stay, for another try
        shutil.rmtree(partial, ignore_errors=True)
        if isinstance(exc, ScenarioError):
            raise
        raise RunFailed(str(scenario), exc) from exc
    summary = result.summary
    if out_dir.exists():
        shutil.rmtree(out_dir)
    partial.rename(out_dir)
    if not quiet:
        console().print(summary_table(summary, f"{sc.name}  ({scenario})"))
    written = "timeseries.parquet, events.parquet, summary.json" + (", overview.png" if plot else "")
    console().print(f"wrote {out_dir}/{written}")
    return 0


@app.command()
def check(
    scenarios: list[Path] = typer.Argument(..., help="Scenario YAML files."),
    min_soc: float = typer.Option(0.0, "--min-soc", min=0.0, max=1.0,
                                  help="A run passes only if its SOC stays above this throughout."),
    days: Optional[float] = typer.Option(None, "--days", help=DAYS_HELP),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
    junit: Optional[Path] = typer.Option(None, "--junit", help="Also write a JUnit XML file (a test case per "
                                                               "scenario) for CI test reports."),
) -> int:
    """Run each scenario; exit 0 if every one stays energy-positive, 1 if any does not."""
    loaded = [(p, load_scenario(p, set_, days=days)) for p in scenarios]  # all validated before any runs
    table = Table(title="raccoonsim check", header_style="bold")
    for col in ("scenario", "policy", "days", "min SOC", "min V", "brownouts", "Δ stored Wh", "result"):
        table.add_column(col, justify="right" if col not in ("scenario", "policy", "result") else "left")
    failed = 0
    results = []
    for path, sc in loaded:
        s = _run_one(sc, str(path), None, show_progress=sys.stderr.isatty()).summary
        ok = bool(s["energy_positive"] and s["min_soc"] > min_soc)
        failed += not ok
        table.add_row(str(path), s["policy"], f"{s['sim_days']:.1f}", f"{s['min_soc']:.3f}",
                      f"{s['min_voltage_v']:.2f}", str(s["brownouts"]), f"{s['delta_stored_wh']:+.2f}",
                      "pass" if ok else "FAIL")
        results.append({"scenario": str(path), "passed": ok, **{k: s[k] for k in CHECK_KEYS}})
    verdict = (f"{len(loaded) - failed} of {len(loaded)} scenarios energy-positive "
               f"(SOC above {min_soc:g} and no brownout throughout)")
    if junit is not None:
        from .machine import write_junit

        write_junit(junit, "raccoonsim check", [
            {"name": r["scenario"], "time_s": r["wall_s"],
             "failure": None if r["passed"] else _check_failure(r, min_soc)} for r in results])
    if as_json:
        from .machine import print_json

        print_json({"command": "check", "passed": not failed, "min_soc": min_soc, "scenarios": results})
        return 1 if failed else 0
    console().print(table)
    console().print(verdict)
    if junit is not None:
        console().print(f"wrote {junit}", markup=False)
    return 1 if failed else 0


def _check_failure(r: dict[str, Any], min_soc: float) -> str:
    why = []
    if r["min_soc"] <= min_soc:
        why.append(f"min SOC {r['min_soc']:.3f} <= {min_soc:g}")
    if r["brownouts"]:
        why.append(f"{r['brownouts']} brownouts")
    if r["motor_undervoltage_stops"]:
        why.append(f"{r['motor_undervoltage_stops']} motor undervoltage stops")
    if not why:
        why.append(f"not energy-positive (min voltage {r['min_voltage_v']:.2f} V)")
    return "; ".join(why)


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
            console(stderr=True).print(f"error: {exc.one_line()}", markup=False)
            bad += 1
            continue
        console().print(f"ok: {path} ({sc.name})", markup=False)
    return 2 if bad else 0


@app.command()
def compare(
    scenario: Path = typer.Argument(..., help="Scenario YAML file."),
    policies: str = typer.Option("paper_sts,stationary,periodic_sweep,shade_map,oracle", "--policies",
                                 help="Comma-separated policy kinds to run on the same scenario."),
    days: Optional[float] = typer.Option(None, "--days", help=DAYS_HELP),
    out: Optional[Path] = typer.Option(None, "--out", "-o",
                                       help="Output directory (default: out/<scenario file stem>-compare; "
                                            "with --set or --days, out/<stem>-<hash of them>-compare)."),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> int:
    """Run several policies on the same scenario; write comparison.parquet and comparison.png."""
    from ..batch import compare as cmp
    from ..outputs.writer import provenance
    from ..control.registry import POLICIES

    kinds = [k.strip() for k in policies.split(",") if k.strip()]
    unknown = [k for k in kinds if k not in POLICIES]
    if not kinds or unknown:
        what = f"unknown policy {unknown[0]!r}" if unknown else "no policy given"
        raise ScenarioError("--policies", None, f"{what}; choose from {', '.join(POLICIES)}")
    if len(set(kinds)) != len(kinds):
        raise ScenarioError("--policies", None, "a policy is named twice")
    sc = load_scenario(scenario, set_, days=days)
    out_dir = out if out is not None else defaults.compare_dir(scenario, set_, days)
    if out_dir.exists() and not out_dir.is_dir():
        raise ScenarioError(str(out_dir), None, "--out exists and is not a directory")
    err = console(stderr=True)
    df = cmp.compare(sc, kinds, source=str(scenario),
                     on_done=lambda k, s: err.print(f"{k}: {s['sim_days']:.1f} days in {s['wall_s']:.1f} s"))
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = provenance(sc.to_dict(), str(scenario))
    meta["policies"] = kinds
    cmp.write_parquet(df, out_dir / "comparison.parquet", meta)
    cmp.comparison_png(df, out_dir / "comparison.png", f"{sc.name}: {sc.simulation.duration_days:g} days")
    if as_json:
        from .machine import print_json

        print_json({"command": "compare", "scenario": str(scenario), "name": sc.name,
                    "days": sc.simulation.duration_days, "out": str(out_dir),
                    "net": "harvested + curtailed - motor - logic", "policies": df.to_dict(orient="records")})
        return 0
    # two-line headers, columns a space apart: the table fits 80 columns (a CI log) without cutting anything short
    t = Table(title=f"{sc.name}  ({scenario}, {sc.simulation.duration_days:g} days)", header_style="bold",
              box=box.SIMPLE_HEAD, padding=(0, 0))
    heads = ["policy", "harvested\nWh", "motor\nWh", "net\nWh", "of\noracle", "distance\nm", "min\nSOC",
             "energy-\npositive", "curtailed\nWh"]
    for h in heads:
        t.add_column(h, justify="left" if h == "policy" else "right", no_wrap=True)
    for r in df.itertuples():
        frac = "-" if np.isnan(r.oracle_fraction) else f"{r.oracle_fraction:.1%}"
        t.add_row(r.policy, f"{r.harvested_wh:.2f}", f"{r.motor_wh:.3f}", f"{r.net_wh:.2f}", frac,
                  f"{r.distance_m:.0f}", f"{r.min_soc:.3f}", "yes" if r.energy_positive else "NO",
                  f"{r.curtailed_wh:.2f}")
    console().print(t)
    if sc.mission.stations:
        tm = Table(title="mission", header_style="bold")
        for h in ("policy", "tasks due", "done", "completion", "longest gap h"):
            tm.add_column(h, justify="left" if h == "policy" else "right")
        for r in df.itertuples():
            tm.add_row(r.policy, str(r.tasks_due), str(r.tasks_done), f"{r.task_completion:.1%}",
                       f"{r.max_gap_s / 3600:.1f}")
        console().print(tm)
    console().print("net = harvested + curtailed - motor - logic (see docs/outputs.md, Energy names)")
    console().print(f"wrote {out_dir}/comparison.parquet, comparison.png")
    return 0
