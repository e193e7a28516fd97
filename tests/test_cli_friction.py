"""The command line's rough edges a new user met: help, verbosity, machine-readable output,
default output folders, tables at 80 columns."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from raccoonsim.cli import main

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = str(ROOT / "scenarios" / "crystal-cove-28d.yaml")


@pytest.mark.parametrize("command", [[], ["run"], ["check"], ["compare"], ["size"], ["sweep"], ["plot", "field"],
                                     ["plot", "control"], ["report"], ["validate"]])
def test_help_shows_readable_metavars(command, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "120")
    assert main([*command, "--help"]) == 0
    text = capsys.readouterr().out
    for bad in ("<bool>", "<list[", "{scenario", "{SCENARIO", "<float>", "<int>", "<text>", "<path>"):
        assert bad not in text, (bad, text)


def test_run_help_names_values_as_the_readme_does(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "120")
    assert main(["run", "--help"]) == 0
    text = capsys.readouterr().out
    assert "Usage: raccoonsim run [OPTIONS] SCENARIO" in text and "KEY=VALUE" in text


def test_verbose_says_what_it_reads_and_what_the_caches_do(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path / "cache"))
    args = ["run", DEFAULT, "--days", "0.6", "-q", "--no-plot", "--set", "simulation.step_s=600"]
    assert main(["-v", *args, "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "reading the scenario" in err and "not cached, computing it" in err and "saved to the cache" in err
    assert main(["--verbose", *args, "--out", str(tmp_path / "b")]) == 0
    assert "cache hit" in capsys.readouterr().err
    assert main([*args, "--out", str(tmp_path / "c")]) == 0
    assert "raccoonsim:" not in capsys.readouterr().err  # quiet without -v
