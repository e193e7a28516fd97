"""A finished run as one self-contained HTML page: ``raccoonsim report RUN_DIR``.

The page holds, with every figure a PNG embedded as a base64 data URI (matplotlib, Agg):
  1. the state of charge and the battery voltage over the run;
  0. the run's key inputs (site, dates, panel, pack, policy, weather, canopy) beside its verdict;
  2. energy harvested and consumed (logic + motor, at the rails) per local day, figure and table —
     per week or per month for a long run (:func:`energy_period`: by day up to
     :data:`DAILY_MAX_DAYS` days, by week up to :data:`WEEKLY_MAX_DAYS`, by calendar month beyond);
  3. the robot's position over the power field of the run's first day — the engine's own
     field, re-created from the scenario in ``summary.json``'s provenance (the same stand,
     clouds and seed as the run) — or, when that cannot be done (an input file gone), the
     position over the whole run coloured by the panel power where the robot was;
  4. each STS search's convergence: G_best and the distance travelled against iteration;
  5. the summary table, with units read off the keys' suffixes.

Rendering functions are pure (DataFrames and dicts in, figures and HTML out);
:func:`write_report` reads a run directory and writes the page, telling ``progress`` (the CLI: a
bar on stderr) each step it is at. Time axes are drawn from local wall-clock ``datetime64``
values (:func:`local_times`), never from the tz-aware column itself: matplotlib converts a
tz-aware pandas column element by element, which on a year at one-minute steps took most of
the two minutes the page used to take.
"""

from __future__ import annotations

import base64
import html
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from ..errors import ScenarioError

RUN_INPUTS = ("summary.json", "timeseries.parquet", "events.parquet")

# decisions that end one step of a search (sts.py): each is one iteration
SEARCH_STEPS = frozenset({"new_best", "reverse", "keep", "bounce"})

#: The energy table and figure are per local day up to this many days of run ...
DAILY_MAX_DAYS = 62
#: ... per week (7-day blocks from the run's first day) up to this many, per calendar month beyond.
WEEKLY_MAX_DAYS = 371

UNITS = {"_wh": "Wh", "_w": "W", "_v": "V", "_ah": "Ah", "_m": "m", "_s": "s", "_c": "°C", "_rel": "(relative)"}


# ---------------------------------------------------------------- data


def step_durations_s(ts: pd.DataFrame, step_s: float | None = None) -> np.ndarray:
    """Each row's step length: the gap to the next row, the grid step for the last one."""
    t = ts["t_s"].to_numpy(dtype=float)
    if len(t) == 0:
        return np.zeros(0)
    if step_s is None:
        step_s = float(np.median(np.diff(t))) if len(t) > 1 else 60.0
    return np.diff(t, append=t[-1] + step_s)


def daily_energy_wh(ts: pd.DataFrame, step_s: float | None = None) -> pd.DataFrame:
    """Energy per local day [Wh]: harvested, logic, motor, consumed (= logic + motor), surplus.

    ``surplus_wh`` = harvested - consumed, before the sensor, charger, converter and battery
    losses: not the change in stored energy, and not ``compare``'s ``net_wh`` (which adds the
    curtailed harvest back; docs/outputs.md, "Energy names").

    Each row's powers are means over its step, so a row contributes E = P dt / 3600; a row is
    counted in the local day its step starts in.

    Parameters
    ----------
    ts : pandas.DataFrame
        A run's ``timeseries.parquet`` (``time``, ``t_s``, ``harvested_power_w``,
        ``load_power_w``, ``motor_power_w``).
    step_s : float, optional
        The grid step [s] (the last row's length; default: the median gap).

    Returns
    -------
    pandas.DataFrame
        Indexed by the local day ``YYYY-MM-DD``: ``harvested_wh``, ``logic_wh``, ``motor_wh``,
        ``consumed_wh``, ``surplus_wh``.
    """
    dt_h = step_durations_s(ts, step_s) / 3600.0
    local_day = pd.DatetimeIndex(local_times(ts["time"])).floor("D")  # wall-clock date: no DST to trip on
    labels, codes = np.unique(local_day.to_numpy(), return_inverse=True)  # format each day once
    day = pd.DatetimeIndex(labels).strftime("%Y-%m-%d").to_numpy()[codes.reshape(-1)]
    e = pd.DataFrame({"day": day,
                      "harvested_wh": ts["harvested_power_w"].to_numpy(dtype=float) * dt_h,
                      "logic_wh": ts["load_power_w"].to_numpy(dtype=float) * dt_h,
                      "motor_wh": ts["motor_power_w"].to_numpy(dtype=float) * dt_h})
    daily = e.groupby("day", sort=True)[["harvested_wh", "logic_wh", "motor_wh"]].sum()
    daily["consumed_wh"] = daily["logic_wh"] + daily["motor_wh"]
    daily["surplus_wh"] = daily["harvested_wh"] - daily["consumed_wh"]
    return daily


