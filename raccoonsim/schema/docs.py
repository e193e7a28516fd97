"""docs/scenario.md, generated from the schema: ``python -m raccoonsim.schema.docs > docs/scenario.md``."""

from __future__ import annotations

import sys
from typing import Any, Literal, get_args, get_origin

from .scenario import FAULT_KINDS, Scenario, field_model

def scenario_docs_markdown() -> str:
    """Markdown reference of every key, generated from the models (docs/scenario.md)."""
    lines = [
        "# Scenario reference",
        "",
        "Generated from `raccoonsim/schema/scenario.py` by `python -m raccoonsim.schema.docs > docs/scenario.md`;",
        "a test fails when the two differ. Every section is optional and every key has a default;",
        "unknown keys are errors. Any key can be overridden on the command line with",
        "`--set section.key=value` (the value is parsed as YAML and validated like the file).",
        "",
        "Sources: **paper** is the seed paper (RaccoonBot, Mendez-Flores et al.); **assumption** gives",
        "the reason for a value the paper does not state.",
        "",
    ]

    def rng(info: Any) -> str:
        parts = []
        for m in info.metadata:
            for attr, sym in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
                v = getattr(m, attr, None)
                if v is not None:
                    parts.append(f"{sym} {v:g}" if isinstance(v, (int, float)) else f"{sym} {v}")
        ann = info.annotation
        if get_origin(ann) is Literal:
            parts.append(" \\| ".join(f"`{a}`" for a in get_args(ann)))
        return ", ".join(parts) or "-"

    def default(info: Any) -> str:
        if info.is_required():  # a fault's `kind`: it has no default, it names the entry
            return "required"
        if info.default_factory is not None:
            v = info.default_factory()
            return "`[]`" if v == [] else f"`{v}`"
        v = info.default
        if isinstance(v, float):
            return f"`{v:.6g}`"
        return f"`{v}`"

    top = [(n, i) for n, i in Scenario.model_fields.items() if field_model(Scenario, n) is None]
    lines += ["## top level", "", "| key | meaning | unit | default | range | source |",
              "|---|---|---|---|---|---|"]
    for name, info in top:
        extra = info.json_schema_extra or {}
        lines.append(f"| `{name}` | {info.description} | {extra.get('unit', '-')} | {default(info)} | "
                     f"{rng(info)} | {extra.get('source', '-')} |")
    def section(prefix: str, sub: Any) -> None:
        lines.extend(["", f"## `{prefix}`", "", (sub.__doc__ or "").strip(), "",
                      "| key | meaning | unit | default | range | source |", "|---|---|---|---|---|---|"])
        nested = []
        for key, info in sub.model_fields.items():
            inner = field_model(sub, key)
            if inner is not None:
                nested.append((f"{prefix}.{key}", inner))
                lines.append(f"| `{prefix}.{key}` | {(inner.__doc__ or '').strip().splitlines()[0]} "
                             f"(section below) | - | - | - | - |")
                continue
            extra = info.json_schema_extra or {}
            meaning = info.description
            if meaning is None and key == "kind" and get_origin(info.annotation) is Literal:
                meaning = f"Which fault this entry is: `{get_args(info.annotation)[0]}`."
            lines.append(f"| `{prefix}.{key}` | {meaning or '-'} | {extra.get('unit', '-')} | "
                         f"{default(info)} | {rng(info)} | {extra.get('source', '-')} |")
        for name, inner in nested:
            section(name, inner)

    for name in Scenario.model_fields:
        sub = field_model(Scenario, name)
        if sub is not None:
            section(name, sub)
    for kind, cls in FAULT_KINDS.items():  # the entries of the `faults` list, one per kind
        section(f"faults[] kind: {kind}", cls)
    return "\n".join(line for line in lines) + "\n"


if __name__ == "__main__":
    sys.stdout.write(scenario_docs_markdown())
