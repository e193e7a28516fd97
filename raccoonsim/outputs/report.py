"""A finished run as one self-contained HTML page: ``raccoonsim report RUN_DIR``.

The page holds, with every figure a PNG embedded as a base64 data URI (matplotlib, Agg):
  1. the state of charge and the battery voltage over the run;
  2. energy harvested and consumed (logic + motor, at the rails) per local day, figure and table;
  3. the robot's position over the power field of the run's first day — the engine's own
     field, re-created from the scenario in ``summary.json``'s provenance (the same stand,
     clouds and seed as the run) — or, when that cannot be done (an input file gone), the
     position over the whole run coloured by the panel power where the robot was;
  4. each STS search's convergence: G_best and the distance travelled against iteration;
  5. the summary table, with units read off the keys' suffixes.

Rendering functions are pure (DataFrames and dicts in, figures and HTML out);
:func:`write_report` reads a run directory and writes the page.
"""

from __future__ import annotations

import base64
import html
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import ScenarioError

RUN_INPUTS = ("summary.json", "timeseries.parquet", "events.parquet")

# decisions that end one step of a search (sts.py): each is one iteration
SEARCH_STEPS = frozenset({"new_best", "reverse", "keep", "bounce"})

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
    """Energy per local day [Wh]: harvested, logic, motor, consumed (= logic + motor), net.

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
        ``consumed_wh``, ``net_wh``.
    """
    dt_h = step_durations_s(ts, step_s) / 3600.0
    day = ts["time"].dt.strftime("%Y-%m-%d")
    e = pd.DataFrame({"day": day.to_numpy(),
                      "harvested_wh": ts["harvested_power_w"].to_numpy(dtype=float) * dt_h,
                      "logic_wh": ts["load_power_w"].to_numpy(dtype=float) * dt_h,
                      "motor_wh": ts["motor_power_w"].to_numpy(dtype=float) * dt_h})
    daily = e.groupby("day", sort=True)[["harvested_wh", "logic_wh", "motor_wh"]].sum()
    daily["consumed_wh"] = daily["logic_wh"] + daily["motor_wh"]
    daily["net_wh"] = daily["harvested_wh"] - daily["consumed_wh"]
    return daily


