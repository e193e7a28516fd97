"""The shading table's cold cost: issue 5's "the shading table for the default canopy (cold) <= 2 s".

The table (``canopy.ShadingTable``) is filled lazily: a run computes the bins of the sun
directions it visits (2 deg of azimuth x 1 deg of elevation, the four around each step's sun)
by ray-marching the canopy raster from every wire position. This script takes the sun
directions of the default scenario's steps for 28 and for 365 days and times filling a fresh,
uncached table with them (``lookup`` on every lit step, as the field does), median of
``--repeat`` runs, each from an empty table; it also prints the number of bins and the time
per bin. The canopy raster itself is built once, untimed (it is the scenario's, not the
table's).

    python benchmarks/bench_shading.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import raccoonsim  # noqa: E402
from raccoonsim.environment import canopy as canopy_mod  # noqa: E402
from raccoonsim.environment.field import power_field  # noqa: E402


def sun_directions(days: int) -> tuple[list[np.ndarray], list[np.ndarray], canopy_mod.ShadingTable]:
    """Per day, the lit steps' sun azimuths and elevations [deg], and the run's table."""
    sc = raccoonsim.load_scenario(ROOT / "scenarios" / "crystal-cove-28d.yaml", days=days)
    field = power_field(sc)
    az, el = [], []
    for d in range(field.n_days()):
        if d not in field._chunk:
            field._sky_chunk(d)
        sun = field._chunk.pop(d)[0]
        up = sun.elevation_deg > 0
        az.append(np.asarray(sun.azimuth_deg)[up])
        el.append(np.asarray(sun.elevation_deg)[up])
    return az, el, field.shading


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print("| days | lit steps | bins computed | cold table [s] (median) | per bin [ms] |")
    print("|---:|---:|---:|---:|---:|")
    for days in (28, 365):
        az, el, warm = sun_directions(days)
        times, bins = [], 0
        for _ in range(args.repeat):
            table = canopy_mod.ShadingTable(warm.raster, warm.points_xyz)  # no cache path: empty
            t = time.perf_counter()
            for a, e in zip(az, el):  # a day at a time, as the field looks it up
                table.lookup(a, e)
            times.append(time.perf_counter() - t)
            bins = table.bins_computed
        med = statistics.median(times)
        print(f"| {days} | {sum(a.size for a in az)} | {bins} | {med:.2f} | {1000 * med / max(bins, 1):.3f} |", flush=True)


if __name__ == "__main__":
    main()
