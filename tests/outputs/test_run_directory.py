"""The run directory's contract, through ``raccoonsim run`` as a user meets it: a run removes
only what a run wrote (its manifest), one run at a time on a directory (its lock), an
interrupted run is never deleted on a failure, ``--resume`` checks the parts against their
digests, a run killed after its last day is finished by ``--resume``, a full disk is one line
and exit 4 with what was written kept."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from raccoonsim.cli import main
from raccoonsim.outputs.writer import RunWriter
from _util import default_sigint, one_line_error

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = str(ROOT / "scenarios" / "crystal-cove-28d.yaml")
RUN = ["run", DEFAULT, "-q", "--no-plot"]


def _no_engine(monkeypatch):
    """Fail the test if a simulation starts."""
    from raccoonsim.sim import engine

    def no_run(*args, **kwargs):
        raise AssertionError("the run started")

    monkeypatch.setattr(engine.Engine, "__init__", no_run)


def _interrupted(monkeypatch, out: Path, days: int, after_day: int) -> Path:
    """An interrupted run of ``days`` days made through the CLI, stopped (as by Ctrl-C) right
    after its checkpoint of ``after_day``; returns ``DIR.partial``."""
    real = RunWriter.checkpoint

    def checkpoint(self, day, state):
        real(self, day, state)
        if day == after_day:
            raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(RunWriter, "checkpoint", checkpoint)
        assert main([*RUN, "--days", str(days), "--out", str(out)]) == 130
    partial = out.with_name(out.name + ".partial")
    assert json.loads((partial / "checkpoint.json").read_text())["day"] == after_day
    return partial


def _snapshot(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _rows(d: Path) -> int:
    return len(pd.read_parquet(d / "timeseries.parquet"))


# ---- 1. --out never deletes what no run wrote -----------------------------------------------
FOREIGN = {
    "parts_of_dir": "o/parts/thesis.tex",
    "summary_of_dir": "o/summary.json",
    "report_of_dir": "o/report.html",
    "parts_of_partial": "o.partial/parts/thesis.tex",
    "subfolder_of_partial_parts": "o.partial/parts/chapter/notes.txt",
}


@pytest.mark.parametrize("case", sorted(FOREIGN))
def test_out_refuses_a_directory_holding_files_no_run_wrote(case, tmp_path, capsys, monkeypatch):
    _no_engine(monkeypatch)
    path = tmp_path / FOREIGN[case]
    path.parent.mkdir(parents=True)
    path.write_text("mine")
    assert main([*RUN, "--days", "1", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys.readouterr().err, "no raccoonsim run wrote", FOREIGN[case].split("/", 1)[1])
    assert path.read_text() == "mine"


def test_a_users_file_inside_a_finished_run_is_kept(tmp_path, capsys):
    out = tmp_path / "o"
    assert main([*RUN, "--days", "1", "--out", str(out)]) == 0
    (out / "parts").mkdir()
    (out / "parts" / "thesis.tex").write_text("mine")
    capsys.readouterr()
    assert main([*RUN, "--days", "1", "--out", str(out)]) == 2
    one_line_error(capsys.readouterr().err, "parts")
    assert (out / "parts" / "thesis.tex").read_text() == "mine"
    assert (out / "summary.json").is_file()  # the earlier run is left as it was


@pytest.mark.parametrize("which", ["out", "partial"])
def test_a_symlinked_out_is_refused_before_simulating(which, tmp_path, capsys, monkeypatch):
    _no_engine(monkeypatch)
    target = tmp_path / "elsewhere"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    out = tmp_path / "o"
    link = out if which == "out" else tmp_path / "o.partial"
    link.symlink_to(target, target_is_directory=True)
    assert main([*RUN, "--days", "1", "--out", str(out)]) == 2
    one_line_error(capsys.readouterr().err, "symbolic link")
    assert link.is_symlink() and (target / "keep.txt").read_text() == "mine"


@pytest.mark.parametrize("value", [".", "", "/", "..", "/proc/o"])
def test_an_out_that_is_no_directory_of_its_own_is_refused_before_simulating(value, tmp_path, capsys,
                                                                             monkeypatch):
    _no_engine(monkeypatch)
    work = tmp_path / "work"
    work.mkdir()
    (work / "keep.txt").write_text("mine")
    monkeypatch.chdir(work)
    assert main([*RUN, "--days", "1", "--out", value]) == 2
    one_line_error(capsys.readouterr().err)
    assert sorted(p.name for p in work.iterdir()) == ["keep.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"]


# ---- 2. a failed --resume keeps the interrupted run -----------------------------------------
def test_a_disk_full_resume_keeps_the_interrupted_run(tmp_path, capsys, monkeypatch):
    out = tmp_path / "o"
    partial = _interrupted(monkeypatch, out, days=4, after_day=1)
    before = _snapshot(partial)

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    capsys.readouterr()
    with monkeypatch.context() as m:
        m.setattr(RunWriter, "write_day", full)
        assert main([*RUN, "--days", "4", "--out", str(out), "--resume"]) == 4
    one_line_error(capsys.readouterr().err, "no space left on", str(partial))
    after = _snapshot(partial)
    for name in ("checkpoint.json", "parts/day-00000.ts.parquet", "parts/day-00001.ts.parquet"):
        assert after[name] == before[name]
    assert main([*RUN, "--days", "4", "--out", str(out), "--resume"]) == 0  # space again: it goes on
    assert _rows(out) == 4 * 1440


def test_a_truncated_part_is_named_and_the_interrupted_run_kept(tmp_path, capsys, monkeypatch):
    out = tmp_path / "o"
    partial = _interrupted(monkeypatch, out, days=4, after_day=2)
    part = partial / "parts" / "day-00001.ts.parquet"
    part.write_bytes(part.read_bytes()[:1000])
    before = _snapshot(partial)
    capsys.readouterr()
    assert main([*RUN, "--days", "4", "--out", str(out), "--resume"]) == 2
    one_line_error(capsys.readouterr().err, "day 1", "day-00001.ts.parquet", "changed or truncated")
    assert _snapshot(partial) == before and not out.exists()


def test_a_resume_that_fails_with_a_bug_keeps_the_interrupted_run(tmp_path, capsys, monkeypatch):
    out = tmp_path / "o"
    partial = _interrupted(monkeypatch, out, days=4, after_day=1)

    def boom(self, *args, **kwargs):
        raise RuntimeError("simulated failure")

    capsys.readouterr()
    with monkeypatch.context() as m:
        m.setattr(RunWriter, "write_day", boom)
        assert main([*RUN, "--days", "4", "--out", str(out), "--resume"]) == 3
    one_line_error(capsys.readouterr().err, "simulated failure")
    assert (partial / "checkpoint.json").is_file()
    assert (partial / "parts" / "day-00001.ts.parquet").is_file()
    assert main([*RUN, "--days", "4", "--out", str(out), "--resume"]) == 0
    assert _rows(out) == 4 * 1440


# ---- 3. one run at a time on a directory ------------------------------------------------------
def test_a_second_run_on_the_same_out_is_refused_and_the_first_goes_on(tmp_path, capsys):
    out = tmp_path / "o"
    partial = tmp_path / "o.partial"
    proc = subprocess.Popen([sys.executable, "-c", "from raccoonsim.cli import entry; entry()", *RUN,
                             "--days", "365", "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, preexec_fn=default_sigint)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if len(list((partial / "parts").glob("day-*.ts.parquet"))) >= 2:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the first run ended too soon"
        for extra in ([], ["--resume"]):
            assert main([*RUN, "--days", "2", "--out", str(out), *extra]) == 2
            one_line_error(capsys.readouterr().err, "another raccoonsim run is writing", str(proc.pid))
        assert proc.poll() is None  # the first one is still running
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=300)  # ~2 s on a quiet machine; generous for a loaded one
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    ck = json.loads((partial / "checkpoint.json").read_text())
    assert len(list((partial / "parts").glob("day-*.ts.parquet"))) >= ck["day"] + 1 >= 2
    assert not os.path.exists(tmp_path / ".o.raccoonsim-lock")  # released


# ---- 4. --resume checks the parts against the checkpoint ------------------------------------
def test_a_checkpoint_naming_days_that_were_never_written_is_refused(tmp_path, capsys, monkeypatch):
    out = tmp_path / "o"
    partial = _interrupted(monkeypatch, out, days=5, after_day=1)
    ck = json.loads((partial / "checkpoint.json").read_text())
    ck["day"] = 999
    (partial / "checkpoint.json").write_text(json.dumps(ck))
    capsys.readouterr()
    assert main([*RUN, "--days", "5", "--out", str(out), "--resume"]) == 2
    one_line_error(capsys.readouterr().err, "day 2 ", "day-00002.ts.parquet")
    assert not out.exists() and (partial / "parts" / "day-00001.ts.parquet").is_file()


def test_a_deleted_part_is_refused_naming_its_day(tmp_path, capsys, monkeypatch):
    out = tmp_path / "o"
    partial = _interrupted(monkeypatch, out, days=5, after_day=2)
    (partial / "parts" / "day-00001.ts.parquet").unlink()
    capsys.readouterr()
    assert main([*RUN, "--days", "5", "--out", str(out), "--resume"]) == 2
    one_line_error(capsys.readouterr().err, "day 1 ", "is missing")
    assert not out.exists() and (partial / "parts" / "day-00002.ts.parquet").is_file()


def test_a_part_lost_while_resuming_is_caught_before_the_final_rename(tmp_path, capsys, monkeypatch):
    out = tmp_path / "o"
    partial = _interrupted(monkeypatch, out, days=5, after_day=2)
    real = RunWriter.write_day

    def write_day(self, columns, events, day=0):
        (partial / "parts" / "day-00000.ts.parquet").unlink(missing_ok=True)
        return real(self, columns, events, day)

    capsys.readouterr()
    with monkeypatch.context() as m:
        m.setattr(RunWriter, "write_day", write_day)
        assert main([*RUN, "--days", "5", "--out", str(out), "--resume"]) == 2
    one_line_error(capsys.readouterr().err, "day 0 ", "is missing")
    assert not out.exists() and (partial / "parts" / "day-00002.ts.parquet").is_file()


# ---- 5. killed after the last day: --resume finishes it ---------------------------------------
@pytest.mark.parametrize("where", ["overview", "rename"])
def test_a_run_killed_after_its_last_day_is_finished_by_resume(where, tmp_path, capsys, monkeypatch):
    out = tmp_path / "o"
    partial = tmp_path / "o.partial"
    ref = tmp_path / "ref"
    assert main(["run", DEFAULT, "-q", "--days", "3", "--out", str(ref)]) == 0
    import raccoonsim.outputs.plots as plots

    def killed(*args, **kwargs):
        raise KeyboardInterrupt  # what SIGTERM or Ctrl-C raises there

    real_rename = Path.rename

    def rename(self, target):
        if self.name.endswith(".partial"):
            raise KeyboardInterrupt
        return real_rename(self, target)

    with monkeypatch.context() as m:
        m.setattr(plots, "overview_png", killed) if where == "overview" else m.setattr(Path, "rename", rename)
        assert main(["run", DEFAULT, "-q", "--days", "3", "--out", str(out)]) == 130
    assert "continue with --resume" in capsys.readouterr().err
    assert json.loads((partial / "checkpoint.json").read_text())["finished"] is True
    before = _snapshot(partial)
    # a plain rerun does not throw the finished run away
    assert main(["run", DEFAULT, "-q", "--days", "3", "--out", str(out)]) == 2
    one_line_error(capsys.readouterr().err, "finished run", "--resume")
    assert _snapshot(partial) == before
    assert main(["run", DEFAULT, "-q", "--days", "3", "--out", str(out), "--resume"]) == 0
    assert not partial.exists() and not (out / "checkpoint.json").exists()
    assert (out / "overview.png").read_bytes()[:4] == b"\x89PNG"
    for name in ("timeseries.parquet", "events.parquet"):
        pd.testing.assert_frame_equal(pd.read_parquet(out / name), pd.read_parquet(ref / name))
    assert json.loads((out / "summary.json").read_text())["complete"] is True


# ---- 6. a full disk is not a bug -------------------------------------------------------------
@pytest.mark.parametrize("style", ["errno", "arrow"])
def test_a_full_disk_is_one_line_exit_4_and_keeps_what_was_written(style, tmp_path, capsys, monkeypatch):
    out = tmp_path / "o"
    partial = tmp_path / "o.partial"
    real = RunWriter.write_day

    def write_day(self, columns, events, day=0):
        if day == 2:
            if style == "errno":
                raise OSError(errno.ENOSPC, "No space left on device", str(partial / "parts"))
            raise OSError("Error writing bytes to file. Detail: [errno 28] No space left on device")
        return real(self, columns, events, day)

    with monkeypatch.context() as m:
        m.setattr(RunWriter, "write_day", write_day)
        assert main([*RUN, "--days", "4", "--out", str(out)]) == 4
    err = one_line_error(capsys.readouterr().err, "no space left on", str(partial))
    assert "internal error" not in err
    assert json.loads((partial / "checkpoint.json").read_text())["day"] == 1
    assert len(pd.read_parquet(partial / "parts" / "day-00001.ts.parquet")) == 1440
    assert main([*RUN, "--days", "4", "--out", str(out), "--resume"]) == 0
    assert _rows(out) == 4 * 1440


# ---- the manifest itself ---------------------------------------------------------------------
def test_remove_deletes_exactly_what_the_manifest_names(tmp_path):
    from raccoonsim.outputs import rundir

    d = tmp_path / "run"
    rundir.claim(d, "summary.json", "parts/day-00000.ts.parquet", dirs=("parts",))
    (d / "parts").mkdir()
    for name in ("summary.json", "summary.json.tmp", "parts/day-00000.ts.parquet", "parts/.day-00000.ts.parquet.tmp"):
        (d / name).write_text("run")
    assert rundir.foreign(d) is None
    (d / "parts" / "mine.txt").write_text("mine")
    assert rundir.foreign(d) == "parts/mine.txt"
    assert rundir.remove(d) is False  # what is not the run's keeps its folders
    assert sorted(str(p.relative_to(d)) for p in d.rglob("*")) == [rundir.MANIFEST, "parts", "parts/mine.txt"]
    manifest = tmp_path / "plain"
    manifest.mkdir()
    (manifest / "summary.json").write_text("mine")  # no manifest: nothing in it is a run's
    assert rundir.foreign(manifest) == "summary.json" and rundir.remove(manifest) is False
    assert (manifest / "summary.json").read_text() == "mine"