def search_traces(events: pd.DataFrame) -> list[pd.DataFrame]:
    """Per STS search: ``iteration``, ``t_s``, ``g_best_w``, ``distance_m`` (travelled since its start).

    A search runs from a ``search_start`` row through its steps (``new_best``, ``reverse``,
    ``keep``, ``bounce``) to ``converged``, or to whatever else cut it short (a brownout, a
    move stopped by undervoltage). Iteration 0 is the first reading, at the start.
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
        out.append(pd.DataFrame({"iteration": np.arange(len(rows)), "t_s": t[rows], "g_best_w": g[rows],
                                 "distance_m": np.cumsum(np.where(np.isfinite(step), step, 0.0))}))
        i = j
    return out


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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def soc_voltage_figure(ts: pd.DataFrame):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True, constrained_layout=True)
    a1.plot(ts["time"], ts["soc"], color="tab:green", lw=1)
    a1.set_ylim(0, 1.02)
    a1.set_ylabel("state of charge")
    dead = ~ts["alive"].to_numpy(dtype=bool)
    for ax in (a1, a2):
        if dead.any():
            ax.fill_between(ts["time"], 0, 1, where=dead, color="tab:red", alpha=0.25, step="post",
                            transform=ax.get_xaxis_transform(), label="brownout")
    a2.plot(ts["time"], ts["battery_voltage_v"], color="tab:blue", lw=1)
    a2.set_ylabel("battery voltage [V]")
    a2.set_xlabel(f"local time ({ts['time'].dt.tz})")
    if dead.any():
        a1.legend(loc="upper right")
    return fig


def daily_energy_figure(daily: pd.DataFrame):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 4), constrained_layout=True)
    x = np.arange(len(daily))
    ax.bar(x - 0.2, daily["harvested_wh"], width=0.4, label="harvested", color="tab:orange")
    ax.bar(x + 0.2, daily["logic_wh"], width=0.4, label="logic", color="tab:blue")
    ax.bar(x + 0.2, daily["motor_wh"], width=0.4, bottom=daily["logic_wh"], label="motor", color="tab:purple")
    every = max(1, len(x) // 14)
    ax.set_xticks(x[::every])
    ax.set_xticklabels([d[5:] for d in daily.index[::every]])
    ax.set_ylabel("energy per day [Wh]")
    ax.set_xlabel("local day")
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
        points = ax.scatter(ts["time"], ts["position_m"], c=pv, s=3, cmap="magma",
                            norm=LogNorm(vmin=1e-3, vmax=max(float(pv.max()), 2e-3)))
        fig.colorbar(points, ax=ax, label="panel power where the robot was [W]")
        ax.set_xlabel(f"local time ({ts['time'].dt.tz})")
    ax.set_ylabel("position on the wire [m]")
    return fig


def convergence_figure(traces: list[pd.DataFrame]):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    cmap = plt.get_cmap("viridis")
    for k, tr in enumerate(traces):
        c = cmap(k / max(1, len(traces) - 1))
        a1.plot(tr["iteration"], tr["g_best_w"], marker=".", color=c, lw=1)
        a2.plot(tr["iteration"], tr["distance_m"], marker=".", color=c, lw=1)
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
                field_note: FieldNote | None = None, step_s: float | None = None) -> str:
    """The report page for one run (its time series, events, summary and, if any, its first day's field)."""
    esc = html.escape
    daily = daily_energy_wh(ts, step_s)
    traces = search_traces(events)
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

    def section(sid: str, title: str, fig, caption: str) -> None:
        parts.append(f"<section id=\"{sid}\"><h2>{esc(title)}</h2><figure><img alt=\"{esc(title)}\" "
                     f"src=\"{figure_data_uri(fig)}\"><figcaption>{caption}</figcaption></figure>")

    section("soc-voltage", "State of charge and battery voltage", soc_voltage_figure(ts),
            "State of charge at the end of each step; the lowest terminal voltage in each step. "
            "Brownouts shaded red.")
    parts.append("</section>")
    section("daily-energy", "Energy per day", daily_energy_figure(daily),
            "Harvested (what the MPPT drew from the panel) against consumed at the rails (logic load + "
            "motor), each power integrated over its step and summed per local day.")
    parts.append("<table id=\"daily-energy-table\"><tr><th>day</th><th>harvested [Wh]</th><th>logic [Wh]</th>"
                 "<th>motor [Wh]</th><th>consumed [Wh]</th><th>net [Wh]</th></tr>")
    for day, r in daily.iterrows():
        parts.append(f"<tr><td>{day}</td>" + "".join(
            f"<td class=\"num\">{r[c]:.4f}</td>" for c in ("harvested_wh", "logic_wh", "motor_wh", "consumed_wh",
                                                          "net_wh")) + "</tr>")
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


def write_report(run_dir: Path, out: Path | None = None, field: bool = True) -> Path:
    """Read ``run_dir``'s outputs and write its report.

    Parameters
    ----------
    run_dir : path
        A finished run's directory (``summary.json``, ``timeseries.parquet``, ``events.parquet``).
    out : path, optional
        The HTML file (default ``run_dir/report.html``).
    field : bool
        Re-create the first day's power field for the position figure.

    Returns
    -------
    pathlib.Path
        The page written.

    Raises
    ------
    ScenarioError
        A missing directory or output file (named), or an unreadable one.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ScenarioError(str(run_dir), None, "no such run directory")
    for name in RUN_INPUTS:
        if not (run_dir / name).is_file():
            raise ScenarioError(str(run_dir / name), None, "missing: not a finished run directory "
                                                           "(raccoonsim run writes it)")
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
    field_day, note = recreate_first_day_field(summary) if field else (None, FieldNote(False, "not requested"))
    try:
        page = render_html(ts, events, summary, field_day, note, step_s=step_s)
    except (KeyError, TypeError, ValueError) as exc:  # readable files that are not a run's outputs
        raise ScenarioError(str(run_dir), None, f"not a run's outputs: {type(exc).__name__}: "
                                                f"{' '.join(str(exc).split())[:120]}") from None
    path = Path(out) if out is not None else run_dir / "report.html"
    if path.is_dir():
        raise ScenarioError(str(path), None, "is a directory: --out names the HTML file")
    try:
        path.write_text(page, encoding="utf-8")
    except OSError as exc:  # no permission, no such folder
        raise ScenarioError(str(path), None, f"cannot write the report: {exc.strerror or exc}") from None
    return path
