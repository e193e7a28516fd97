"""A run killed with SIGKILL loses nothing already simulated, and --resume continues it to the
same outputs as an uninterrupted run."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from raccoonsim.cli import main

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = str(ROOT / "scenarios" / "crystal-cove-28d.yaml")
EXE = str(Path(sys.executable).with_name("raccoonsim"))
DAYS = "120"


def _cmd(out, *extra):
    return [EXE, "run", DEFAULT, "--days", DAYS, "-q", "--no-plot", "--out", str(out), *extra]


@pytest.fixture(scope="module")
def killed_and_resumed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("resume")
    out = tmp / "run"
    partial = tmp / "run.partial"
    proc = subprocess.Popen(_cmd(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if len(list((partial / "parts").glob("day-*.ts.parquet"))) >= 5:
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the run ended before it could be killed"
        proc.send_signal(signal.SIGKILL)  # no handler, no cleanup: what a crash or an OOM kill does
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists()
    ck = json.loads((partial / "checkpoint.json").read_text())
    parts = sorted((partial / "parts").glob("day-*.ts.parquet"))
    kept = {"checkpoint_day": ck["day"], "parts": len(parts)}
    # every part on disk is a whole, readable day
    for f in parts:
        assert len(pd.read_parquet(f)) == 1440
    resumed = subprocess.run(_cmd(out, "--resume"), capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    ref = tmp / "ref"
    full = subprocess.run(_cmd(ref), capture_output=True, text=True)
    assert full.returncode == 0, full.stderr
    return out, ref, kept


def test_a_killed_run_keeps_whole_days_and_a_checkpoint(killed_and_resumed):
    _, _, kept = killed_and_resumed
    assert 0 <= kept["checkpoint_day"] < int(DAYS) - 1
    assert kept["parts"] >= kept["checkpoint_day"] + 1  # the checkpoint never names a day not on disk


def test_resumed_outputs_equal_an_uninterrupted_run(killed_and_resumed):
    out, ref, _ = killed_and_resumed
    for name in ("timeseries.parquet", "events.parquet"):
        a, b = pd.read_parquet(out / name), pd.read_parquet(ref / name)
        assert len(a) > 0
        pd.testing.assert_frame_equal(a, b)
    sa = json.loads((out / "summary.json").read_text())
    sb = json.loads((ref / "summary.json").read_text())
    for key in sb:
        if key not in ("wall_s", "provenance"):
            assert sa[key] == sb[key], key
    assert not (out / "parts").exists() and not (out / "checkpoint.json").exists()
    assert sorted(p.name for p in out.iterdir()) == [".raccoonsim-run.json", "events.parquet", "summary.json",
                                                     "timeseries.parquet"]  # the run's manifest, and its files
    assert len(pd.read_parquet(out / "timeseries.parquet")) == int(DAYS) * 1440


def test_resume_refuses_another_scenario_and_keeps_the_days(tmp_path, capsys):
    out = tmp_path / "o"
    partial = tmp_path / "o.partial"
    # make an interrupted run by hand: run 2 days, then pretend it stopped after day 0
    assert main(["run", DEFAULT, "--days", "2", "-q", "--no-plot", "--out", str(partial)]) == 0
    assert main(["run", DEFAULT, "--days", "3", "-q", "--no-plot", "--resume", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--resume" in err and str(partial) in err
    # a real interrupted run of another scenario
    import shutil

    shutil.rmtree(partial)
    from raccoonsim import load_scenario, run

    sc = load_scenario(DEFAULT, days=2)
    run(sc, out_dir=partial)  # a finished run in the partial directory leaves no checkpoint ...
    (partial / "checkpoint.json").write_text(json.dumps({"day": 0, "scenario_sha256": "x", "state_sha256": "y"}))
    assert main(["run", DEFAULT, "--days", "2", "-q", "--no-plot", "--resume", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "another scenario" in err and len(err.splitlines()) == 1
    assert partial.exists() and not out.exists()


def test_resume_detects_a_replay_that_does_not_match(tmp_path, capsys):
    """The checkpoint's state hash is checked: a tampered state is refused, not silently joined."""
    from raccoonsim import load_scenario, run
    from raccoonsim.sim.checkpoint import sha256_of
    from raccoonsim.outputs.writer import provenance

    partial = tmp_path / "o.partial"
    sc = load_scenario(DEFAULT, days=3)

    def stop(done, total):  # an interrupted run: stopped after its second day
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run(sc, out_dir=partial, progress=stop)
    ck = json.loads((partial / "checkpoint.json").read_text())
    assert ck["day"] == 1 and ck["scenario_sha256"] == sha256_of(provenance(sc.to_dict(), DEFAULT)["scenario"])
    ck["state_sha256"] = "0" * 64
    (partial / "checkpoint.json").write_text(json.dumps(ck))
    assert main(["run", DEFAULT, "--days", "3", "-q", "--no-plot", "--resume", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "does not reproduce" in err and len(err.splitlines()) == 1


def test_the_digests_are_sha256_of_sorted_json_and_see_the_state(tmp_path):
    import hashlib

    import raccoonsim
    from raccoonsim.sim.checkpoint import sha256_of, state_digest

    assert sha256_of({"b": 1, "a": [2.5, None]}) == hashlib.sha256(b'{"a": [2.5, null], "b": 1}').hexdigest()
    assert sha256_of({"p": tmp_path}) == hashlib.sha256(f'{{"p": "{tmp_path}"}}'.encode()).hexdigest()
    res = raccoonsim.run(raccoonsim.load_scenario(DEFAULT, days=0.5))
    bus = res.bus
    d = state_digest(bus, [])
    assert d == state_digest(bus, []) and d != state_digest(bus, [{}])  # the events' count counts
    bus.sensor.rng.random()  # the sensor's generator drawn once more: another state
    assert state_digest(bus, []) != d
