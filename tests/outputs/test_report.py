"""``raccoonsim report RUN_DIR``: written through the real CLI, its sections there, its images decode,
its daily energy table matching the Parquet, and one-line errors for a directory that is not a run."""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import yaml

from raccoonsim.cli import main
from _util import one_line_error

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "scenarios" / "crystal-cove-28d.yaml"
START = "2025-06-01T12:00"  # a day from noon: the run spans two local days
SECTIONS = ("soc-voltage", "daily-energy", "position-field", "sts-convergence", "summary")
IMG = re.compile(r'<img[^>]*src="data:image/png;base64,([A-Za-z0-9+/=]+)"')


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "run"
    assert main(["run", str(DEFAULT), "--days", "1", "--set", f"simulation.start={START}", "-q", "--no-plot",
                 "--out", str(out)]) == 0
    return out


def _cli_subprocess(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", "from raccoonsim.cli import entry; entry()", *args],
                          capture_output=True, text=True, env=env, cwd=ROOT, timeout=120, check=False)


def _decoded_images(page: str) -> list[np.ndarray]:
    from PIL import Image

    out = []
    for b64 in IMG.findall(page):
        raw = base64.b64decode(b64, validate=True)
        assert raw[:8] == b"\x89PNG\r\n\x1a\n"
        with Image.open(io.BytesIO(raw)) as im:
            im.load()
            out.append(np.asarray(im.convert("RGB")))
    return out


def _check_images(page: str, n: int) -> None:
    images = _decoded_images(page)
    assert len(images) == n
    assert "src=\"http" not in page and "src='http" not in page  # self-contained
    for a in images:
        h, w, _ = a.shape
        assert w >= 600 and h >= 300, a.shape
        # a drawn figure, not a blank canvas: many distinct colours, and dark ink on the white
        assert len(np.unique(a.reshape(-1, 3), axis=0)) > 50
        assert (a.min(axis=2) < 100).mean() > 0.005


def _table_rows(page: str, table_id: str) -> list[list[str]]:
    m = re.search(rf'<table id="{table_id}">(.*?)</table>', page, re.S)
    assert m, table_id
    rows = []
    for tr in re.findall(r"<tr>(.*?)</tr>", m.group(1), re.S):
        cells = re.findall(r"<td[^>]*>(.*?)</td>", tr, re.S)
        if cells:
            rows.append(cells)
    return rows


def test_report_through_the_console_script(run_dir):
    proc = _cli_subprocess("report", str(run_dir))
    assert proc.returncode == 0, proc.stderr
    path = run_dir / "report.html"
    assert path.is_file() and str(path) in proc.stdout
    page = path.read_text(encoding="utf-8")
    for sid in SECTIONS:
        assert f'<section id="{sid}">' in page, sid
    _check_images(page, 4)
    assert "re-created from the scenario" in page and "could not be re-created" not in page


