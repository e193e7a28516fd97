"""The command that fits a scenario to a deployed robot's log: ``calibrate``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from . import defaults
from .app import SET_HELP, app, console


@app.command()
def calibrate(
    scenario: Path = typer.Argument(..., help="Scenario YAML file: its stand and sky, and the fit's start."),
    log: Path = typer.Argument(..., help="The robot's log, CSV or Parquet: time, position_m and panel_power_w "
                                         "(the INA219's reading) or pv_power_w (a run's timeseries.parquet)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output directory (default: "
                                                                 "out/<stem>-calibration/)."),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP + " Kept in calibrated.yaml."),
    fit: Optional[str] = typer.Option(None, "--fit", help="KEY,KEY: the parameters to fit (default: those of "
                                                          "the table in docs/calibration.md that apply); "
                                                          "canopy.transmittance_correction adds a factor per wire "
                                                          "segment, weather.daily_clear_sky_index the days' "
                                                          "cloudiness."),
) -> int:
    """Fit the canopy's and the sky's free parameters to a robot's log; write DIR/calibrated.yaml,
    DIR/calibration.json and DIR/calibration.png (see docs/calibration.md)."""
    from ..batch import calibration_files
    from ..batch.calibration import calibrate as api_calibrate

    out_dir = out if out is not None else defaults.calibrate_dir(scenario, set_)
    calibration_files.check_out(out_dir)  # before the fit: a refused directory costs nothing
    keys = [k.strip() for k in fit.split(",") if k.strip()] if fit else None
    cal = api_calibrate(scenario, log, set_, keys)
    calibration_files.write(cal, scenario, set_, log, out_dir)
    con = console()
    for p in cal.parameters:
        sd = f" +- {p.uncertainty:.2g}" if p.uncertainty is not None else ""
        bound = " (at its bound)" if p.at_bound else ""
        con.print(f"{p.key}: {p.start:.4g} -> {p.fitted:.4g}{sd}{bound}", markup=False)
    if cal.correction is not None:
        c = cal.correction
        darkest = int(c.factors.argmin())
        con.print(f"canopy.transmittance_correction: {c.factors.size} segments of {c.segment_m:g} m, factors "
                  f"{c.factors.min():.3g} ({darkest * c.segment_m:g}-{(darkest + 1) * c.segment_m:g} m) to "
                  f"{c.factors.max():.3g}", markup=False)
    if cal.cloudiness is not None and cal.cloudiness.status == "fitted":
        days = ", ".join(f"{d['date']} {d['clear_sky_index']:.2f}" for d in cal.cloudiness.days
                         if d["clear_sky_index"] is not None)
        con.print(f"weather.daily_clear_sky_index: {days}", markup=False)
    elif cal.cloudiness is not None and cal.cloudiness.status == "refused":
        con.print(f"cloudiness not fitted: {cal.cloudiness.reason}", markup=False)
    con.print(f"RMSE {cal.rmse_w * 1000:.1f} mW ({cal.relative_rmse:.1%} of the mean daytime reading; "
              f"{cal.start_rmse_w * 1000:.1f} mW before), daytime energy {cal.energy_error():+.2%}; "
              f"{int(cal.daytime.sum())} daytime readings, {cal.evaluations} evaluations", markup=False)
    con.print(f"wrote {out_dir}/ (calibrated.yaml, calibration.json, calibration.png)", markup=False)
    return 0
