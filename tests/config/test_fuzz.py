"""Bad input, fuzzed: mutated shipped scenarios either run or fail as one line, exit 2.

Each example takes one of the shipped scenarios (made short: a 0.04-day run from late
morning, set in the YAML itself), applies one to three mutations to it — a wrong type, a
non-finite, negative, tiny or huge number, a list or a mapping where a scalar goes, a deeply
nested value, a missing key or section, an unknown key, a section replaced by a scalar — and
sometimes breaks the YAML text itself (truncated, a stray character, a tab, an empty or
non-UTF-8 file, nesting deeper than the parser's stack, an alias bomb), then runs
``raccoonsim run`` on it. Every case must either run to the end (exit 0, ``DIR/`` complete,
no ``DIR.partial/``, a summary of finite numbers) or exit 2 with exactly one line on stderr
that names the file and the key (for a YAML syntax error, the file and the line), no
traceback, and neither ``DIR/`` nor ``DIR.partial/`` left behind. Where a single mutation can
only be wrong (NaN, infinity, a boolean, a mapping, deep nesting, an unknown key), the line
must blame exactly that key. Some mutations arrive through ``--set`` instead of the file.

Most cases go through ``main(argv)`` in-process; a few through a real ``raccoonsim run``
subprocess. ``derandomize=True`` and no example database: CI sees the same cases every time.
A last, systematic test gives every key of the schema each value no key accepts.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from raccoonsim.cli import main
from raccoonsim.schema.scenario import Scenario, field_model

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "scenarios").glob("*.yaml"))

# ---- the schema's key paths (for choosing what to mutate and for reading error lines) -----


def _paths(model=Scenario, prefix=""):
    from typing import get_origin

    for name in model.model_fields:
        sub = field_model(model, name)
        if get_origin(model.model_fields[name].annotation) is list:
            sub = None  # a list of sections (mission.stations): a key, its entries mutated whole
        if sub is None:
            yield prefix + name, False
        else:
            yield prefix + name, True
            yield from _paths(sub, f"{prefix}{name}.")


LEAVES = sorted(p for p, section in _paths() if not section)
SECTIONS = sorted(p for p, section in _paths() if section)
SCHEMA_PATHS = set(LEAVES) | set(SECTIONS)


def _short(path: Path) -> dict[str, Any]:
    """A shipped scenario as data, cut to a 0.04-day run from 11:00 so an accepted case is quick."""
    data = yaml.safe_load(path.read_text())
    sim = data.setdefault("simulation", {})
    sim["start"] = f"{str(sim.get('start', '2025-06-01'))[:10]}T11:00:00"
    sim["duration_days"] = 0.04
    canopy = data.get("canopy", {})
    if canopy.get("path"):  # the case is written elsewhere: keep the raster the scenario names
        canopy["path"] = str((path.parent / canopy["path"]).resolve())
    return data


BASES = {p.stem: _short(p) for p in SHIPPED}

# ---- values -----------------------------------------------------------------------------
NON_FINITE = [math.nan, math.inf, -math.inf]
NUMBERS = [1e308, -1e308, -1.0, -1e-300, 0, -0.0, 1e-300, 10**30, -(10**30), 2**63, 0.5, 3]
WRONG = ["", "abc", "nan", "-inf", "1e3", "2025-13-45", "America", "\x00", "é", "x" * 5000, None, [], [0.5, 2.0],
         [[1.0]], ["a"], [0.5] * 20_000]
MAPPINGS = [{}, {"a": 1}, {"capacity_ah": 2}]
BOOLS = [True, False]


def _nested(depth: int, kind: str) -> str:
    """A placeholder, replaced in the YAML text by a value nested ``depth`` deep (PyYAML cannot dump it)."""
    return f"NESTED-{kind}-{depth}"


def _unnest(text: str) -> str:
    def deep(m: re.Match) -> str:
        kind, depth = m.group(1), int(m.group(2))
        return "[" * depth + "1.0" + "]" * depth if kind == "list" else "{a: " * depth + "1.0" + "}" * depth

    return re.sub(r"NESTED-(list|dict)-(\d+)", deep, text)


# A mutation is a tuple; ``oracle`` says what the outcome must be: "reject" (exit 2 naming
# exactly ``key``) or "either" (run, or exit 2 naming the file and some key).
set_bad = st.tuples(st.just("set"), st.sampled_from(LEAVES),
                    st.sampled_from(NON_FINITE + MAPPINGS + BOOLS).map(lambda v: (v, "reject")))
set_any = st.tuples(st.just("set"), st.sampled_from(LEAVES),
                    st.sampled_from(NUMBERS + WRONG).map(lambda v: (v, "either")))
set_nested = st.tuples(st.just("set"), st.sampled_from(LEAVES),
                       st.tuples(st.sampled_from([3, 60, 3000]), st.sampled_from(["list", "dict"]))
                       .map(lambda dk: (_nested(dk[0], dk[1]), "reject")))
delete = st.tuples(st.just("delete"), st.sampled_from(LEAVES + SECTIONS), st.just((None, "either")))
unknown = st.tuples(st.just("unknown"), st.sampled_from([""] + SECTIONS),
                    st.sampled_from(["colour", "lenght_m", "x", "capacity_AH", "1", "é"]).map(lambda n: (n, "reject")))
section_scalar = st.tuples(st.just("section"), st.sampled_from(SECTIONS),
                           st.sampled_from([1.0, "abc", [1, 2], math.nan, True]).map(lambda v: (v, "reject")))
scale = st.tuples(st.just("scale"), st.sampled_from(LEAVES),
                  st.sampled_from([0, 0.5, 0.9, 1.1, 2, -1, 1e-6]).map(lambda f: (f, "either")))
MUTATION = st.one_of(scale, scale, scale, delete, set_bad, set_any, set_nested, unknown, section_scalar)


def _scaled(v: Any, factor: float) -> Any:
    if isinstance(v, list):
        return [_scaled(x, factor) for x in v]
    return v * factor if isinstance(v, (int, float)) and not isinstance(v, bool) else v


def _apply(data: dict[str, Any], mutation: tuple) -> str | None:
    """Apply one mutation in place; return the key it must be blamed on, if it must be rejected."""
    kind, path, (value, oracle) = mutation
    parts = [p for p in path.split(".") if p]
    node = data
    for part in parts[:-1]:
        child = node.get(part)
        if not isinstance(child, dict):
            if kind == "delete":
                return None  # nothing there to delete
            child = node[part] = {}
        node = child
    if kind == "unknown":
        if parts:
            target = node.get(parts[-1])
            if not isinstance(target, dict):
                target = node[parts[-1]] = {}
            node = target
        node[value] = 1.0
        return ".".join(parts + [value])
    if kind == "delete":
        node.pop(parts[-1], None)
        return None
    if kind == "scale":  # a number of the scenario's own, made smaller, larger or negative
        if parts[-1] in node:
            node[parts[-1]] = _scaled(node[parts[-1]], value)
        return None
    node[parts[-1]] = value
    return path if oracle == "reject" else None


class _Dumper(yaml.SafeDumper):
    """Block mappings and flow lists, as the shipped scenarios are written."""


_Dumper.add_representer(list, lambda d, v: d.represent_sequence("tag:yaml.org,2002:seq", v, flow_style=True))


def _dump(data: Any) -> str:
    return _unnest(yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False, width=10**9,
                             allow_unicode=True))


def _flow(value: Any) -> str:
    """A value as one line of YAML, for ``--set key=value``."""
    text = yaml.safe_dump(value, default_flow_style=True, width=10**9, allow_unicode=True).strip()
    return _unnest(text[:-4].strip() if text.endswith("\n...") else text)


# ---- text-level damage --------------------------------------------------------------------
def _alias_bomb(levels: int) -> str:
    """A flow list of 9**levels references to one short list, in a few hundred bytes."""
    if levels == 0:
        return "&a0 [x, x, x, x, x, x, x, x, x]"
    return f"&a{levels} [{_alias_bomb(levels - 1)}, " + ", ".join([f"*a{levels - 1}"] * 8) + "]"


def _with_value(text: str, at: float, value: str) -> str:
    """``text`` with the value of one of its keys (picked by ``at``) replaced by ``value``."""
    lines = text.splitlines(keepends=True)
    leaves = [i for i, ln in enumerate(lines) if re.match(r"^ +\w+: \S", ln)]
    i = leaves[min(int(at * len(leaves)), len(leaves) - 1)]
    key = lines[i].split(":", 1)[0]
    return "".join(lines[:i] + [f"{key}: {value}\n"] + lines[i + 1:])


def _damage(text: str, how: str, at: float) -> bytes:
    pos = int(at * len(text))
    lines = text.splitlines(keepends=True)
    line = min(int(at * len(lines)), len(lines) - 1)
    if how == "truncate":
        return text[:pos].encode()
    if how.startswith("insert:"):
        return (text[:pos] + how[len("insert:"):] + text[pos:]).encode()
    if how == "repeat_line":  # a key given twice
        return "".join(lines[:line + 1] + [lines[line]] + lines[line + 1:]).encode()
    if how == "drop_line":
        return "".join(lines[:line] + lines[line + 1:]).encode()
    if how == "tab":
        return "".join(lines[:line] + ["\t" + lines[line]] + lines[line + 1:]).encode()
    if how == "dedent":
        return "".join(lines[:line] + [lines[line].lstrip()] + lines[line + 1:]).encode()
    if how == "bom":
        return b"\xef\xbb\xbf" + text.encode()
    if how == "latin1":
        return text.encode() + "name: caf\xe9\n".encode("latin-1")
    if how == "deep_flow":  # deeper than Python's stack
        return _with_value(text, at, "[" * 5000 + "]" * 5000).encode()
    if how == "deep_block":
        return (text + "".join("  " * i + f"k{i}:\n" for i in range(3000)) + "  " * 3000 + "1\n").encode()
    if how == "bomb":  # ~4.8e6 references to one short list: the error must not print them
        return _with_value(text, at, _alias_bomb(7)).encode()
    if how == "two_documents":
        return (text + "---\n" + text).encode()
    raise AssertionError(how)


WHOLE_FILES = [b"", b"   \n\n", b"# only a comment\n", b"~\n", b"[]\n", b"42\n", b"- battery\n", b"\x00\x01",
               b"a: b: c\n", b"battery: [1, 2\n", b"{\n", b"'\n", b"battery:\n capacity_ah: 2\n  v_max: 8\n",
               b"\xff\xfe\x00\x00", b"!!python/object:os.system ls\n", b"battery: !!binary AAAA\n"]
DAMAGE = st.one_of(
    st.tuples(st.sampled_from(["truncate", "drop_line", "repeat_line", "tab", "dedent", "insert:[", "insert:]", "insert:{",
                               "insert::", "insert:'", "insert:\"", "insert:&", "insert:*", "insert:!", "insert:%",
                               "insert:\n  - ", "insert:\t", "insert:\x07", "bom", "latin1", "deep_flow", "deep_block",
                               "bomb", "two_documents"]),
              st.floats(0, 1, allow_nan=False)),
    st.sampled_from(WHOLE_FILES).map(lambda b: ("whole", b)),
)

FILE_MESSAGES = ("the file is empty", "a scenario must be a YAML mapping of sections", "cannot read")


def _leaves_of(data: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k, v in data.items():
        if isinstance(v, dict):
            out += _leaves_of(v, f"{prefix}{k}.")
        else:
            out.append(prefix + k)
    return out


@st.composite
def cases(draw):
    """(scenario stem, file bytes, --set arguments, key that must be blamed or None, text damage)."""
    stem = draw(st.sampled_from(sorted(BASES)))
    data = json.loads(json.dumps(BASES[stem]))
    mode = draw(st.sampled_from(["plausible", "plausible", "bad", "bad", "set", "text"]))
    if mode == "plausible":  # numbers of the scenario's own, scaled; keys dropped: often still valid
        present = sorted(set(_leaves_of(data)) - {"simulation.duration_days", "simulation.start"})
        mutation = st.one_of(st.tuples(st.just("scale"), st.sampled_from(present), scale.map(lambda t: t[2])),
                             delete)
    elif mode == "set":
        mutation = st.one_of(set_bad, set_any, set_nested, scale.map(lambda t: ("set", t[1], (t[2][0], "either"))))
    else:
        mutation = MUTATION
    mutations = draw(st.lists(mutation, min_size=1, max_size=1 if mode == "text" else 3))
    if mode == "set":
        blame = [m[1] if m[2][1] == "reject" else None for m in mutations]
        sets = [f"{m[1]}={_flow(m[2][0])}" for m in mutations]
        text = _dump(data)
    else:
        blame = [_apply(data, m) for m in mutations]
        sets = []
        text = _dump(data)
    must_blame = blame[0] if len(mutations) == 1 else None
    damage = draw(DAMAGE) if mode == "text" else None
    if damage is None:
        content = text.encode()
    elif damage[0] == "whole":
        content, must_blame = damage[1], None
    else:
        content, must_blame = _damage(text, *damage), None
    return stem, content, sets, must_blame, damage


def _check_error_line(err: str, path: Path, must_blame: str | None, via_set: bool) -> None:
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err[:2000]
    line = lines[0]
    assert len(line) < 1000, line[:2000]
    sources = [f"error: {path} (from --set): ", "error: --set: "] if via_set else []
    sources.append(f"error: {path}: ")
    head = next((s for s in sources if line.startswith(s)), None)
    assert head is not None, (line, sources)
    rest = line[len(head):]
    if rest.startswith("invalid YAML"):
        assert re.match(r"invalid YAML at line \d+, column \d+: ", rest), line
        return
    if any(rest.startswith(m) for m in FILE_MESSAGES):
        assert must_blame is None, line
        return
    key, sep, message = rest.partition(": ")
    assert sep and key and message, line
    if must_blame is not None:
        assert key == must_blame or key.startswith(must_blame + "."), (must_blame, line)
    elif not message.startswith("unknown key"):  # a key of the schema, perhaps with a list index
        assert any(key == p or key.startswith(p + ".") for p in SCHEMA_PATHS), line


@contextlib.contextmanager
def _time_limit(seconds: int):
    """A case that hangs fails (and names itself) instead of stalling CI."""

    def fire(signum, frame):
        raise TimeoutError(f"a fuzzed case ran longer than {seconds} s")

    old = signal.signal(signal.SIGALRM, fire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _all_finite(obj: Any) -> bool:
    if isinstance(obj, float):
        return math.isfinite(obj)
    if isinstance(obj, dict):
        return all(_all_finite(v) for k, v in obj.items() if k != "provenance")
    if isinstance(obj, list):
        return all(_all_finite(v) for v in obj)
    return True


def _check_outcome(rc: int, err: str, path: Path, out: Path, must_blame: str | None, sets: list[str]) -> str:
    """Ran to the end, or one line naming the file and the key; never a partial output."""
    assert not out.with_name(out.name + ".partial").exists(), (rc, err)
    if rc == 0:
        assert must_blame is None, f"accepted a case that must be rejected at {must_blame}"
        assert err.strip() == "", err
        summary = json.loads((out / "summary.json").read_text())
        assert summary["complete"] is True
        assert _all_finite(summary), summary
        return "ran"
    assert rc == 2, (rc, err[:2000])
    assert not out.exists()
    _check_error_line(err, path, must_blame, via_set=bool(sets))
    return "rejected"


def _argv(path: Path, out: Path, sets: list[str]) -> list[str]:
    argv = ["run", str(path), "--out", str(out), "-q", "--no-plot"]
    for s in sets:
        argv += ["--set", s]
    return argv


FUZZ = settings(max_examples=120, deadline=None, derandomize=True, database=None, print_blob=False,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                       HealthCheck.data_too_large, HealthCheck.large_base_example])


@FUZZ
@given(case=cases())
def test_mutated_scenarios_run_or_fail_as_one_line(case, capsys):
    stem, content, sets, must_blame, damage = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{stem}.yaml"
        path.write_bytes(content)
        out = Path(tmp) / "out"
        capsys.readouterr()
        with _time_limit(60):
            rc = main(_argv(path, out, sets))
        _, err = capsys.readouterr()
        outcome = _check_outcome(rc, err, path, out, must_blame, sets)
        event(outcome + (" damaged text" if damage else "") + (" via --set" if sets else ""))


def _file_case(stem: str, mutation: tuple | None = None, damage: tuple | None = None):
    data = json.loads(json.dumps(BASES[stem]))
    blame = _apply(data, mutation) if mutation else None
    text = _dump(data)
    return (_damage(text, *damage) if damage else text.encode()), [], None if damage else blame


SUBPROCESS_CASES = {
    "nan": _file_case("crystal-cove-28d", ("set", "battery.capacity_ah", (math.nan, "reject"))),
    "nested_too_deep": _file_case("greensboro-deciduous-year", damage=("deep_flow", 0.0)),
    "bad_character": _file_case("crystal-cove-clouds-28d", damage=("insert:\x07", 0.5)),
    "boolean_via_set": (_dump(BASES["crystal-cove-28d"]).encode(), ["sensor.pga_gain=yes"], "sensor.pga_gain"),
    "runs": _file_case("crystal-cove-clouds-28d", ("scale", "policy.drop_fraction", (0.5, "either"))),
}


@pytest.mark.parametrize("name", sorted(SUBPROCESS_CASES))
def test_mutated_scenarios_through_a_real_process(name, tmp_path):
    """The same checks on a real ``raccoonsim run`` process: its exit code and its whole stderr."""
    content, sets, must_blame = SUBPROCESS_CASES[name]
    path = tmp_path / f"{name}.yaml"
    path.write_bytes(content)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", "from raccoonsim.cli import entry; entry()", *_argv(path, out, sets)],
                          capture_output=True, text=True, timeout=300, env=env, check=False)
    outcome = _check_outcome(proc.returncode, proc.stderr, path, out, must_blame, sets)
    assert outcome == ("ran" if name == "runs" else "rejected")


# ---- every key, systematically: the values no key accepts -------------------------------------
NEVER_VALID = {"nan": math.nan, "boolean": True, "mapping": {"a": 1.0}}


@pytest.mark.parametrize("value", sorted(NEVER_VALID))
def test_every_key_refuses_what_no_key_accepts(value, tmp_path, capsys):
    """No key takes a non-finite number, a boolean or a mapping: each is refused, blamed on that key,
    on every key of the schema (in the shipped scenario that uses the most sections)."""
    for leaf in LEAVES:
        data = json.loads(json.dumps(BASES["greensboro-deciduous-year"]))
        blame = _apply(data, ("set", leaf, (NEVER_VALID[value], "reject")))
        path = tmp_path / "case.yaml"
        path.write_text(_dump(data))
        out = tmp_path / "out"
        capsys.readouterr()
        rc = main(_argv(path, out, []))
        assert _check_outcome(rc, capsys.readouterr().err, path, out, blame, []) == "rejected", leaf
