"""Dask for raccoonsim: the cluster a sweep or a sizing runs on, and the task a worker runs."""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import ScenarioError
from ..config.loading import scenario_from_dict


# ---- on a worker ---------------------------------------------------------------------------
def run_task(scenario: dict[str, Any], source: str | None, timeseries: bool) -> dict[str, Any]:
    """One run on a Dask worker: its summary (or its error), wall and CPU time and, if asked, its files' bytes."""
    import tempfile

    from ..sim.run import run

    t0, c0 = time.perf_counter(), time.thread_time()
    out: dict[str, Any] = {"summary": None, "error": None, "timeseries": None, "events": None,
                           "worker_pid": os.getpid()}
    try:
        sc = scenario_from_dict(scenario, source=source or "<sweep>")
        if timeseries:
            with tempfile.TemporaryDirectory(prefix="raccoonsim-run-") as tmp:
                res = run(sc, out_dir=Path(tmp), source=source)
                out["timeseries"] = (Path(tmp) / "timeseries.parquet").read_bytes()
                out["events"] = (Path(tmp) / "events.parquet").read_bytes()
        else:
            res = run(sc, source=source, tables=False)
        out["summary"] = res.summary
    except Exception as exc:  # noqa: BLE001 - the run failed: its row says why, the sweep goes on
        out["error"] = " ".join(f"{type(exc).__name__}: {exc}".split())
    out["wall_s"] = time.perf_counter() - t0
    out["cpu_s"] = time.thread_time() - c0  # this thread's CPU: below wall_s when the cores are shared
    return out


# ---- the cluster ---------------------------------------------------------------------------
@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A ``dask.distributed.Client``: of the cluster at ``scheduler``, or of a fresh LocalCluster
    (``workers`` processes, default one per core, one thread each) that shares this process's
    shading cache (``RACCOONSIM_CACHE_DIR``)."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        if workers is not None:
            raise ScenarioError("--workers", None, "sets the size of a local cluster; an existing cluster "
                                                   "(--scheduler) has its own workers")
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ScenarioError("--scheduler", None, f"cannot connect to {scheduler}: {exc}") from None
        with client:
            yield client
        return
    import dask
    from dask.system import CPU_COUNT

    from ..cache import cache_dir

    where = cache_dir()
    env = {"RACCOONSIM_CACHE_DIR": str(where) if where is not None else "off"}
    # Dask's workers start with MALLOC_TRIM_THRESHOLD_ set (to hand freed memory back to the
    # OS); setting it turns off glibc's adaptive mmap threshold, so every large numpy
    # temporary is mapped and unmapped afresh: a 28-day run's CPU time went 1.7 s -> 2.0 s. Unset.
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}), \
            LocalCluster(n_workers=workers or CPU_COUNT, threads_per_worker=1, processes=True,
                         dashboard_address=None, silence_logs=logging.ERROR, env=env) as cluster, \
            Client(cluster) as client:
        yield client


def n_workers(client: Any) -> int:
    """Tasks the cluster runs at once (its worker threads)."""
    return max(1, sum(client.nthreads().values()))
