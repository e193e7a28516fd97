"""Sweeps on Dask against the same runs in one process: prints figures, asserts nothing.

16 runs of the default 28-day scenario (``scenarios/crystal-cove-28d.yaml``; the sweep varies
``battery.capacity_ah`` from 1 to 4 Ah, which leaves a run's cost and its canopy alone), timed

- **serial**: each run's task (:func:`raccoonsim.cluster.run_task`: scenario in, summary out,
  exactly what a worker runs) one after another in this process;
- **cluster**: :func:`raccoonsim.run_sweep` of the same plan into a fresh directory on a
  LocalCluster of ``--workers`` processes (started once, its start-up timed apart; a first,
  untimed sweep warms the workers' imports), rows and ``summary.parquet`` written;

alternating, so both see the same machine load; medians of ``--reps``. Caches (shading
tables, P&O characteristics) are warm: one untimed run fills a private cache directory first.
It prints the speed-up and what Dask adds per run:

- *overhead per run*: ``(cluster wall x workers - sum of the runs' worker-side wall time) / runs``,
  the worker time spent outside the runs (scheduling, transfer, writing rows, the idle tail);
- *in-run slow-down*: the median worker-side run time over the median serial run time (two
  runs sharing the machine's memory and caches; not Dask's doing);
- the runs' CPU time (serial and on the workers) beside their wall time: on a machine shared
  with other jobs the wall time grows while the CPU time does not, which tells a busy machine
  from an overhead;
- the round trip of an empty task.

With ``--cold`` it also runs the sweep on fresh clusters with an empty cache, without and with
``warm_cache`` (one run per distinct canopy first), alternating, to see whether warming pays.

    python benchmarks/bench_sweep.py                 # 3 repetitions (about 3 minutes on 2 cores)
    python benchmarks/bench_sweep.py --reps 5 --cold # and the cold-cache comparison (about 12 minutes)
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "crystal-cove-28d.yaml"
N_RUNS = 16


def _spec() -> dict:
    return {"scenario": str(SCENARIO), "grid": {"battery.capacity_ah": {"start": 1.0, "stop": 4.0, "num": N_RUNS}}}


def _serial(plan) -> tuple[float, list[float], list[float]]:
    from raccoonsim.batch.cluster import run_task

    t0 = time.perf_counter()
    walls, cpus = [], []
    for r in plan.runs:
        res = run_task(r.scenario, str(plan.scenario_path), False)
        assert res["error"] is None, res["error"]
        walls.append(res["wall_s"])
        cpus.append(res["cpu_s"])
    return time.perf_counter() - t0, walls, cpus


def _cluster(plan, client, scratch: Path, **kw) -> tuple[float, list[float], list[float]]:
    import raccoonsim

    out = Path(tempfile.mkdtemp(dir=scratch))
    t0 = time.perf_counter()
    res = raccoonsim.run_sweep(plan, out, client=client, **kw)
    wall = time.perf_counter() - t0
    df = res.summary
    assert res.computed == N_RUNS and df["error"].isna().all()
    return wall, df["wall_s"].tolist(), df["cpu_s"].tolist()


def _noop() -> None:
    return None


def _round_trip_s(client, n: int = 50) -> float:
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        client.submit(_noop, pure=False).result()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def _cold(plan, workers: int, scratch: Path, reps: int) -> None:
    from raccoonsim.batch.cluster import dask_client

    print("\ncold cache: a fresh cluster and an empty cache for each sweep, without and with warm_cache, alternating:")
    walls: dict[bool, list[float]] = {False: [], True: []}
    for rep in range(reps):
        for warm in (False, True):
            os.environ["RACCOONSIM_CACHE_DIR"] = tempfile.mkdtemp(dir=scratch, prefix="cache-")
            with dask_client(workers=workers) as client:
                wall, runs, _ = _cluster(plan, client, scratch, warm_cache=warm)
            walls[warm].append(wall)
            print(f"  rep {rep + 1}: warm_cache={warm!s:5}  sweep {wall:6.2f} s   slowest run {max(runs):.2f} s, "
                  f"median run {statistics.median(runs):.2f} s", flush=True)
    for warm in (False, True):
        print(f"  warm_cache={warm!s:5}  median sweep {statistics.median(walls[warm]):6.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cold", action="store_true", help="also compare warm_cache on an empty cache")
    args = ap.parse_args()

    scratch = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    os.environ["RACCOONSIM_CACHE_DIR"] = str(scratch / "cache")  # private, and seen by the workers
    import raccoonsim
    from raccoonsim.batch.cluster import dask_client, n_workers
    from raccoonsim.config.sweepfile import plan_sweep

    plan = plan_sweep(_spec())
    print(f"raccoonsim {raccoonsim.__version__}, Python {platform.python_version()}, {platform.machine()}, "
          f"{os.cpu_count()} cores; load average at start {os.getloadavg()[0]:.2f}")
    print(f"{len(plan.runs)} runs of {SCENARIO.name} ({plan.runs[0].scenario['simulation']['duration_days']:g} days "
          f"each), {args.workers} workers, {args.reps} repetitions")
    raccoonsim.run(raccoonsim.load_scenario(SCENARIO))  # fill the caches, untimed

    t0 = time.perf_counter()
    with dask_client(workers=args.workers) as client:
        startup = time.perf_counter() - t0
        k = n_workers(client)
        _cluster(plan, client, scratch)  # the workers' imports and in-process caches, untimed
        serial, cluster, serial_runs, cluster_runs, overheads = [], [], [], [], []
        serial_cpu, cluster_cpu = [], []
        for rep in range(args.reps):
            s, s_runs, s_cpu = _serial(plan)
            c, c_runs, c_cpu = _cluster(plan, client, scratch)
            serial.append(s)
            cluster.append(c)
            serial_runs += s_runs
            cluster_runs += c_runs
            serial_cpu += s_cpu
            cluster_cpu += c_cpu
            overheads.append((c * k - sum(c_runs)) / len(c_runs))
            print(f"  rep {rep + 1}: serial {s:6.2f} s   cluster {c:6.2f} s   speed-up {s / c:.2f}x", flush=True)
        rtt = _round_trip_s(client)
    ms, mc = statistics.median(serial), statistics.median(cluster)
    print(f"\nserial   {ms:7.2f} s  ({ms / N_RUNS:.2f} s a run; median run {statistics.median(serial_runs):.2f} s)")
    print(f"cluster  {mc:7.2f} s  ({k} workers; median run on a worker {statistics.median(cluster_runs):.2f} s)")
    print(f"speed-up {ms / mc:7.2f}x  (ideal {k}x)")
    print(f"overhead per run: {statistics.median(overheads):.3f} s of worker time outside the runs "
          f"(median over repetitions)")
    print(f"in-run slow-down: {statistics.median(cluster_runs) / statistics.median(serial_runs):.2f}x "
          f"(a run's own time on a busy worker vs alone in this process)")
    print(f"CPU per run: {statistics.median(serial_cpu):.2f} s serial, {statistics.median(cluster_cpu):.2f} s on a "
          f"worker (wall/CPU {statistics.median(serial_runs) / statistics.median(serial_cpu):.2f} serial, "
          f"{statistics.median(cluster_runs) / statistics.median(cluster_cpu):.2f} on the workers: above 1, the run "
          f"waited for a core)")
    print(f"empty task round trip: {rtt * 1e3:.1f} ms; cluster start-up: {startup:.2f} s")
    if args.cold:
        _cold(plan, args.workers, scratch, args.reps)
    print(f"load average at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":  # the workers are spawned processes: they must not rerun this
    sys.exit(main())
