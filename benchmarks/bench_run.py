"""Engine speed against bare pvlib: prints figures, asserts nothing (see benchmarks/README.md).

For the default scenario at 7, 28, 91 and 365 days, in one process, alternating:

- **run**: ``raccoonsim.run`` of the scenario (shading cache warm: a first, untimed run fills it);
- **baseline**: for the same site and timestamps, pvlib's ``get_solarposition`` (its default
  method), Ineichen clear sky with that solar position, and ``get_total_irradiance`` on the
  panel — the floor any simulator of this sky pays;

each as the median of ``--reps`` repetitions, their ratio, simulated days per second; the peak
RSS of a fresh process running each duration; and the end-to-end ``raccoonsim run`` wall time
(process start to exit) for 28 and 365 days with the shading cache cold and warm.

    python benchmarks/bench_run.py            # all of it (several minutes)
    python benchmarks/bench_run.py --quick    # 7 and 28 days, 3 repetitions
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "crystal-cove-28d.yaml"


def _baseline(sc) -> float:
    """Seconds for pvlib's sun, clear sky and plane of array at the run's step centres."""
    import pandas as pd
    import pvlib

    start = sc.start_timestamp()
    n = int(sc.simulation.duration_days * 86400 / sc.simulation.step_s)
    times = start + pd.to_timedelta((pd.RangeIndex(n) + 0.5) * sc.simulation.step_s, unit="s")
    t0 = time.perf_counter()
    loc = pvlib.location.Location(sc.site.latitude_deg, sc.site.longitude_deg, tz=sc.site.timezone,
                                  altitude=sc.site.altitude_m)
    sp = pvlib.solarposition.get_solarposition(times, loc.latitude, loc.longitude, loc.altitude)
    cs = loc.get_clearsky(times, model="ineichen", solar_position=sp, linke_turbidity=sc.weather.linke_turbidity)
    pvlib.irradiance.get_total_irradiance(sc.panel.tilt_deg, sc.panel.azimuth_deg, sp["apparent_zenith"],
                                          sp["azimuth"], cs["dni"], cs["ghi"], cs["dhi"])
    return time.perf_counter() - t0


def _run(sc) -> float:
    import raccoonsim

    t0 = time.perf_counter()
    raccoonsim.run(sc)
    return time.perf_counter() - t0


def _child_peak_rss_mb(days: float, cache_dir: str) -> float:
    # VmHWM is the peak of this process's own memory map. (ru_maxrss is not: on Linux it keeps
    # the parent's peak across fork and exec, so a child of a big benchmark process would
    # report the parent's size.)
    code = ("import raccoonsim; "
            f"sc = raccoonsim.load_scenario({str(SCENARIO)!r}, days={days}); raccoonsim.run(sc); "
            "print([l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM:')][0])")
    env = dict(os.environ, RACCOONSIM_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    return int(out.stdout.strip().splitlines()[-1]) / 1024.0  # kB


def _end_to_end_s(days: float, cache_dir: str) -> float:
    exe = Path(sys.executable).with_name("raccoonsim")
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, RACCOONSIM_CACHE_DIR=cache_dir)
        t0 = time.perf_counter()
        subprocess.run([str(exe), "run", str(SCENARIO), "--days", str(days), "--out", f"{tmp}/run", "-q",
                        "--no-plot"], check=True, env=env, capture_output=True)
        return time.perf_counter() - t0


def _run_cold(sc) -> float:
    """``_run`` with an empty shading cache (a fresh cache directory)."""
    old = os.environ.get("RACCOONSIM_CACHE_DIR")
    os.environ["RACCOONSIM_CACHE_DIR"] = tempfile.mkdtemp(prefix="raccoonsim-bench-cold-")
    try:
        return _run(sc)
    finally:
        os.environ["RACCOONSIM_CACHE_DIR"] = old


def _sun_error_deg(sc) -> tuple[float, float, float]:
    """Max angle between raccoonsim's interpolated sun and pvlib's SPA over the run's step
    centres, and the two computations' times [deg, s, s]."""
    import numpy as np
    import pandas as pd
    import pvlib

    from raccoonsim.environment.solar import solar_position

    s = sc.site
    n = int(sc.simulation.duration_days * 86400 / sc.simulation.step_s)
    times = sc.start_timestamp() + pd.to_timedelta((pd.RangeIndex(n) + 0.5) * sc.simulation.step_s, unit="s")
    t0 = time.perf_counter()
    ref = pvlib.solarposition.get_solarposition(times, s.latitude_deg, s.longitude_deg, s.altitude_m,
                                                temperature=sc.weather.air_temperature_c)
    t1 = time.perf_counter()
    got = solar_position(times, s.latitude_deg, s.longitude_deg, s.altitude_m, sc.weather.air_temperature_c)
    t2 = time.perf_counter()

    def unit(df):
        el, az = np.radians(df["apparent_elevation"].to_numpy()), np.radians(df["azimuth"].to_numpy())
        return np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])

    cos = np.clip((unit(ref) * unit(got)).sum(axis=0), -1.0, 1.0)
    return float(np.degrees(np.arccos(cos)).max()), t1 - t0, t2 - t1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args()
    days_list = [7, 28] if args.quick else [7, 28, 91, 365]
    reps = 3 if args.quick else args.reps

    import raccoonsim

    cache = tempfile.mkdtemp(prefix="raccoonsim-bench-cache-")
    os.environ["RACCOONSIM_CACHE_DIR"] = cache
    print(f"machine: {os.cpu_count()} cores, Python {platform.python_version()}, {platform.platform()}")
    print(f"raccoonsim {raccoonsim.__version__}, scenario {SCENARIO.name}, medians of {reps}\n")
    figures = {"machine": {"cores": os.cpu_count(), "python": platform.python_version()}, "runs": []}
    print(f"{'days':>5} {'run s':>8} {'pvlib s':>8} {'ratio':>6} {'cold s':>7} {'cold ratio':>10} "
          f"{'days/s':>7} {'peak RSS MB':>12}")
    for days in days_list:
        sc = raccoonsim.load_scenario(SCENARIO, days=days)
        _run(sc)  # warm the shading cache and the imports
        runs, bases, colds = [], [], []
        for i in range(reps):  # alternate, so both see the same machine load
            runs.append(_run(sc))
            bases.append(_baseline(sc))
            if i < 3:
                colds.append(_run_cold(sc))
        r, b, c = statistics.median(runs), statistics.median(bases), statistics.median(colds)
        rss = _child_peak_rss_mb(days, cache)
        figures["runs"].append({"days": days, "run_s": r, "baseline_s": b, "ratio": r / b, "cold_s": c,
                                "cold_ratio": c / b, "days_per_s": days / r, "peak_rss_mb": rss})
        print(f"{days:>5} {r:>8.2f} {b:>8.3f} {r / b:>6.2f} {c:>7.2f} {c / b:>10.2f} {days / r:>7.1f} {rss:>12.0f}")
    runs = {f["days"]: f for f in figures["runs"]}
    if 28 in runs and max(runs) > 28:
        top = max(runs)
        print(f"\ncost {top} d / 28 d: {runs[top]['run_s'] / runs[28]['run_s']:.1f} (days: {top / 28:.1f}); "
              f"peak RSS {top} d / 28 d: {runs[top]['peak_rss_mb'] / runs[28]['peak_rss_mb']:.2f}")
    err, t_spa, t_fast = _sun_error_deg(raccoonsim.load_scenario(SCENARIO, days=max(days_list)))
    figures["sun"] = {"max_error_deg": err, "spa_s": t_spa, "interpolated_s": t_fast}
    print(f"solar position over {max(days_list)} d: max error {err:.1e} deg against SPA "
          f"({t_fast:.2f} s against SPA's {t_spa:.2f} s)")
    print("\nend to end (`raccoonsim run --no-plot`, process start to exit):")
    for days in (28, 365) if not args.quick else (28,):
        cold_dir = tempfile.mkdtemp(prefix="raccoonsim-cold-")
        cold = _end_to_end_s(days, cold_dir)
        warm = statistics.median(_end_to_end_s(days, cold_dir) for _ in range(reps))
        figures.setdefault("end_to_end", []).append({"days": days, "cold_s": cold, "warm_s": warm})
        print(f"  {days:>4} days: cold cache {cold:.2f} s, warm {warm:.2f} s")
    # one-second steps
    sc1 = raccoonsim.load_scenario(SCENARIO, ["simulation.step_s=1"], days=2 if args.quick else 28)
    t1 = statistics.median(_run(sc1) for _ in range(1 if args.quick else 3))
    figures["step_1s"] = {"days": sc1.simulation.duration_days, "run_s": t1}
    print(f"\n{sc1.simulation.duration_days:g} days at simulation.step_s = 1: {t1:.1f} s")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
