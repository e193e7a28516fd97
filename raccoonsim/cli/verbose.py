"""``raccoonsim -v``: the package's ``logging`` records on stderr, and numba's compilations.

The modules log through ``logging.getLogger(__name__)`` (files read, caches hit or built); this
module only shows them, and listens to numba's compile events (the battery's compiled stretch
solver is compiled on first use and then cached on disk).
"""

from __future__ import annotations

import logging
import sys
import time

LOG = logging.getLogger("raccoonsim")


def enable_logging(level: int) -> None:
    """Show raccoonsim's records on stderr: INFO with ``-v``, DEBUG with ``-vv``; 0: warnings only."""
    if level <= 0:
        LOG.handlers[:] = []
        LOG.setLevel(logging.WARNING)
        LOG.propagate = True
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("raccoonsim: %(name)s: %(message)s"))
    LOG.handlers[:] = [handler]
    LOG.setLevel(logging.DEBUG if level > 1 else logging.INFO)
    LOG.propagate = False
    _listen_to_numba()


def _listen_to_numba() -> None:
    try:
        from numba.core import event
    except ImportError:  # pragma: no cover - numba is a dependency
        return
    log = logging.getLogger("raccoonsim.numba")

    class _Compiles(event.Listener):
        def __init__(self) -> None:
            self.started: dict[int, float] = {}

        def on_start(self, ev) -> None:
            self.started[id(ev.data.get("dispatcher"))] = time.perf_counter()

        def on_end(self, ev) -> None:
            disp = ev.data.get("dispatcher")
            t0 = self.started.pop(id(disp), None)
            took = f" in {time.perf_counter() - t0:.2f} s" if t0 is not None else ""
            name = getattr(getattr(disp, "py_func", None), "__qualname__", "?")
            log.info("compiled %s%s (numba; kept in its on-disk cache)", name, took)

    global _LISTENING
    if not _LISTENING:
        event.register("numba:compile", _Compiles())
        _LISTENING = True


_LISTENING = False