def energy_period(n_days: float) -> str:
    """``"day"``, ``"week"`` or ``"month"``: the period the energy table of an ``n_days`` run is summed over.

    Up to :data:`DAILY_MAX_DAYS` (two months) a bar and a row per local day; up to
    :data:`WEEKLY_MAX_DAYS` (a year and a week) per week, in 7-day blocks from the run's first
    local day (the last one may be shorter); beyond, per calendar month. A table of at most
    about 60 rows, a figure of at most about 60 bars, whatever the run's length.
    """
    if n_days <= DAILY_MAX_DAYS:
        return "day"
    return "week" if n_days <= WEEKLY_MAX_DAYS else "month"


def period_energy_wh(daily: pd.DataFrame, period: str) -> pd.DataFrame:
    """:func:`daily_energy_wh` summed per ``period`` (``"day"``: unchanged, with ``days`` = 1).

    Returns
    -------
    pandas.DataFrame
        Indexed by the period's label (the day ``YYYY-MM-DD``; the week's first and last days
        ``YYYY-MM-DD – YYYY-MM-DD``; the month ``YYYY-MM``): ``days`` (local days in it),
        ``harvested_wh``, ``logic_wh``, ``motor_wh``, ``consumed_wh``, ``surplus_wh`` (totals).
    """
    cols = ["harvested_wh", "logic_wh", "motor_wh", "consumed_wh", "surplus_wh"]
    if period == "day" or daily.empty:
        out = daily[cols].copy()
        out.insert(0, "days", 1)
        return out
    days = pd.to_datetime(pd.Series(daily.index, index=daily.index))
    if period == "week":
        key = ((days - days.iloc[0]).dt.days // 7).to_numpy()
    elif period == "month":
        key = days.dt.strftime("%Y-%m").to_numpy()
    else:
        raise ValueError(f"period must be day, week or month, not {period!r}")
    g = daily[cols].groupby(key, sort=True)
    out = g.sum()
    out.insert(0, "days", g.size())
    first, last = (pd.Series(daily.index).groupby(key, sort=True).agg(f) for f in ("first", "last"))
    out.index = (list(out.index) if period == "month"
                 else [f"{a} – {b}" if a != b else a for a, b in zip(first, last)])
    return out


def local_times(times: pd.Series | pd.DatetimeIndex) -> np.ndarray:
    """Tz-aware times as naive local wall-clock ``datetime64`` values (fast for matplotlib to draw)."""
    idx = pd.DatetimeIndex(times)
    return (idx.tz_localize(None) if idx.tz is not None else idx).to_numpy()


def key_inputs(summary: dict[str, Any]) -> list[tuple[str, str]]:
    """(input, value) of the run's key inputs, from the scenario in the provenance (none if absent)."""
    sc = (summary.get("provenance") or {}).get("scenario") or {}
    if not isinstance(sc, dict) or not sc:
        return []

    def get(section: str, key: str, default: Any = None) -> Any:
        sec = sc.get(section)
        return sec.get(key, default) if isinstance(sec, dict) else default

    rows = []
    lat, lon = get("site", "latitude_deg"), get("site", "longitude_deg")
    if lat is not None and lon is not None:
        rows.append(("site", f"{sc.get('name', '?')}: {_fmt(float(lat))}°, {_fmt(float(lon))}° "
                             f"({get('site', 'timezone', '?')})"))
    start, days = get("simulation", "start"), get("simulation", "duration_days")
    if days is not None:
        rows.append(("days", f"{_fmt(days)} from {start}" if start else _fmt(days)))
    if get("panel", "peak_power_w") is not None:
        rows.append(("panel", f"{_fmt(get('panel', 'peak_power_w'))} W peak ({get('panel', 'model', '?')})"))
    if get("battery", "capacity_ah") is not None:
        rows.append(("pack", f"{_fmt(get('battery', 'capacity_ah'))} Ah, initial SOC "
                             f"{_fmt(get('battery', 'initial_soc', '?'))}"))
    if get("policy", "kind") is not None:
        rows.append(("policy", str(get("policy", "kind"))))
    model = get("weather", "model")
    if model is not None:
        path = get("weather", "path")
        rows.append(("weather", f"{model} ({Path(str(path)).name})" if model == "file" and path else str(model)))
    canopy = get("canopy", "source")
    if canopy is not None:
        path = get("canopy", "path")
        rows.append(("canopy", f"{canopy} ({Path(str(path)).name})" if canopy == "file" and path else str(canopy)))
    if get("wire", "length_m") is not None:
        rows.append(("wire", f"{_fmt(get('wire', 'length_m'))} m"))
    rows.append(("step", f"{_fmt(get('simulation', 'step_s'))} s"))
    rows.append(("seed", str(sc.get("seed"))))
    return rows


def search_traces(events: pd.DataFrame, arrays: bool = False) -> list[pd.DataFrame]:
    """Per STS search: ``iteration``, ``t_s``, ``g_best_w``, ``distance_m`` (travelled since its start).

    A search runs from a ``search_start`` row through its steps (``new_best``, ``reverse``,
    ``keep``, ``bounce``) to ``converged``, or to whatever else cut it short (a brownout, a
    move stopped by undervoltage). Iteration 0 is the first reading, at the start.
    ``arrays``: each search as a dict of those columns' arrays (a year has thousands of searches,
    and a DataFrame each costs more than drawing them).
    """
    dec = events["decision"].to_numpy()
    pos = events["position_m"].to_numpy(dtype=float)
    g = events["g_best_w"].to_numpy(dtype=float)
    t = events["t_s"].to_numpy(dtype=float)
    out: list[pd.DataFrame] = []
    i, n = 0, len(dec)
    while i < n:
        if dec[i] != "search_start":
            i += 1
            continue
        rows = [i]
        j = i + 1
        while j < n and dec[j] in SEARCH_STEPS:
            rows.append(j)
            j += 1
        if j < n and dec[j] == "converged":
            rows.append(j)
        p = pos[rows]
        step = np.abs(np.diff(p, prepend=p[0]))
        out.append({"iteration": np.arange(len(rows)), "t_s": t[rows], "g_best_w": g[rows],
                    "distance_m": np.cumsum(np.where(np.isfinite(step), step, 0.0))})
        i = j
    return out if arrays else [pd.DataFrame(tr) for tr in out]


def unit_of(key: str) -> str:
    for suffix, unit in sorted(UNITS.items(), key=lambda kv: -len(kv[0])):
        if key.endswith(suffix):
            return unit
    return ""


def summary_rows(summary: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(key, value, unit) for every key of ``summary.json``; the provenance flattened, its scenario left out."""
    rows = []
    for k, v in summary.items():
        if k == "provenance":
            continue
        rows.append((k, _fmt(v), unit_of(k)))
    prov = summary.get("provenance") or {}
    for k in ("raccoonsim_version", "git_revision", "seed", "scenario_file"):
        if k in prov:
            rows.append((f"provenance.{k}", _fmt(prov[k]), ""))
    for name, f in (prov.get("input_files") or {}).items():
        rows.append((f"provenance.input_files.{name}", f"{f.get('path')} (sha256 {str(f.get('sha256'))[:12]}…)", ""))
    return rows


def _fmt(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}" if (v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e6)) else f"{v:.4f}".rstrip("0").rstrip(".")
    return str(v)


# ---------------------------------------------------------------- figures


def _plt():
    from .plots import pyplot

    return pyplot()


def soc_voltage_figure(ts: pd.DataFrame):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True, constrained_layout=True)
    t = local_times(ts["time"])
    a1.plot(t, ts["soc"].to_numpy(dtype=float), color="tab:green", lw=1)
    a1.set_ylim(0, 1.02)
    a1.set_ylabel("state of charge")
    dead = ~ts["alive"].to_numpy(dtype=bool)
    for ax in (a1, a2):
        if dead.any():
            ax.fill_between(t, 0, 1, where=dead, color="tab:red", alpha=0.25, step="post",
                            transform=ax.get_xaxis_transform(), label="brownout")
    a2.plot(t, ts["battery_voltage_v"].to_numpy(dtype=float), color="tab:blue", lw=1)
    a2.set_ylabel("battery voltage [V]")
    a2.set_xlabel(f"local time ({ts['time'].dt.tz})")
    if dead.any():
        a1.legend(loc="upper right")
    return fig


def daily_energy_figure(daily: pd.DataFrame, period: str = "day"):
    """Harvested against consumed per day; for ``period`` ``"week"`` or ``"month"``, ``daily`` is
    :func:`period_energy_wh`'s and each bar is the period's mean per day (a short last period
    drawn on the same scale as the others)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 4), constrained_layout=True)
    x = np.arange(len(daily))
    per = daily["days"].to_numpy(dtype=float) if "days" in daily else np.ones(len(daily))
    harvested, logic, motor = (daily[c].to_numpy(dtype=float) / per for c in ("harvested_wh", "logic_wh",
                                                                               "motor_wh"))
    ax.bar(x - 0.2, harvested, width=0.4, label="harvested", color="tab:orange")
    ax.bar(x + 0.2, logic, width=0.4, label="logic", color="tab:blue")
    ax.bar(x + 0.2, motor, width=0.4, bottom=logic, label="motor", color="tab:purple")
    every = max(1, len(x) // 14)
    ax.set_xticks(x[::every])
    labels = [str(d) for d in daily.index[::every]]
    ax.set_xticklabels([lab[5:10] if period != "month" else lab for lab in labels])
    if period == "day":
        ax.set_ylabel("energy per day [Wh]")
        ax.set_xlabel("local day")
    else:
        ax.set_ylabel(f"energy per day, {period}ly mean [Wh]")
        ax.set_xlabel(f"{period} (first local day)" if period == "week" else "month")
    ax.legend(loc="upper right")
    return fig


def position_field_figure(ts: pd.DataFrame, field_day=None):
    """Position over the first day's field (a :class:`raccoonsim.environment.field.DayField`), or, with no
    field, over the whole run coloured by ``pv_power_w``."""
    plt = _plt()
    from matplotlib.colors import LogNorm

    fig, ax = plt.subplots(figsize=(10, 4.5), constrained_layout=True)
    if field_day is not None and field_day.n_steps > 0:
        from .plots import draw_field_track

        hours = draw_field_track(fig, ax, field_day, ts)
        up = np.flatnonzero(field_day.sun_elevation_deg > 0)
        if up.size:
            ax.set_xlim(hours[up[0]] - 0.5, hours[up[-1]] + 0.5)
        ax.legend(loc="upper right")
        ax.set_xlabel(f"local time [h] on {field_day.times[0]:%Y-%m-%d} ({field_day.times.tz})")
    else:
        pv = np.maximum(ts["pv_power_w"].to_numpy(dtype=float), 1e-3)
        points = ax.scatter(local_times(ts["time"]), ts["position_m"].to_numpy(dtype=float), c=pv, s=3, cmap="magma",
                            norm=LogNorm(vmin=1e-3, vmax=max(float(pv.max()), 2e-3)))
        fig.colorbar(points, ax=ax, label="panel power where the robot was [W]")
        ax.set_xlabel(f"local time ({ts['time'].dt.tz})")
    ax.set_ylabel("position on the wire [m]")
    return fig


#: Above this many searches the convergence figure draws them faint, with their median over them.
MANY_SEARCHES = 60


def convergence_figure(traces: list[pd.DataFrame]):
    """G_best and distance against iteration, a line per search coloured by its number (drawn as
    one collection per panel: a year holds thousands of searches)."""
    plt = _plt()
    from matplotlib.collections import LineCollection

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    cmap = plt.get_cmap("viridis")
    colours = [cmap(k / max(1, len(traces) - 1)) for k in range(len(traces))]
    for ax, col in ((a1, "g_best_w"), (a2, "distance_m")):
        lines = [np.column_stack([np.asarray(tr["iteration"], dtype=float), np.asarray(tr[col], dtype=float)])
                 for tr in traces]
        if not lines:
            continue
        many = len(lines) > MANY_SEARCHES
        ax.add_collection(LineCollection(lines, colors=colours, linewidths=0.6 if many else 1,
                                         alpha=0.25 if many else 1.0))
        pts = np.concatenate(lines)
        ax.scatter(pts[:, 0], pts[:, 1], s=2 if many else 4, alpha=0.25 if many else 1.0,
                   c=np.repeat(np.arange(len(lines)), [len(p) for p in lines]),
                   cmap=cmap, vmin=0, vmax=max(1, len(lines) - 1), zorder=3)
        if many:  # the typical search over the faint crowd: the median at each iteration
            by = pd.Series(pts[:, 1]).groupby(pts[:, 0])
            med = by.median()[by.count() >= max(10, 0.05 * len(lines))]  # where enough searches are still going
            ax.plot(med.index, med.to_numpy(), color="k", lw=2, zorder=4,
                    label="median over the searches still going")
            ax.legend(loc="lower right")
        ax.autoscale_view()
    a1.set_ylabel("G_best [W]")
    a2.set_ylabel("distance travelled in the search [m]")
    for ax in (a1, a2):
        ax.set_xlabel("iteration")
    if traces:
        sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(1, max(2, len(traces))))
        fig.colorbar(sm, ax=a2, label="search number")
    else:
        a1.text(0.5, 0.5, "no searches in this run", ha="center", va="center", transform=a1.transAxes)
    return fig


