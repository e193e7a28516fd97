"""The commands that draw: ``plot field``, ``plot control`` and ``report``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..config.loading import load_scenario, short_repr
from ..errors import ScenarioError
from . import defaults
from .app import SET_HELP, app, console

plot_app = typer.Typer(no_args_is_help=True, help="Figures of a scenario's environment (PNG).")
app.add_typer(plot_app, name="plot")


@plot_app.command("field")
def plot_field(
    scenario: Path = typer.Argument(..., help="Scenario YAML file."),
    day: Optional[str] = typer.Option(None, "--day", help="Local date YYYY-MM-DD (default: the run's first day)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="PNG file (default: out/<scenario file stem>-field/field-<date>.png)."),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
) -> int:
    """Draw one day's power field (available panel power over time and wire position)."""
    import numpy as np
    import pandas as pd

    from ..config.loading import scenario_from_dict
    from ..environment.field import field_of_day
    from ..outputs.plots import field_png

    sc = load_scenario(scenario, set_)
    tz = sc.site.timezone
    first = sc.start_timestamp().normalize()
    if day is None:
        date = first
    else:
        from ..schema.site import iso_date_time

        text = day.strip()
        if len(text) != 10:  # a date, not a date-time
            raise ScenarioError("--day", None, f"expected a date YYYY-MM-DD, got {short_repr(day)}")
        try:
            date = pd.Timestamp(iso_date_time(text)).tz_localize(tz, ambiguous=True)
        except ValueError as exc:  # not ISO, no such day, a year out of range, a midnight the clocks skip
            raise ScenarioError("--day", None, f"expected a date YYYY-MM-DD, got {short_repr(day)}: "
                                               f"{' '.join(str(exc).split())}") from None
    index = int(round((date - first).total_seconds() / 86400.0))
    n_days = int(np.ceil(sc.simulation.duration_days))
    if not 0 <= index < n_days or sc.start_timestamp() != first:
        # a date outside the run (or a run that starts mid-day): that day on its own
        data = sc.to_dict()
        data["simulation"].update(start=f"{date:%Y-%m-%d}", duration_days=1)
        sc = scenario_from_dict(data, source=str(scenario))
        from ..config.loading import check_input_files

        check_input_files(sc, str(scenario))
        index = 0
    fd = field_of_day(sc, index)  # the run's own seeds: the same stand and clouds as a run
    path = out if out is not None else defaults.field_png(scenario, f"{date:%Y-%m-%d}", set_)
    path.parent.mkdir(parents=True, exist_ok=True)
    field_png(fd, path, f"{sc.name}: power field on {date:%Y-%m-%d} ({sc.weather.model} sky, "
                        f"canopy {sc.canopy.source})", start_m=sc.robot.start_m)
    console().print(f"wrote {path}")
    return 0


@plot_app.command("control")
def plot_control(
    run_dir: Path = typer.Argument(..., help="A run's output directory (from raccoonsim run)."),
    move: int = typer.Option(1, "--move", "-m", min=1, help="Which move of the run, counted from 1."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="PNG file (default: RUN_DIR/control-move-N.png)."),
) -> int:
    """Draw the speed loop over one move of a run: duty cycle, speed and rail power over time."""
    import pandas as pd

    from ..hardware import motor as mot
    from ..hardware import speed_loop
    from ..config.loading import scenario_from_dict
    from ..outputs.writer import read_metadata
    from ..outputs.plots import control_png, moves_from_events
    from ..hardware.wire import WireGeometry

    ev_path = run_dir / "events.parquet"
    if not ev_path.is_file():
        raise ScenarioError(str(run_dir), None, "not a run directory (no events.parquet)")
    try:
        scenario = read_metadata(ev_path)["scenario"]
        events = pd.read_parquet(ev_path)
    except (OSError, ValueError, KeyError, TypeError) as exc:  # pyarrow's ArrowInvalid is a ValueError
        why = "no raccoonsim metadata" if isinstance(exc, KeyError) else " ".join(str(exc).split())[:160]
        raise ScenarioError(str(ev_path), None, f"not a readable run's events file: {why}") from None
    sc = scenario_from_dict(scenario, source=str(ev_path))
    try:
        moves = moves_from_events(events)
    except ScenarioError as exc:
        raise ScenarioError(str(ev_path), None, exc.message) from None
    if move > len(moves):
        raise ScenarioError("--move", None, f"the run made {len(moves)} moves; there is no move {move}")
    t0, x0, x1 = moves[move - 1]
    geom = WireGeometry.from_wire(sc.wire)
    p = mot.MotorParams.from_scenario(sc.robot, rail_v=sc.converters.boost_output_v)
    d = 1.0 if x1 > x0 else -1.0
    trace = speed_loop.simulate_move(abs(x1 - x0), lambda s: float(geom.slope_at(x0 + d * s)), d, p)
    when = sc.start_timestamp() + pd.Timedelta(seconds=t0)
    path = out if out is not None else run_dir / f"control-move-{move}.png"
    control_png(trace, sc.robot.speed_m_s, path,
                f"move {move} of {len(moves)}: {x0:.2f} m -> {x1:.2f} m at {when:%Y-%m-%d %H:%M} ({sc.name})")
    console().print(f"wrote {path}")
    return 0


@app.command()
def report(
    run_dir: Path = typer.Argument(..., help="A run's output directory (from raccoonsim run)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="HTML file (default: RUN_DIR/report.html)."),
) -> int:
    """Write a self-contained HTML report of a finished run: SOC and voltage, energy per day, position
    over the power field, the STS searches' convergence, the summary."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from ..outputs.report import write_report

    with Progress(TextColumn("[bold]report[/] {task.description}"), BarColumn(), TimeElapsedColumn(),
                  console=console(stderr=True), transient=True) as bar:
        task = bar.add_task("", total=None)
        path = write_report(run_dir, out, progress=lambda done, total, what: bar.update(
            task, completed=done, total=total, description=what))
    console().print(f"wrote {path}", markup=False)
    return 0
