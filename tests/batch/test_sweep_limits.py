"""A sweep that would run (or validate) forever is refused at once; a failed start leaves no directory."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest

from raccoonsim.cli import main
from raccoonsim.config.sweepfile import DEFAULT_MAX_RUNS, plan_sweep
from raccoonsim.errors import ScenarioError
from _util import one_line_error

DEFAULT = Path(__file__).resolve().parents[2] / "scenarios" / "crystal-cove-28d.yaml"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(f"scenario: {DEFAULT}\n{text}", encoding="utf-8")
    return path


@pytest.mark.parametrize("text, needles", [
    ("grid:\n  battery.capacity_ah: {start: 1, stop: 2, step: 1e-12}\n",
     ["grid.battery.capacity_ah.step", "more than --max-runs 100,000"]),
    ("grid:\n  battery.capacity_ah: {start: 1, stop: 1e300, step: 1e-300}\n",
     ["grid.battery.capacity_ah.step", "more than --max-runs"]),
    ("grid:\n  battery.capacity_ah: {start: 1, stop: 4, num: 100000}\n"
     "  panel.peak_power_w: {start: 1, stop: 3, num: 100000}\n",
     ["10,000,000,000 runs", "100,000 x 100,000"]),
    ("random: 10000000\ngrid:\n  battery.capacity_ah: {start: 1, stop: 4}\n", ["10,000,000 runs", "random"]),
    ("replicates: 100000\ngrid:\n  battery.capacity_ah: [1, 2]\n", ["200,000 runs", "replicates: 100,000"]),
])
def test_a_sweep_beyond_the_cap_is_refused_at_once(tmp_path, capsys, text, needles):
    sweep = _write(tmp_path, text)
    t0 = time.perf_counter()
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "-q"]) == 2
    assert time.perf_counter() - t0 < 20  # counted, not planned
    one_line_error(capsys.readouterr().err, str(sweep), *needles)
    assert not (tmp_path / "out").exists()


def test_max_runs_sets_the_cap(tmp_path, capsys):
    sweep = _write(tmp_path, "grid:\n  battery.capacity_ah: [1, 2, 3]\nreplicates: 2\n")
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "-q", "--max-runs", "5"]) == 2
    one_line_error(capsys.readouterr().err, "6 runs", "more than --max-runs 5")
    with pytest.raises(ScenarioError, match="more than --max-runs 5"):
        plan_sweep({"scenario": str(DEFAULT), "grid": {"seed": list(range(6))}}, max_runs=5)
    plan = plan_sweep({"scenario": str(DEFAULT), "grid": {"seed": list(range(6))}}, max_runs=6)
    assert len(plan.runs) == 6
    assert DEFAULT_MAX_RUNS == 100_000


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_scheduler_creates_nothing(tmp_path, capsys):
    sweep = _write(tmp_path, "grid:\n  battery.capacity_ah: [1, 2]\ndays: 1\n")
    out = tmp_path / "deep" / "out"
    argv = ["sweep", str(sweep), "--out", str(out), "-q", "--scheduler", f"tcp://127.0.0.1:{_closed_port()}"]
    assert main(argv) == 2
    one_line_error(capsys.readouterr().err, "--scheduler", "cannot connect")
    assert not (tmp_path / "deep").exists()


@pytest.mark.parametrize("make", ["file", "under_file"])
def test_an_unusable_out_dir_is_refused_before_the_cluster(tmp_path, capsys, make):
    sweep = _write(tmp_path, "grid:\n  battery.capacity_ah: [1, 2]\ndays: 1\n")
    (tmp_path / "f").write_text("x")
    out = tmp_path / "f" if make == "file" else tmp_path / "f" / "out"
    argv = ["sweep", str(sweep), "--out", str(out), "-q", "--scheduler", "tcp://127.0.0.1:9"]
    assert main(argv) == 2
    one_line_error(capsys.readouterr().err, "cannot make the output directory", "not a directory")


def test_pid_ki_zero_is_refused_before_any_run_as_the_docs_say(tmp_path, capsys):
    sweep = _write(tmp_path, "grid:\n  robot.pid_ki: [0, 4]\ndays: 1\n")
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "-q"]) == 2
    one_line_error(capsys.readouterr().err, str(sweep), "grid.robot.pid_ki", "integral action")
    assert not (tmp_path / "out").exists()
    doc = (DEFAULT.parents[1] / "docs" / "sweeps.md").read_text(encoding="utf-8")
    assert "`robot.pid_ki: 0` validates" not in doc
    assert "`robot.pid_ki: 0`, for one, is refused" in doc
    assert "--max-runs" in doc


def test_an_axis_of_unquoted_dates_is_planned_as_their_iso_text(tmp_path):
    plan = plan_sweep({"scenario": str(DEFAULT), "grid": {"simulation.start": [
        __import__("datetime").date(2025, 6, 1), "2025-07-01"]}})
    assert [r.params["simulation.start"] for r in plan.runs] == ["2025-06-01", "2025-07-01"]
    assert [r.scenario["simulation"]["start"] for r in plan.runs] == ["2025-06-01", "2025-07-01"]
