"""The report's figures (matplotlib): SOC and voltage, energy per period, the position over the
field, the STS searches' convergence; each a pure function of DataFrames, returning a figure."""

from __future__ import annotations

import base64
import io

import numpy as np
import pandas as pd

from .report_tables import local_times



def _pyplot():
    from .plots import pyplot

    return pyplot()


def soc_voltage_figure(ts: pd.DataFrame):
    plt = _pyplot()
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
    plt = _pyplot()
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
    plt = _pyplot()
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
    plt = _pyplot()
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
    plt = _pyplot()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


# ---------------------------------------------------------------- HTML

#: The steps of :func:`render_html`, in order, as ``progress`` is told them (then write_report's "writing").
