"""The shipped notebooks as a reader finds them: executed in order with their figures kept, every
cell with an id, each writing under ``out/notebooks/<name>/``, and the quick start on the public API only."""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import pytest

import raccoonsim

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def _nb(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def _code(nb: dict) -> list[str]:
    return ["".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_every_cell_has_an_id(path):
    nb = _nb(path)
    assert (nb["nbformat"], nb["nbformat_minor"]) >= (4, 5)
    ids = [c.get("id") for c in nb["cells"]]
    assert all(isinstance(i, str) and re.fullmatch(r"[A-Za-z0-9_-]{1,64}", i) for i in ids)
    assert len(set(ids)) == len(ids)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_committed_executed_in_order_with_figures_and_no_errors(path):
    cells = [c for c in _nb(path)["cells"] if c["cell_type"] == "code"]
    counts = [c.get("execution_count") for c in cells]
    assert counts == list(range(1, len(cells) + 1)), "execute it again: jupyter nbconvert --execute --inplace"
    outputs = [o for c in cells for o in c.get("outputs", [])]
    assert not [o for o in outputs if o["output_type"] == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs), "no figure shown"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_writes_under_one_output_folder(path):
    lines = [line for src in _code(_nb(path)) for line in src.splitlines() if line.startswith("OUT =")]
    assert lines == [f'OUT = Path(os.environ.get("RACCOONSIM_NOTEBOOK_OUT", ROOT / "out" / "notebooks")) '
                     f'/ "{path.stem}"']


def test_the_quick_start_uses_only_the_public_api():
    tree = ast.parse("\n".join(_code(_nb(ROOT / "notebooks" / "quickstart.ipynb"))))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert not (node.module or "").startswith("raccoonsim"), ast.unparse(node)
        elif isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
    assert "raccoonsim" in imported and not [n for n in imported if n.startswith("raccoonsim.")]
    used = {node.attr for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "raccoonsim"}
    assert used and used <= set(raccoonsim.__all__), used - set(raccoonsim.__all__)
    assert {"run", "report"} <= used
