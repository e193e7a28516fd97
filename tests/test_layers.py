"""The package's layers: imports point down only, never in a circle, and no module reads another's
private names.

The import graph is read from the source as text (every ``import``, at module level or inside a
function), so a lazy import counts as much as a top-level one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "raccoonsim"

#: the layers, bottom first; a module may import from its own layer or any layer below it
LAYERS = [
    {"raccoonsim._version", "raccoonsim.errors", "raccoonsim.cache"},
    {"raccoonsim.schema"},
    {"raccoonsim.hardware"},
    {"raccoonsim.environment"},
    {"raccoonsim.config"},
    {"raccoonsim.control"},
    {"raccoonsim.power"},
    {"raccoonsim.outputs"},
    {"raccoonsim.sim"},
    {"raccoonsim.batch"},
    {"raccoonsim", "raccoonsim.cli", "raccoonsim.__main__"},
]



def _private(name: str) -> bool:
    """``_name`` is private; ``__dunder__`` names are Python's, not a module's."""
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _modules() -> dict[str, Path]:
    mods = {}
    for f in PKG.rglob("*.py"):
        parts = ["raccoonsim", *f.relative_to(PKG).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = f
    return mods


def _layer(mod: str) -> int:
    best, depth = None, -1
    for i, members in enumerate(LAYERS):
        for m in members:
            if (mod == m or mod.startswith(m + ".")) and m.count(".") > depth:
                best, depth = i, m.count(".")
    assert best is not None, f"{mod} is in no layer: add it to LAYERS"
    return best


def _resolve(mod: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    base = base[: len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _graph():
    mods = _modules()
    edges: dict[str, set[str]] = {m: set() for m in mods}
    private: list[str] = []
    for m, f in mods.items():
        tree = ast.parse(f.read_text())
        aliases: dict[str, str] = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                full = _resolve(m, f.name == "__init__.py", node)
                if not full.startswith("raccoonsim"):
                    continue
                for a in node.names:
                    cand = f"{full}.{a.name}"
                    target = cand if cand in mods else full
                    if target != m and target in mods:
                        edges[m].add(target)
                    if cand in mods:
                        aliases[a.asname or a.name] = cand
                    elif _private(a.name) and target != m:
                        private.append(f"{m} imports {full}.{a.name}")
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("raccoonsim") and a.name in mods and a.name != m:
                        edges[m].add(a.name)
                        if a.asname:
                            aliases[a.asname] = a.name
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and _private(node.attr):
                v = node.value
                if isinstance(v, ast.Name) and v.id in aliases:
                    private.append(f"{m} reads {aliases[v.id]}.{node.attr}")
                elif not (isinstance(v, ast.Name) and v.id in ("self", "cls")):
                    # obj._name on anything but self/cls: another object's private attribute
                    private.append(f"{m}:{node.lineno} reads .{node.attr} of {ast.unparse(v)}")
    return edges, private


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in edges:
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    edges, _ = _graph()
    assert _cycles(edges) == []


def test_imports_point_down_the_layers():
    edges, _ = _graph()
    upward = [f"{m} -> {t}" for m, ts in edges.items() for t in ts
              if _layer(t) > _layer(m) and not (m == "raccoonsim" or t == "raccoonsim" and m == "raccoonsim.__main__")]
    assert upward == []


def test_no_private_names_read_across_modules():
    _, private = _graph()
    assert private == []


def test_the_check_sees_a_circle_an_upward_import_and_a_private_read(tmp_path, monkeypatch):
    """The checks above fail on code that breaks them (a module pair written for the purpose)."""
    pkg = tmp_path / "raccoonsim"
    (pkg / "schema").mkdir(parents=True)
    (pkg / "sim").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "schema" / "__init__.py").write_text("")
    (pkg / "sim" / "__init__.py").write_text("")
    (pkg / "schema" / "a.py").write_text("def f():\n    from ..sim import b\n    return b._hidden\n")
    (pkg / "sim" / "b.py").write_text("from ..schema import a\n_hidden = 1\n")
    monkeypatch.setattr(__import__(__name__), "PKG", pkg)
    edges, private = _graph()
    assert _cycles(edges) == [["raccoonsim.schema.a", "raccoonsim.sim.b"]]
    assert _layer("raccoonsim.sim.b") > _layer("raccoonsim.schema.a")
    assert private == ["raccoonsim.schema.a reads raccoonsim.sim.b._hidden"]


@pytest.mark.parametrize("mod", sorted(_modules()))
def test_every_module_has_a_layer(mod):
    _layer(mod)
