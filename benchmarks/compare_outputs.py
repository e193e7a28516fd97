"""Run every shipped scenario and compare the outputs of two source trees, bit for bit.

A change that should not move results (a refactor, a speed change) is checked with it::

    python benchmarks/compare_outputs.py produce DIR          # every shipped scenario for 7 days,
                                                              # and the default for 365, into DIR
    python benchmarks/compare_outputs.py diff DIR_A DIR_B     # exit 1 on any difference

``produce`` runs the ``raccoonsim`` importable from the current interpreter (set PYTHONPATH to a
checkout to run another tree). ``diff`` compares, for each run, the data of
``timeseries.parquet`` and ``events.parquet`` (every column, every value, bit for bit; NaN equal
to NaN) and ``summary.json`` (every key except ``wall_s``, and the provenance's ``git_revision`` and
``scenario_file``; the paths of input files inside each checkout are compared relative to it).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = "crystal-cove-28d"
IGNORED = {"wall_s", "git_revision", "scenario_file"}


def runs() -> list[tuple[str, Path, list[str]]]:
    out = [(p.stem, p, ["--days", "7"]) for p in sorted((ROOT / "scenarios").glob("*.yaml"))]
    out.append((f"{DEFAULT}-365d", ROOT / "scenarios" / f"{DEFAULT}.yaml", ["--days", "365"]))
    return out


def produce(dest: Path) -> int:
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "checkout.txt").write_text(str(ROOT))  # paths under it are compared as relative ones
    failed = 0
    for name, path, extra in runs():
        cmd = [sys.executable, "-c", "import sys; from raccoonsim.cli import main; sys.exit(main(sys.argv[1:]))",
               "run", str(path), "--out", str(dest / name), "--no-plot", *extra]
        rc = subprocess.run(cmd, capture_output=True, text=True)
        print(f"{name}: exit {rc.returncode}", flush=True)
        if rc.returncode != 0:
            failed += 1
            print(rc.stderr[-2000:])
    return 1 if failed else 0


def _strip(obj, root: str):
    if isinstance(obj, dict):
        return {k: _strip(v, root) for k, v in obj.items() if k not in IGNORED}
    if isinstance(obj, list):
        return [_strip(v, root) for v in obj]
    if isinstance(obj, str):
        return obj.replace(root, "<checkout>")
    return obj


def _table_diff(a: Path, b: Path) -> str | None:
    ta, tb = pq.read_table(a), pq.read_table(b)
    if ta.column_names != tb.column_names:
        return f"columns differ: {ta.column_names} vs {tb.column_names}"
    if ta.num_rows != tb.num_rows:
        return f"rows differ: {ta.num_rows} vs {tb.num_rows}"
    for name in ta.column_names:
        ca, cb = ta.column(name), tb.column(name)
        if ca.type != cb.type:
            return f"{name}: type {ca.type} vs {cb.type}"
        va, vb = ca.to_numpy(zero_copy_only=False), cb.to_numpy(zero_copy_only=False)
        if va.dtype.kind == "f":
            same = np.array_equal(va.view(np.uint64 if va.itemsize == 8 else np.uint32),
                                  vb.view(np.uint64 if vb.itemsize == 8 else np.uint32))
        else:
            same = ca.equals(cb)
        if not same:
            return f"{name}: values differ"
    return None


def diff(a: Path, b: Path) -> int:
    root_a, root_b = ((d / "checkout.txt").read_text() if (d / "checkout.txt").exists() else "\0" for d in (a, b))
    bad = 0
    for name, _, _ in runs():
        problems = []
        for f in ("timeseries.parquet", "events.parquet"):
            d = _table_diff(a / name / f, b / name / f)
            if d:
                problems.append(f"{f}: {d}")
        sa = _strip(json.loads((a / name / "summary.json").read_text()), root_a)
        sb = _strip(json.loads((b / name / "summary.json").read_text()), root_b)
        if sa != sb:
            keys = sorted(k for k in set(sa) | set(sb) if sa.get(k) != sb.get(k))
            problems.append(f"summary.json differs at {keys}")
        print(f"{name}: {'identical' if not problems else '; '.join(problems)}")
        bad += bool(problems)
    print(f"{bad} of {len(runs())} runs differ")
    return 1 if bad else 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "produce":
        sys.exit(produce(Path(sys.argv[2])))
    if len(sys.argv) == 4 and sys.argv[1] == "diff":
        sys.exit(diff(Path(sys.argv[2]), Path(sys.argv[3])))
    sys.exit(__doc__)
