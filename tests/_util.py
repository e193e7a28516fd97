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
