"""``run()``: one scenario simulated, its outputs written if asked (the public API's entry)."""

from __future__ import annotations

from pathlib import Path

from ..outputs.writer import check_summary
from .engine import Engine, RunResult


def run(scenario, out_dir=None, progress=None, source=None, resume=False, keep_finished=False) -> RunResult:
    """Simulate ``scenario``; write outputs to ``out_dir`` if given. Returns a RunResult.

    Parameters
    ----------
    scenario : raccoonsim.schema.scenario.Scenario
        The validated scenario (``raccoonsim.load_scenario``).
    out_dir : path, optional
        Where to write ``timeseries.parquet``, ``events.parquet`` and ``summary.json``.
    progress : callable, optional
        ``progress(days_done, days_total)``, called at each simulated day's end.
    source : str, optional
        The scenario's file, recorded in the provenance.
    resume : bool
        ``out_dir`` holds an interrupted run of the same scenario (its checkpoint); continue it
        from the day after its last checkpoint.
    keep_finished : bool
        Leave the finished run's checkpoint (``"finished": true`` and its files' digests) in
        ``out_dir``, for a caller that moves it into place afterwards (``raccoonsim run``).
    """
    result = Engine(scenario, source=source).run(Path(out_dir) if out_dir is not None else None, progress=progress,
                                                 resume=resume, keep_finished=keep_finished)
    if result.summary.get("complete"):
        check_summary(result.summary)  # written or not, a NaN or infinity is never returned as a result
    return result