def test_daily_energy_and_summary_tables_match_the_outputs(run_dir, tmp_path, capsys):
    out = tmp_path / "elsewhere.html"
    assert main(["report", str(run_dir), "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    page = out.read_text(encoding="utf-8")

    # independently: each row's mean powers times the scenario file's grid step, by local calendar date
    step_s = float(yaml.safe_load(DEFAULT.read_text())["simulation"]["step_s"])
    tbl = pq.read_table(run_dir / "timeseries.parquet").to_pandas()
    assert (np.diff(tbl["t_s"].to_numpy()) == step_s).all()
    local_date = [t.date().isoformat() for t in tbl["time"]]  # tz-aware at the site
    expected: dict[str, list[float]] = {}
    for d, h, lo, mo in zip(local_date, tbl["harvested_power_w"], tbl["load_power_w"], tbl["motor_power_w"]):
        acc = expected.setdefault(d, [0.0, 0.0, 0.0])
        acc[0] += h * step_s / 3600.0
        acc[1] += lo * step_s / 3600.0
        acc[2] += mo * step_s / 3600.0
    assert list(expected) == ["2025-06-01", "2025-06-02"]

    rows = _table_rows(page, "daily-energy-table")
    assert [r[0] for r in rows] == list(expected)
    for r in rows:
        harvested, logic, motor, consumed, net = (float(c) for c in r[1:])
        h, lo, mo = expected[r[0]]
        assert harvested == pytest.approx(h, abs=1e-4)
        assert logic == pytest.approx(lo, abs=1e-4)
        assert motor == pytest.approx(mo, abs=1e-4)
        assert consumed == pytest.approx(lo + mo, abs=1e-4)
        assert net == pytest.approx(h - lo - mo, abs=1e-4)
    # the days add up to the run's own totals (the engine's, not the report's)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert sum(float(r[1]) for r in rows) == pytest.approx(summary["harvested_wh"], rel=1e-3)
    assert sum(float(r[4]) for r in rows) == pytest.approx(summary["consumed_wh"], rel=1e-3)
    assert 0 < expected["2025-06-01"][0] and 0 < expected["2025-06-02"][0]  # a morning and an afternoon of sun

    table = {r[0]: (r[1], r[2]) for r in _table_rows(page, "summary-table")}
    for k in summary:
        if k != "provenance":
            assert k in table, k
    assert table["harvested_wh"][1] == "Wh" and table["min_voltage_v"][1] == "V"
    assert table["distance_m"][1] == "m" and table["wall_s"][1] == "s"
    assert float(table["harvested_wh"][0]) == pytest.approx(summary["harvested_wh"], rel=1e-3)
    assert table["brownouts"][0] == str(summary["brownouts"])
    assert table["provenance.seed"][0] == str(summary["provenance"]["seed"])


def test_search_convergence_counts_the_runs_searches(run_dir, tmp_path):
    assert main(["report", str(run_dir), "--out", str(tmp_path / "r.html")]) == 0
    page = (tmp_path / "r.html").read_text(encoding="utf-8")
    n_searches = int((pd.read_parquet(run_dir / "events.parquet")["decision"] == "search_start").sum())
    assert n_searches > 0
    assert f"{n_searches} searches" in page


def test_without_the_field_the_position_is_drawn_over_time(run_dir, tmp_path):
    """A run whose weather file is gone: the report still comes, and says what it drew instead."""
    broken = tmp_path / "run"
    shutil.copytree(run_dir, broken)
    (broken / "report.html").unlink(missing_ok=True)
    summary = json.loads((broken / "summary.json").read_text())
    summary["provenance"]["scenario"]["weather"].update(model="file", path=str(tmp_path / "gone.epw"))
    (broken / "summary.json").write_text(json.dumps(summary))
    assert main(["report", str(broken)]) == 0
    page = (broken / "report.html").read_text(encoding="utf-8")
    assert "could not be re-created" in page and "pv_power_w" in page
    _check_images(page, 4)


def test_a_missing_run_dir_is_one_line_exit_2(tmp_path, capsys):
    missing = tmp_path / "nope"
    assert main(["report", str(missing)]) == 2
    one_line_error(capsys.readouterr().err, str(missing))
    assert not missing.exists()


@pytest.mark.parametrize("name", ["summary.json", "timeseries.parquet", "events.parquet"])
def test_a_missing_output_file_is_one_line_exit_2(name, run_dir, tmp_path, capsys):
    partial = tmp_path / "run"
    shutil.copytree(run_dir, partial)
    (partial / "report.html").unlink(missing_ok=True)
    (partial / name).unlink()
    assert main(["report", str(partial)]) == 2
    one_line_error(capsys.readouterr().err, name)
    assert not (partial / "report.html").exists()


def test_a_missing_summary_through_the_console_script(run_dir, tmp_path):
    partial = tmp_path / "run"
    shutil.copytree(run_dir, partial)
    (partial / "summary.json").unlink()
    proc = _cli_subprocess("report", str(partial))
    assert proc.returncode == 2
    one_line_error(proc.stderr, "summary.json")
    assert proc.stdout == ""


def test_the_recreated_field_is_the_runs_own(tmp_path):
    """The report re-creates the first day's field from summary.json alone: the same as the run's
    (seeded clouds and canopy included)."""
    import raccoonsim
    from raccoonsim.outputs.report import recreate_first_day_field

    path = ROOT / "scenarios" / "crystal-cove-clouds-28d.yaml"
    sc = raccoonsim.load_scenario(path, days=1)
    result = raccoonsim.run(sc, out_dir=tmp_path / "run", source=str(path))
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    fd, note = recreate_first_day_field(summary)
    assert note.recreated and fd is not None
    own = result.bus.first_day
    assert (fd.times == own.times).all()
    np.testing.assert_array_equal(fd.positions_m, own.positions_m)
    np.testing.assert_allclose(fd.pv_mpp_w, own.pv_mpp_w, rtol=1e-12, atol=0)
    assert own.pv_mpp_w.max() > 0.1
