"""A plan too large to build (the oracle's or shade_map's day by dynamic programming: n x n
matrices and K n^2 transitions) is refused up front naming the step that sets it; it used to
end in a MemoryError after the field was built (a 6.7 GiB matrix for 0.001 m positions)."""

from __future__ import annotations

import pytest
from _util import one_line_error

from raccoonsim.cli import main

DEFAULT = "scenarios/crystal-cove-28d.yaml"


@pytest.mark.parametrize("sets, key", [
    (["policy.kind=oracle", "policy.oracle_position_step_m=0.001"], "policy.oracle_position_step_m"),
    (["policy.kind=oracle", "policy.oracle_epoch_s=0.001"], "policy.oracle_epoch_s"),
    (["policy.kind=shade_map", "policy.sweep_step_m=0.001"], "policy.sweep_step_m"),
])
def test_a_plan_too_large_is_refused_naming_its_step(sets, key, tmp_path, capsys):
    argv = ["run", DEFAULT, "--days", "1", "--out", str(tmp_path / "o"), "--no-plot"]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == 2
    one_line_error(capsys.readouterr().err, key, "plan")
    assert not (tmp_path / "o").exists()


def test_the_default_plans_are_not_refused():
    for kind in ("oracle", "shade_map"):
        assert main(["validate", DEFAULT, "--set", f"policy.kind={kind}"]) == 0
    assert main(["validate", DEFAULT, "--set", "policy.kind=oracle", "--set", "wire.length_m=1000",
                 "--set", "policy.oracle_position_step_m=1"]) == 0
