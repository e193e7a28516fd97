"""Helpers shared by the tests (not a test module)."""

from __future__ import annotations


def one_line_error(err: str, *needles: str) -> str:
    """``err`` is exactly one ``error: ...`` line, no traceback, holding every needle; returns it."""
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ")
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def default_sigint() -> None:
    """``preexec_fn`` for a child the test interrupts: SIGINT back to its default action. A test
    process may ignore SIGINT (a pytest-xdist worker does), and a child inherits an ignored signal,
    so Python would not raise KeyboardInterrupt in it."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
