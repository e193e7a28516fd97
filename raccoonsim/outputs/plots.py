"""Figures a user would rather look at than read, saved as PNG with matplotlib.

``overview_png`` draws, for one run:
  1. the first day's power field ``pv_mpp_w[time, position]`` as a heatmap (log colour
     scale: shade is tens of mW, sun flecks watts) with the robot's track over it;
  2. the state of charge over the whole run, brownouts shaded;
  3. energy per day: harvested against consumed (logic and motor).
It reads the run's own Parquet output, so it works on any finished run directory.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..environment.field import DayField
from ..errors import ScenarioError


def pyplot():
    """``matplotlib.pyplot``, on the Agg backend unless one is already chosen.

    Agg (files only, no display) is set only when pyplot is not imported yet and ``MPLBACKEND``
    is unset: in Jupyter (whose kernel sets ``MPLBACKEND``) or after the user's own
    ``import matplotlib.pyplot``, switching would close the user's open figures and stop the
    notebook from showing any more of them. The figures drawn here are always closed after
    saving, so they never show up in a notebook themselves."""
    import os
    import sys

    import matplotlib

    if "matplotlib.pyplot" not in sys.modules and not os.environ.get("MPLBACKEND"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_field_track(fig, ax, field_day: DayField, ts: pd.DataFrame) -> np.ndarray:
    """The day's power field as a log-scaled heatmap with the robot's track over it, on ``ax``;
    returns the local hours of the day's steps (for the caller's axis limits)."""
    from matplotlib.colors import LogNorm

    hours = (field_day.times - field_day.times[0].normalize()).total_seconds().to_numpy() / 3600.0
    pv = np.maximum(field_day.pv_mpp_w, 1e-3)
    mesh = ax.pcolormesh(hours, field_day.positions_m, pv.T, shading="auto", cmap="magma",
                         norm=LogNorm(vmin=1e-3, vmax=max(float(pv.max()), 2e-3)))
    fig.colorbar(mesh, ax=ax, label="available MPP power [W]")
    rows = ts.iloc[: field_day.n_steps]
    ax.plot(hours[: len(rows)], rows["position_m"].to_numpy(), color="cyan", lw=1.2, label="robot")
    return hours


def _date_axis(ax, time: pd.Series):
    """``time`` (zone-aware) as matplotlib takes it, for ``ax``'s x axis: the same numbers, ticks and labels.

    matplotlib converts zone-aware stamps one by one (``astimezone(UTC)`` for each: ~30 s for a
    year's 525,600 rows); given as UTC ``datetime64[us]`` (what it converts them to) they are
    converted at once, to the same floats. The axis' unit is the stamps' zone, as matplotlib sets
    it from zone-aware data, so the ticks and labels are drawn in local time as before."""
    if len(time) == 0 or time.dt.tz is None:
        return time
    ax.xaxis.update_units(time.iloc[0])  # the unit matplotlib takes from zone-aware data: its tzinfo
    return time.dt.tz_convert("UTC").dt.tz_localize(None).to_numpy().astype("datetime64[us]")


def overview_png(out_dir: Path, field_day: DayField | None, path: Path | None = None) -> Path:
    plt = pyplot()

    out_dir = Path(out_dir)
    path = path or out_dir / "overview.png"
    ts = pd.read_parquet(out_dir / "timeseries.parquet")
    tz = ts["time"].dt.tz
    step_h = float(ts["t_s"].diff().median()) / 3600.0 if len(ts) > 1 else 1.0
    fig, axes = plt.subplots(3, 1, figsize=(10, 10), constrained_layout=True)

    ax = axes[0]
    if field_day is not None and field_day.n_steps > 0:
        draw_field_track(fig, ax, field_day, ts)
        ax.set_xlim(4, 21)
        ax.legend(loc="upper right")
    ax.set_xlabel(f"local time on day 1 [h] ({tz})")
    ax.set_ylabel("position on the wire [m]")
    ax.set_title("power field under the canopy, and where the robot was")

    ax = axes[1]
    times = _date_axis(ax, ts["time"])
    ax.plot(times, ts["soc"], color="tab:green", lw=1)
    dead = ~ts["alive"].to_numpy()
    if dead.any():
        ax.fill_between(times, 0, 1, where=dead, color="tab:red", alpha=0.25, step="post", label="brownout")
        ax.legend(loc="upper right")
    ax.set_ylim(0, 1.02)
    ax.set_ylabel("state of charge")
    ax.set_title("battery")

    ax = axes[2]
    day = ts["time"].dt.tz_convert(tz).dt.normalize()
    daily = ts.assign(day=day).groupby("day")[["harvested_power_w", "load_power_w", "motor_power_w"]].sum() * step_h
    x = np.arange(len(daily))
    ax.bar(x - 0.2, daily["harvested_power_w"], width=0.4, label="harvested", color="tab:orange")
    ax.bar(x + 0.2, daily["load_power_w"], width=0.4, label="logic", color="tab:blue")
    ax.bar(x + 0.2, daily["motor_power_w"], width=0.4, bottom=daily["load_power_w"], label="motor", color="tab:purple")
    ax.set_xticks(x[:: max(1, len(x) // 14)])
    ax.set_xticklabels([d.strftime("%m-%d") for d in daily.index[:: max(1, len(x) // 14)]])
    ax.set_ylabel("energy per day [Wh]")
    ax.set_title("energy per day (consumed at the rails)")
    ax.legend(loc="upper right")

    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def field_png(field_day: DayField, path: Path, title: str, start_m: float | None = None) -> Path:
    """One day's power field as a time x position heatmap, with power over the day below.

    The lower panel compares the best spot on the wire at each moment, the wire's mean, and
    the installation point ``start_m``: the gap between the first and the others is what a
    robot that moves can win.
    """
    plt = pyplot()
    from matplotlib.colors import LogNorm

    hours = (field_day.times - field_day.times[0].normalize()).total_seconds().to_numpy() / 3600.0
    hours = hours + field_day.step_s / 7200.0  # plot each step at its centre
    pv = np.maximum(field_day.pv_mpp_w, 1e-3)
    up = np.flatnonzero(field_day.sun_elevation_deg > 0)
    lo, hi = (hours[up[0]] - 0.5, hours[up[-1]] + 0.5) if up.size else (0.0, 24.0)
    step_h = field_day.step_s / 3600.0
    fig, axes = plt.subplots(2, 1, figsize=(10, 8), constrained_layout=True, sharex=True,
                             gridspec_kw={"height_ratios": [3, 2]})
    ax = axes[0]
    mesh = ax.pcolormesh(hours, field_day.positions_m, pv.T, shading="nearest", cmap="magma",
                         norm=LogNorm(vmin=1e-3, vmax=max(float(pv.max()), 2e-3)))
    fig.colorbar(mesh, ax=axes, label="available MPP power [W]", shrink=0.9)
    if start_m is not None:
        ax.axhline(start_m, color="cyan", lw=1, ls="--", label=f"installed at {start_m:g} m")
        ax.legend(loc="upper right")
    ax.set_ylabel("position on the wire [m]")
    ax.set_title(title)
    ax = axes[1]
    raw = field_day.pv_mpp_w
    best, mean = raw.max(axis=1), raw.mean(axis=1)
    ax.plot(hours, best, color="tab:orange", label=f"best spot at each moment ({best.sum() * step_h:.2f} Wh)")
    ax.plot(hours, mean, color="tab:blue", label=f"wire mean ({mean.sum() * step_h:.2f} Wh)")
    if start_m is not None:
        j = int(np.argmin(np.abs(field_day.positions_m - start_m)))
        ax.plot(hours, raw[:, j], color="tab:gray", label=f"at {start_m:g} m ({raw[:, j].sum() * step_h:.2f} Wh)")
    ax.set_xlim(lo, hi)
    ax.set_xlabel(f"local time [h] ({field_day.times.tz}), {field_day.times[0]:%Y-%m-%d}")
    ax.set_ylabel("power [W]")
    ax.legend(loc="upper left")
    save_figure(fig, path)
    return Path(path)


def moves_from_events(events: pd.DataFrame) -> list[tuple[float, float, float]]:
    """(start time t_s, from position, to position) of each move, read off the decision rows.

    Each decision row records where the robot was; a change of position between two rows is
    a move that began at the earlier row's time.
    """
    try:
        pos = events["position_m"].to_numpy(dtype=float)
        t = events["t_s"].to_numpy(dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise ScenarioError("events", None, f"not a run's events table (column {exc} missing or not numeric)") from None
    out = []
    for i in range(len(pos) - 1):
        if np.isfinite(pos[i]) and np.isfinite(pos[i + 1]) and abs(pos[i + 1] - pos[i]) > 1e-9:
            out.append((float(t[i]), float(pos[i]), float(pos[i + 1])))
    return out


def control_png(trace, setpoint_m_s: float, path: Path, title: str) -> Path:
    """The speed loop over one move: H-bridge duty cycle, speed against the set point, rail power.

    Like the paper's control-signal figure (duty cycle in % as the robot travels); ``trace``
    is a :class:`raccoonsim.hardware.speed_loop.MoveTrace`.
    """
    plt = pyplot()

    t = trace.t_s
    fig, axes = plt.subplots(3, 2, figsize=(12, 8), constrained_layout=True, sharex="col",
                             gridspec_kw={"width_ratios": [3, 2]})
    start = t <= min(2.0, float(t[-1]))
    for col, sel in ((0, slice(None)), (1, start)):
        axes[0, col].plot(t[sel], trace.duty[sel] * 100.0, color="tab:orange", lw=1)
        axes[1, col].plot(t[sel], trace.speed_m_s[sel] * 60.0, color="tab:blue", lw=1, label="speed")
        axes[1, col].axhline(setpoint_m_s * 60.0, color="k", ls="--", lw=0.8, label="set point")
        axes[2, col].plot(t[sel], trace.power_w[sel], color="tab:purple", lw=1)
        axes[0, col].set_ylim(0, 100)
    axes[0, 0].set_ylabel("duty cycle [%]")
    axes[1, 0].set_ylabel("speed [m/min]")
    axes[2, 0].set_ylabel("power at the motor rail [W]")
    axes[1, 0].legend(loc="lower right")
    axes[0, 0].set_title(title, loc="left")
    axes[0, 1].set_title("the first seconds: the PID's start-up")
    axes[2, 0].set_xlabel(f"time since the move began [s]  (energy {trace.total_energy_j:.1f} J, "
                          f"{trace.duration_s:.1f} s)")
    axes[2, 1].set_xlabel("time [s]")
    from .rundir import claim_if_run_dir

    claim_if_run_dir(Path(path))  # written into a run directory: the run's, replaced with it
    save_figure(fig, path)
    return Path(path)


def save_figure(fig, path: Path, dpi: int = 110) -> None:
    """Save ``fig`` to ``path`` and close it; a path that cannot be written is a :class:`ScenarioError`."""
    import matplotlib.pyplot as plt

    try:
        if Path(path).is_dir():  # matplotlib would write DIR/.png
            raise ScenarioError(str(path), None, "is a directory: --out names the PNG file")
        fig.savefig(path, dpi=dpi)
    except OSError as exc:  # a directory, no permission, no such folder
        raise ScenarioError(str(path), None, f"cannot write the figure: {exc.strerror or exc}") from None
    except ValueError as exc:  # an extension matplotlib has no format for
        raise ScenarioError(str(path), None, f"cannot write the figure: {' '.join(str(exc).split())}") from None
    finally:
        plt.close(fig)


def survival_png(days: np.ndarray, alive_fraction: np.ndarray, min_soc: np.ndarray, stats: dict, path: Path,
                 title: str) -> Path:
    """The survival study's figure: the fraction of replicates with no brownout yet against the
    day, and the distribution of the replicates' minimum SOC.

    Parameters
    ----------
    days, alive_fraction : numpy.ndarray
        The day (0 .. the run's length) and the fraction of replicates alive at its end.
    min_soc : numpy.ndarray
        Each replicate's minimum SOC.
    stats : dict
        ``survival.json``'s estimates (P(survived) and its interval, the target).
    path : Path
        The PNG written.
    title : str
        The figure's title.
    """
    plt = pyplot()
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 3.8))
    ax0.step(days, alive_fraction, where="post", color="tab:green")
    ax0.axhline(stats["target"], color="0.5", ls="--", lw=1, label=f"target {stats['target']:g}")
    p, lo, hi = stats["p_survived"], stats["p_survived_ci_low"], stats["p_survived_ci_high"]
    if p is not None:
        ax0.errorbar([days[-1]], [p], yerr=[[p - lo], [hi - p]], fmt="o", color="k", capsize=3,
                     label=f"P(survived) {p:.2f} [{lo:.2f}, {hi:.2f}]")
    ax0.set_ylim(-0.02, 1.02)
    ax0.set_xlabel("day of the deployment")
    ax0.set_ylabel("fraction of replicates without a brownout")
    ax0.legend(loc="lower left", fontsize=8)
    ax0.grid(alpha=0.3)
    if min_soc.size:
        ax1.hist(min_soc, bins=np.linspace(0.0, 1.0, 21), color="tab:blue", alpha=0.8)
    ax1.set_xlabel("minimum state of charge of a replicate")
    ax1.set_ylabel("replicates")
    ax1.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
    return path


def sizing_curve_png(curve: pd.DataFrame, probes: pd.DataFrame, key: str, other: str, target: float, path: Path,
                     title: str) -> Path:
    """The iso-reliability sizing curve: the smallest ``key`` meeting ``target`` against ``other``,
    over every probe coloured by its estimated P (filled: its lower bound met the target).

    Parameters
    ----------
    curve : pandas.DataFrame
        ``other``, ``key`` (NaN where the range had no answer).
    probes : pandas.DataFrame
        ``other``, ``value`` (of ``key``), ``p``, ``passed``, ``fresh``.
    key, other : str
        The sized key (vertical axis) and the other (horizontal).
    target : float
        The reliability asked for.
    path : Path
        The PNG written.
    title : str
        The figure's title.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    pr = probes[~probes["fresh"].astype(bool)] if len(probes) else probes
    if len(pr):
        passed = pr["passed"].astype(bool).to_numpy()
        sc = ax.scatter(pr[other][passed], pr["value"][passed], c=pr["p"][passed], cmap="viridis", vmin=0, vmax=1,
                        s=28, edgecolors="k", linewidths=0.4, label="probe: lower bound >= target")
        ax.scatter(pr[other][~passed], pr["value"][~passed], c=pr["p"][~passed], cmap="viridis", vmin=0, vmax=1,
                   s=28, marker="x", label="probe: below target")
        fig.colorbar(sc, ax=ax, label="estimated P(survived)")
    ok = curve.dropna(subset=[key])
    ax.plot(ok[other], ok[key], "-o", color="tab:red", lw=2, ms=4, label=f"smallest {key} for P >= {target:g}")
    ax.set_xlabel(other)
    ax.set_ylabel(key)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
    return path