def figure_data_uri(fig, dpi: int = 100) -> str:
    """The figure as a ``data:image/png;base64,...`` URI; the figure is closed."""
    plt = _plt()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


# ---------------------------------------------------------------- HTML

#: The steps of :func:`render_html`, in order, as ``progress`` is told them (then write_report's "writing").
RENDER_STEPS = ("tables", "soc-voltage", "daily-energy", "position-field", "sts-convergence")

CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #ccc;padding:2px 8px}
td.num{text-align:right;font-variant-numeric:tabular-nums}img{max-width:100%}
figcaption{color:#555;font-size:0.9em}"""


@dataclass(frozen=True)
class FieldNote:
    """Which position figure the page holds, and why."""

    recreated: bool
    reason: str = ""


def render_html(ts: pd.DataFrame, events: pd.DataFrame, summary: dict[str, Any], field_day=None,
                field_note: FieldNote | None = None, step_s: float | None = None,
                progress: Callable[[str], None] | None = None) -> str:
    """The report page for one run (its time series, events, summary and, if any, its first day's field).

    ``progress(step)`` is told each figure as it is drawn (:data:`RENDER_STEPS`, in order)."""
    esc = html.escape
    tell = progress if progress is not None else (lambda step: None)
    tell(RENDER_STEPS[0])
    daily = daily_energy_wh(ts, step_s)
    n_days = float(summary.get("sim_days") or len(daily))
    period = energy_period(n_days)
    energy = period_energy_wh(daily, period)
    traces = search_traces(events, arrays=True)
    name = str(summary.get("name", "run"))
    note = field_note or FieldNote(field_day is not None)
    if field_day is not None:
        field_caption = ("The robot's position (cyan) over the power field of the run's first day — the "
                         "engine's field re-created from the scenario in summary.json's provenance "
                         "(same stand, clouds and seed as the run).")
    else:
        field_caption = ("The power field could not be re-created"
                         + (f" ({esc(note.reason)})" if note.reason else "")
                         + ": the robot's position over the whole run, coloured by the panel power "
                           "where it was (pv_power_w).")
    parts = [(f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
              f"<title>raccoonsim report: {esc(name)}</title><style>{CSS}</style></head><body>"),
             f"<h1>raccoonsim report: {esc(name)}</h1>",
             f"<p>policy <b>{esc(str(summary.get('policy', '?')))}</b>, {_fmt(summary.get('sim_days'))} simulated days, "
             f"energy-positive: <b>{'yes' if summary.get('energy_positive') else 'NO'}</b>"
             + ("" if summary.get("complete", True) else " — <b>incomplete run</b>") + "</p>"]
    inputs = key_inputs(summary)
    if inputs:
        parts.append("<section id=\"inputs\"><h2>Inputs</h2><table id=\"inputs-table\">"
                     + "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in inputs)
                     + "</table></section>")

    def section(sid: str, title: str, fig, caption: str) -> None:
        tell(sid)
        parts.append(f"<section id=\"{sid}\"><h2>{esc(title)}</h2><figure><img alt=\"{esc(title)}\" "
                     f"src=\"{figure_data_uri(fig)}\"><figcaption>{caption}</figcaption></figure>")

    section("soc-voltage", "State of charge and battery voltage", soc_voltage_figure(ts),
            "State of charge at the end of each step; the lowest terminal voltage in each step. "
            "Brownouts shaded red.")
    parts.append("</section>")
    if period == "day":
        section("daily-energy", "Energy per day", daily_energy_figure(energy, period),
                "Harvested (what the MPPT drew from the panel) against consumed at the rails (logic load + "
                "motor), each power integrated over its step and summed per local day. Surplus = harvested - "
                "consumed, before the charger, converter, sensor and battery losses (so not the change in "
                "stored energy).")
        parts.append("<table id=\"daily-energy-table\"><tr><th>day</th><th>harvested [Wh]</th><th>logic [Wh]</th>"
                     "<th>motor [Wh]</th><th>consumed [Wh]</th><th>surplus [Wh]</th></tr>")
    else:
        rule = (f"per day up to {DAILY_MAX_DAYS} days of run, per week (7-day blocks from the first day) up to "
                f"{WEEKLY_MAX_DAYS}, per calendar month beyond")
        section("daily-energy", f"Energy per {period}", daily_energy_figure(energy, period),
                f"Harvested (what the MPPT drew from the panel) against consumed at the rails (logic load + "
                f"motor), each power integrated over its step, summed per local day, and shown per {period} "
                f"for this {_fmt(n_days)}-day run ({rule}): each bar the {period}'s mean per day, the table "
                f"its totals. Surplus = harvested - consumed, before the charger, converter, sensor and battery "
                f"losses (so not the change in stored energy).")
        parts.append(f"<table id=\"{period}ly-energy-table\"><tr><th>{period}</th><th>days</th>"
                     "<th>harvested [Wh]</th><th>logic [Wh]</th><th>motor [Wh]</th><th>consumed [Wh]</th>"
                     "<th>surplus [Wh]</th></tr>")
    for label, r in energy.iterrows():
        parts.append(f"<tr><td>{esc(str(label))}</td>" + ("" if period == "day" else f"<td class=\"num\">{int(r['days'])}</td>")
                     + "".join(f"<td class=\"num\">{r[c]:.4f}</td>" for c in ("harvested_wh", "logic_wh", "motor_wh",
                                                                              "consumed_wh", "surplus_wh")) + "</tr>")
    parts.append("</table></section>")
    section("position-field", "Position over the power field", position_field_figure(ts, field_day), field_caption)
    parts.append("</section>")
    section("sts-convergence", "STS searches' convergence", convergence_figure(traces),
            f"{len(traces)} searches: the best reading so far (G_best) and the distance travelled since the "
            "search began, against the search's iteration (one reading per iteration).")
    parts.append("</section>")
    parts.append("<section id=\"summary\"><h2>Summary</h2><table id=\"summary-table\">"
                 "<tr><th>key</th><th>value</th><th>unit</th></tr>")
    for k, v, u in summary_rows(summary):
        parts.append(f"<tr><td>{esc(k)}</td><td class=\"num\">{esc(v)}</td><td>{esc(u)}</td></tr>")
    parts.append("</table><p>Keys as in summary.json (docs/outputs.md).</p></section></body></html>\n")
    return "\n".join(parts)


# ---------------------------------------------------------------- I/O


def recreate_first_day_field(summary: dict[str, Any]):
    """The run's field on its first day, from the scenario in the provenance; (field, note).

    :func:`raccoonsim.environment.field.field_of_day` with the run's own seeds: the same stand,
    clouds and values as the run simulated. On an error (an input file gone, a scenario this
    version does not read) the field is None and the note says why.
    """
    try:
        from ..config.loading import check_input_files, scenario_from_dict
        from ..environment.field import field_of_day

        prov = summary.get("provenance") or {}
        source = str(prov.get("scenario_file") or "summary.json")
        scenario = scenario_from_dict(prov["scenario"], source=source)
        check_input_files(scenario, source)
        return field_of_day(scenario, 0), FieldNote(True)
    except (ScenarioError, OSError, KeyError, TypeError, ValueError) as exc:
        return None, FieldNote(False, " ".join(str(exc).split())[:200] or type(exc).__name__)


#: What :func:`write_report` tells ``progress``, in order: (step, what it is doing).
REPORT_STEPS = (("reading", "reading the run's outputs"), ("field", "re-creating the first day's field"),
                ("tables", "summing the energy, finding the searches"), ("soc-voltage", "drawing SOC and voltage"),
                ("daily-energy", "drawing the energy"), ("position-field", "drawing the position"),
                ("sts-convergence", "drawing the searches"), ("writing", "writing the page"))


def write_report(run_dir: Path, out: Path | None = None, field: bool = True,
                 progress: Callable[[int, int, str], None] | None = None) -> Path:
    """Read ``run_dir``'s outputs and write its report.

    Parameters
    ----------
    run_dir : path
        A finished run's directory (``summary.json``, ``timeseries.parquet``, ``events.parquet``).
    out : path, optional
        The HTML file (default ``run_dir/report.html``).
    field : bool
        Re-create the first day's power field for the position figure.
    progress : callable, optional
        ``progress(steps_done, steps_total, what)`` before each step (:data:`REPORT_STEPS`) and
        at the end (``steps_done == steps_total``).

    Returns
    -------
    pathlib.Path
        The page written.

    Raises
    ------
    ScenarioError
        A missing directory or output file (named), or an unreadable one.
    """
    names = [name for name, _ in REPORT_STEPS]
    what = dict(REPORT_STEPS)

    def tell(step: str) -> None:
        if progress is not None:
            progress(names.index(step), len(names), what[step])

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ScenarioError(str(run_dir), None, "no such run directory")
    for name in RUN_INPUTS:
        if not (run_dir / name).is_file():
            raise ScenarioError(str(run_dir / name), None, "missing: not a finished run directory "
                                                           "(raccoonsim run writes it)")
    tell("reading")
    try:
        summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
        ts = pd.read_parquet(run_dir / "timeseries.parquet")
        events = pd.read_parquet(run_dir / "events.parquet")
    except (OSError, ValueError) as exc:
        raise ScenarioError(str(run_dir), None, f"unreadable run output: {exc}") from None
    if not isinstance(summary, dict):
        raise ScenarioError(str(run_dir / "summary.json"), None, "not a run summary")
    step_s = None
    try:
        step_s = float(summary["provenance"]["scenario"]["simulation"]["step_s"])
    except (KeyError, TypeError, ValueError):
        pass
    tell("field")
    field_day, note = recreate_first_day_field(summary) if field else (None, FieldNote(False, "not requested"))
    try:
        page = render_html(ts, events, summary, field_day, note, step_s=step_s, progress=tell)
    except (KeyError, TypeError, ValueError) as exc:  # readable files that are not a run's outputs
        raise ScenarioError(str(run_dir), None, f"not a run's outputs: {type(exc).__name__}: "
                                                f"{' '.join(str(exc).split())[:120]}") from None
    tell("writing")
    path = Path(out) if out is not None else run_dir / "report.html"
    if path.is_dir():
        raise ScenarioError(str(path), None, "is a directory: --out names the HTML file")
    from .rundir import claim_if_run_dir

    try:
        claim_if_run_dir(path)  # written into a run directory: the run's, replaced with it
        path.write_text(page, encoding="utf-8")
    except OSError as exc:  # no permission, no such folder
        raise ScenarioError(str(path), None, f"cannot write the report: {exc.strerror or exc}") from None
    if progress is not None:
        progress(len(names), len(names), "done")
    return path
