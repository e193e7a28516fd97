"""What a new user met: each bug through the command line or the API, where the user meets it."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml

from raccoonsim.cli import main

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = str(ROOT / "scenarios" / "crystal-cove-28d.yaml")
GREENSBORO = str(ROOT / "scenarios" / "greensboro-deciduous-year.yaml")


# ---- canopy.leaf_area_index: the resolved scenario must load again ----------------------------
def test_compare_runs_a_scenario_with_a_leaf_area_index(tmp_path, capsys):
    assert main(["compare", GREENSBORO, "--days", "1", "--policies", "stationary", "--out", str(tmp_path / "c")]) == 0


def test_the_resolved_scenario_in_summary_json_validates_as_yaml(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", DEFAULT, "--days", "1", "-q", "--no-plot", "--out", str(out),
                 "--set", "canopy.leaf_area_index=2.5"]) == 0
    resolved = json.loads((out / "summary.json").read_text())["provenance"]["scenario"]
    back = tmp_path / "back.yaml"
    back.write_text(yaml.safe_dump(resolved))
    assert main(["validate", str(back)]) == 0
