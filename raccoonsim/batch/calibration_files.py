"""What ``raccoonsim calibrate`` writes: ``calibrated.yaml``, ``calibration.json``, ``calibration.png``.

The three files are written into a temporary folder beside ``DIR`` and moved into place only when
all three are written, so a failed calibration leaves nothing half-written. ``DIR`` may already
exist only if it holds nothing but these files (an earlier calibration's).
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from .._version import __version__
from ..config.loading import (PATH_KEYS, PVLIB_DATA_PREFIX, apply_override, parse_override, read_yaml, resolve_path,
                              scenario_from_dict)
from ..errors import ScenarioError
from ..outputs.plots import pyplot
from .calibration import PRIOR_READINGS, Calibration

#: The files a calibration writes into its directory.
FILES = ("calibrated.yaml", "calibration.json", "calibration.png")


def check_out(out_dir: Path) -> None:
    """``DIR`` can take a calibration: absent, or a directory of nothing but :data:`FILES`."""
    if out_dir.is_symlink() or (out_dir.exists() and not out_dir.is_dir()):
        raise ScenarioError(str(out_dir), None, "--out exists and is not a directory")
    if str(out_dir) in ("", ".") or out_dir.name in ("", ".", ".."):
        raise ScenarioError(str(out_dir) or "''", None, "--out must name a directory of its own")
    if out_dir.is_dir():
        foreign = sorted(p.name for p in out_dir.iterdir() if p.name not in FILES)
        if foreign:
            raise ScenarioError(str(out_dir), None, f"--out holds files that no calibration wrote there "
                                                    f"(e.g. {foreign[0]!r}); nothing was changed: move them or "
                                                    f"choose another directory")


def _significant(v: Any, digits: int = 6) -> Any:
    """``v`` (a number, or a list or mapping of numbers) to ``digits`` significant digits."""
    if isinstance(v, dict):
        return {k: _significant(x, digits) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_significant(x, digits) for x in v]
    return float(f"{v:.{digits}g}")


def calibrated_data(scenario_path: Path, overrides: Sequence[str], cal: Calibration) -> dict[str, Any]:
    """The scenario file's sections with ``--set``'s changes and the fitted values (file paths made
    absolute, so the file runs from wherever it is written), validated."""
    def absolute(key: str, base: Path) -> None:  # ``pvlib:NAME`` stays: it names a file wherever pvlib is
        section, _, name = key.partition(".")
        node = data.get(section)
        if not (isinstance(node, dict) and str(node.get(name, "")).strip().startswith(PVLIB_DATA_PREFIX)):
            resolve_path(data, key, base)

    data = copy.deepcopy(read_yaml(scenario_path))
    for key in PATH_KEYS:
        absolute(key, scenario_path.resolve().parent)
    for item in overrides:
        key, value = parse_override(item)
        apply_override(data, key, value)
        if key in PATH_KEYS:
            absolute(key, Path.cwd())
    for key, value in cal.overrides.items():
        apply_override(data, key, _significant(value))
    scenario_from_dict(data, source="calibrated.yaml")  # a valid scenario, or a bug here
    return data


def _header(cal: Calibration, scenario_path: Path) -> str:
    lines = [(f"# {scenario_path.name} calibrated by raccoonsim calibrate {__version__} from the log "
              f"{Path(cal.log.source).name} ({len(cal.log)} readings, {int(cal.daytime.sum())} in daylight):")]
    for p in cal.parameters:
        sd = f" +- {p.uncertainty:.3g}" if p.uncertainty is not None else ""
        lines.append(f"#   {p.key}: {p.start:.6g} -> {p.fitted:.6g}{sd}{' (at its bound)' if p.at_bound else ''}")
    if cal.correction is not None:
        c = cal.correction
        lines.append(f"#   canopy.transmittance_correction: {c.factors.size} segments of {c.segment_m:g} m, factors "
                     f"{c.factors.min():.3g} to {c.factors.max():.3g}")
    if cal.cloudiness is not None and cal.cloudiness.status != "not asked":
        lines.append(f"#   cloudiness {cal.cloudiness.status}: {cal.cloudiness.reason}")
    lines.append(f"#   RMSE {cal.rmse_w * 1000:.1f} mW ({cal.relative_rmse:.1%} of the mean daytime reading), "
                 f"{cal.start_rmse_w * 1000:.1f} mW before; see calibration.json")
    return "\n".join(lines) + "\n"


def report(cal: Calibration, scenario_path: str, log_path: str) -> dict[str, Any]:
    """``calibration.json``'s content."""
    def number(v: float | None) -> float | None:
        return None if v is None or not np.isfinite(v) else float(v)

    return {
        "raccoonsim_version": __version__,
        "scenario": str(scenario_path),
        "log": str(log_path),
        "power_column": cal.log.power_column,
        "readings": len(cal.log),
        "daytime_readings": int(cal.daytime.sum()),
        "parameters": [{"key": p.key, "start": p.start, "fitted": p.fitted, "uncertainty": number(p.uncertainty),
                        "lower": p.lower, "upper": p.upper, "at_bound": p.at_bound} for p in cal.parameters],
        "fit": {"rmse_w": cal.rmse_w, "relative_rmse": number(cal.relative_rmse), "start_rmse_w": cal.start_rmse_w,
                "mean_logged_w": cal.mean_logged_w, "energy_error": number(cal.energy_error()),
                "evaluations": cal.evaluations, "message": cal.message},
        "transmittance_correction": None if cal.correction is None else {
            "key": "canopy.transmittance_correction", "segment_m": cal.correction.segment_m,
            "prior_readings": PRIOR_READINGS,
            "segments": [{"from_m": i * cal.correction.segment_m, "start": float(cal.correction.start[i]),
                          "fitted": float(f), "uncertainty": number(float(cal.correction.uncertainty[i])),
                          "daytime_readings": int(cal.correction.readings[i])}
                         for i, f in enumerate(cal.correction.factors)]},
        "cloudiness": None if cal.cloudiness is None else {
            "key": "weather.daily_clear_sky_index", "status": cal.cloudiness.status,
            "reason": cal.cloudiness.reason, "days": cal.cloudiness.days},
        "uncertainty_note": "one standard deviation, from the Newey-West (HAC) sandwich covariance at the optimum "
                            "(see docs/calibration.md for how far to trust it)",
    }


