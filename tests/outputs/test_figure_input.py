"""report, plot control and plot field on bad paths and damaged run outputs: one line, exit 2."""

from __future__ import annotations

import shutil

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from raccoonsim.cli import main
from _util import one_line_error

DEFAULT = "scenarios/crystal-cove-28d.yaml"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig") / "run"
    assert main(["run", DEFAULT, "--out", str(out), "--days", "1", "-q", "--no-plot"]) == 0
    return out


def _copy(run_dir, tmp_path):
    dst = tmp_path / "run"
    shutil.copytree(run_dir, dst)
    return dst


@pytest.mark.parametrize("cmd", ["report", "control"])
def test_out_is_a_directory(run_dir, tmp_path, capsys, cmd):
    target = tmp_path / "adir"
    target.mkdir()
    argv = ["report", str(run_dir), "--out", str(target)] if cmd == "report" else \
        ["plot", "control", str(run_dir), "--out", str(target)]
    assert main(argv) == 2
    one_line_error(capsys.readouterr().err, str(target), "is a directory")
    assert list(target.iterdir()) == []


def test_report_out_in_a_missing_folder(run_dir, tmp_path, capsys):
    assert main(["report", str(run_dir), "--out", str(tmp_path / "no" / "r.html")]) == 2
    one_line_error(capsys.readouterr().err, "cannot write the report")


def test_plot_control_on_a_corrupt_events_file(run_dir, tmp_path, capsys):
    d = _copy(run_dir, tmp_path)
    (d / "events.parquet").write_bytes(b"not parquet at all")
    assert main(["plot", "control", str(d)]) == 2
    one_line_error(capsys.readouterr().err, "events.parquet", "not a readable run's events file")


def test_plot_control_on_events_without_metadata(run_dir, tmp_path, capsys):
    d = _copy(run_dir, tmp_path)
    table = pq.read_table(d / "events.parquet").replace_schema_metadata({})
    pq.write_table(table, d / "events.parquet")
    assert main(["plot", "control", str(d)]) == 2
    one_line_error(capsys.readouterr().err, "events.parquet", "no raccoonsim metadata")


def test_plot_control_on_events_without_their_columns(run_dir, tmp_path, capsys):
    d = _copy(run_dir, tmp_path)
    table = pq.read_table(d / "events.parquet")
    meta = table.schema.metadata
    pq.write_table(pa.table({"x": [1, 2]}).replace_schema_metadata(meta), d / "events.parquet")
    assert main(["plot", "control", str(d)]) == 2
    one_line_error(capsys.readouterr().err, "events.parquet", "not a run's events table")


def test_plot_control_unknown_image_format(run_dir, tmp_path, capsys):
    assert main(["plot", "control", str(run_dir), "-o", str(tmp_path / "c.nosuchformat")]) == 2
    one_line_error(capsys.readouterr().err, "cannot write the figure")


def test_plot_field_day_out_of_range(tmp_path, capsys):
    assert main(["plot", "field", DEFAULT, "--day", "1000-01-01", "-o", str(tmp_path / "f.png")]) == 2
    one_line_error(capsys.readouterr().err, "--day", "1900")
    assert not (tmp_path / "f.png").exists()
