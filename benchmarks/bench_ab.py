"""The in-process run time of two checkouts, A/B: does a change make the engine slower?

    python benchmarks/bench_ab.py OTHER_CHECKOUT [--days 28 365] [--reps 5]

For each duration, alternately (A B A B ...), a fresh process per checkout imports that
checkout's ``raccoonsim``, runs the default scenario once untimed (imports, numba's cache, the
shading cache in a folder of the benchmark's), then times ``raccoonsim.run`` of it (the engine alone: without keeping the rows in memory where
the API offers ``tables=False``). Prints the
medians, and the median of the pairs' ratios this/other (so a machine whose speed drifts during
the benchmark still compares the two fairly). Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHILD = """
import inspect, sys, time, raccoonsim
sc = raccoonsim.load_scenario(sys.argv[1], days=float(sys.argv[2]))
kw = {"tables": False} if "tables" in inspect.signature(raccoonsim.run).parameters else {}
raccoonsim.run(sc, **kw)
t = time.perf_counter(); raccoonsim.run(sc, **kw); print(time.perf_counter() - t)
"""


def _time(checkout: Path, days: float, cache: str) -> float:
    env = dict(os.environ, PYTHONPATH=str(checkout), RACCOONSIM_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, "-c", CHILD, str(checkout / "scenarios" / "crystal-cove-28d.yaml"),
                          str(days)], env=env, capture_output=True, text=True, check=True, cwd=checkout)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", type=Path, help="the checkout to compare with (B)")
    ap.add_argument("--days", type=float, nargs="+", default=[28.0, 365.0])
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    print(f"A = {ROOT}, B = {args.other.resolve()}; {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    print(f"{'days':>5} {'A s':>8} {'B s':>8} {'A/B':>6} {'A/B min..max':>14}")
    for days in args.days:
        cache_a, cache_b = tempfile.mkdtemp(), tempfile.mkdtemp()
        a, b = [], []
        for _ in range(args.reps):
            a.append(_time(ROOT, days, cache_a))
            b.append(_time(args.other.resolve(), days, cache_b))
        ratios = [x / y for x, y in zip(a, b)]
        print(f"{days:>5g} {statistics.median(a):>8.3f} {statistics.median(b):>8.3f} "
              f"{statistics.median(ratios):>6.3f} {min(ratios):>6.3f}..{max(ratios):.3f}")
    print(f"load at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
