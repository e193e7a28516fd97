"""Machine-readable output for CI: ``--json`` (one JSON document on stdout) and ``--junit FILE``.

``--json`` replaces the tables: stdout then holds only the document (NaN and infinities as
``null``), so ``raccoonsim check s.yaml --json | jq .passed`` works; progress and errors stay on
stderr and the exit codes are unchanged.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr


def _clean(value: Any) -> Any:
    """JSON-ready: numpy scalars as Python's, NaN and infinities as None."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):  # numpy scalar
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)


def print_json(doc: dict[str, Any]) -> None:
    """``doc`` as one JSON document on stdout (strict JSON: no NaN)."""
    sys.stdout.write(json.dumps(_clean(doc), indent=2, allow_nan=False) + "\n")
    sys.stdout.flush()


def write_junit(path: Path, suite: str, cases: list[dict[str, Any]]) -> None:
    """A JUnit XML file: one ``testcase`` per entry (``name``, ``time_s``, ``failure``: a message or None)."""
    failures = sum(1 for c in cases if c.get("failure"))
    total_s = sum(float(c.get("time_s") or 0.0) for c in cases)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f"<testsuites><testsuite name={quoteattr(suite)} tests=\"{len(cases)}\" failures=\"{failures}\" "
             f"errors=\"0\" time=\"{total_s:.3f}\">"]
    for c in cases:
        head = (f"  <testcase classname={quoteattr(suite)} name={quoteattr(str(c['name']))} "
                f"time=\"{float(c.get('time_s') or 0.0):.3f}\"")
        if c.get("failure"):
            lines.append(head + ">")
            lines.append(f"    <failure message={quoteattr(str(c['failure']))}/>")
            lines.append("  </testcase>")
        else:
            lines.append(head + "/>")
    lines.append("</testsuite></testsuites>")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