def draw(cal: Calibration, path: Path) -> None:
    """``calibration.png``: logged and simulated power over time, and simulated against logged."""
    plt = pyplot()
    log = cal.log
    fig, axes = plt.subplots(2, 1, figsize=(11, 8), constrained_layout=True,
                             gridspec_kw={"height_ratios": [1.3, 1]})
    ax = axes[0]
    t = log.time.tz_localize(None)
    ax.plot(t, log.power_w, ".", ms=2.5, color="k", label=f"logged ({log.power_column})")
    ax.plot(t, cal.start_power_w, "-", lw=0.7, color="tab:gray", alpha=0.8,
            label=f"simulated, start (RMSE {cal.start_rmse_w * 1000:.0f} mW)")
    ax.plot(t, cal.fitted_power_w, "-", lw=0.9, color="tab:orange",
            label=f"simulated, calibrated (RMSE {cal.rmse_w * 1000:.0f} mW)")
    ax.set_ylabel("panel power [W]")
    ax.set_xlabel(f"local time ({log.time.tz})")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("; ".join(f"{p.key.split('.')[-1]} {p.start:.3g} -> {p.fitted:.3g}" for p in cal.parameters),
                 fontsize=9)
    ax = axes[1]
    day = cal.daytime
    ax.plot(log.power_w[day], cal.start_power_w[day], ".", ms=2, color="tab:gray", alpha=0.6, label="start")
    ax.plot(log.power_w[day], cal.fitted_power_w[day], ".", ms=2, color="tab:orange", label="calibrated")
    top = float(max(log.power_w[day].max(), cal.fitted_power_w[day].max(), 1e-3)) * 1.05
    ax.plot([0, top], [0, top], "k--", lw=0.8, label="1:1")
    ax.set_xlabel("logged [W]")
    ax.set_ylabel("simulated [W]")
    ax.set_aspect("equal")
    ax.set_xlim(0, top)
    ax.set_ylim(0, top)
    ax.legend(loc="upper left", fontsize=8)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write(cal: Calibration, scenario_path: Path, overrides: Sequence[str], log_path: Path, out_dir: Path) -> Path:
    """Write the three files into ``out_dir`` (all or none; :func:`check_out` first)."""
    check_out(out_dir)
    data = calibrated_data(scenario_path, overrides, cal)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.partial-", dir=out_dir.parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        tmp.chmod(0o777 & ~umask)  # as mkdir would make it (mkdtemp's is private to its owner)
        (tmp / "calibrated.yaml").write_text(_header(cal, scenario_path)
                                             + yaml.safe_dump(data, sort_keys=False, allow_unicode=True),
                                             encoding="utf-8")
        (tmp / "calibration.json").write_text(json.dumps(report(cal, str(scenario_path), str(log_path)),
                                                         indent=2, allow_nan=False) + "\n", encoding="utf-8")
        draw(cal, tmp / "calibration.png")
        if out_dir.is_dir():
            for name in FILES:
                (out_dir / name).unlink(missing_ok=True)
            out_dir.rmdir()
        tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir
