"""The command line's application, what its commands share, and its console.

The commands are registered on :data:`app` by :mod:`raccoonsim.cli.simulate` (run, check,
validate, compare), :mod:`raccoonsim.cli.batch` (sweep, size) and :mod:`raccoonsim.cli.figures`
(plot field, plot control, report), in that order (the order ``--help`` lists them in).
"""

from __future__ import annotations

import contextlib
import signal
import sys

import typer
from rich.console import Console

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Energy autonomy of solar-powered wire-traversing robots under tree canopies.")

SET_HELP = "Override a scenario key, e.g. --set battery.capacity_ah=4 (value parsed as YAML); repeatable."
DAYS_HELP = "Override simulation.duration_days."
SCHEDULER_HELP = "Address of a running Dask scheduler (e.g. tcp://10.0.0.5:8786); default: a local cluster."
WORKERS_HELP = "Worker processes of the local cluster (default: one per core)."


def console(stderr: bool = False) -> Console:
    """Rich console on stdout (or stderr); 120 columns when not a terminal."""
    stream = sys.stderr if stderr else sys.stdout
    width = None if stream.isatty() else 120  # logs and CI: do not squeeze tables to 80 columns
    return Console(stderr=stderr, highlight=False, soft_wrap=True, width=width)


@contextlib.contextmanager
def terminate_as_interrupt():
    """SIGTERM (a CI runner or a batch system stopping the job) ends a run like Ctrl-C does."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        previous = None
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


class RunFailed(Exception):
    """A run that raised: the scenario it ran, and the error (for main's one line)."""

    def __init__(self, scenario: str, error: BaseException):
        self.scenario, self.error = scenario, error
        super().__init__(f"{scenario}: {error}")
