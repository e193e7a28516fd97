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


# ---- machine-readable output ------------------------------------------------------------------
def test_check_json_is_one_document_with_the_verdict(capsys):
    # two days: under the default forest the first recorded day alone ends a little below its start
    rc = main(["check", DEFAULT, "--days", "2", "--json", "--set", "simulation.step_s=600"])
    doc = json.loads(capsys.readouterr().out)  # stdout is the document and nothing else
    assert rc == 0 and doc["passed"] is True and doc["command"] == "check"
    (entry,) = doc["scenarios"]
    assert entry["scenario"] == DEFAULT and entry["passed"] is True and 0 < entry["min_soc"] <= 1


def test_check_junit_marks_the_failing_scenario(tmp_path, capsys):
    import xml.etree.ElementTree as ET

    junit = tmp_path / "reports" / "energy.xml"
    rc = main(["check", DEFAULT, "--days", "1", "--min-soc", "0.99", "--junit", str(junit), "--json"])
    assert rc == 1 and json.loads(capsys.readouterr().out)["passed"] is False
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite.get("tests") == "1" and suite.get("failures") == "1"
    failure = suite.find("testcase").find("failure")
    assert "min SOC" in failure.get("message")


def test_compare_json_and_a_table_that_fits_80_columns(tmp_path, capsys, monkeypatch):
    from rich.console import Console

    import raccoonsim.cli.simulate as sim_cli

    out = tmp_path / "c"
    assert main(["compare", DEFAULT, "--days", "1", "--policies", "stationary,oracle", "--out", str(out),
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [p["policy"] for p in doc["policies"]] == ["stationary", "oracle"]
    assert doc["policies"][1]["oracle_fraction"] == pytest.approx(1.0)
    monkeypatch.setattr(sim_cli, "console", lambda stderr=False: Console(width=80, stderr=stderr, soft_wrap=True))
    assert main(["compare", DEFAULT, "--days", "1", "--policies", "stationary,oracle", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "…" not in text and "survived" in text
    table = text[:text.index("net = ")].splitlines()
    assert max(len(line) for line in table) <= 80 and "survived/" in text and "neutral" in text


def test_compare_runs_the_five_policies_by_default():
    import inspect

    import raccoonsim.cli.simulate as sim_cli
    from raccoonsim.control.registry import POLICIES

    default = inspect.signature(sim_cli.compare).parameters["policies"].default.default
    assert sorted(default.split(",")) == sorted(POLICIES)
    assert "shade_map" in default.split(",")


def test_size_json_is_one_document(capsys):
    rc = main(["size", DEFAULT, "--vary", "battery.capacity_ah", "--range", "0.5,4", "--tol", "2", "--days", "1",
               "--workers", "1", "--json", "--set", "simulation.step_s=600"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["command"] == "size" and doc["key"] == "battery.capacity_ah"
    assert doc["status"] in ("found", "lo_passes") and 0.5 <= doc["value"] <= 4


# ---- default output locations: one rule, and no silent overwrite by other settings -------------
def test_a_run_with_other_settings_gets_its_own_default_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    base = ["run", DEFAULT, "-q", "--no-plot"]
    assert main([*base, "--days", "0.5"]) == 0
    assert main([*base, "--days", "0.5", "--set", "policy.kind=stationary"]) == 0
    dirs = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert len(dirs) == 2 and all(d.startswith("crystal-cove-28d-") for d in dirs)
    assert any(d.startswith("crystal-cove-28d-stationary-") for d in dirs)
    policies = {json.loads((tmp_path / "out" / d / "summary.json").read_text())["policy"] for d in dirs}
    assert policies == {"paper_sts", "stationary"}
    out = capsys.readouterr().out
    assert "wrote out/crystal-cove-28d-stationary-" in out
    # the same settings again: the same folder (so --resume finds it), replaced
    assert main([*base, "--days", "0.5", "--set", "policy.kind=stationary"]) == 0
    assert len(list((tmp_path / "out").iterdir())) == 2


def test_the_default_folder_without_changes_is_the_stem():
    from raccoonsim.cli import defaults

    assert defaults.run_dir(Path("s/crystal-cove-28d.yaml"), "paper_sts", [], None) == Path("out/crystal-cove-28d")
    assert defaults.compare_dir(Path("s/x.yaml"), [], None) == Path("out/x-compare")
    assert defaults.run_dir(Path("x.yaml"), "oracle", ["a.b=1"], None) != defaults.run_dir(Path("x.yaml"), "oracle",
                                                                                           ["a.b=2"], None)


def test_plot_field_writes_under_out_like_every_other_command(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["plot", "field", DEFAULT, "--day", "2025-06-02", "--set", "simulation.step_s=600"]) == 0
    assert not list(tmp_path.glob("*.png"))  # nothing in the working directory
    (png,) = (tmp_path / "out").glob("crystal-cove-28d-*-field/field-2025-06-02.png")
    assert png.read_bytes()[:4] == b"\x89PNG"
