"""docs/scenario.md reads as prose: no pydantic sentinel as a default, no "None" as a meaning."""

from __future__ import annotations

from raccoonsim.schema.docs import scenario_docs_markdown


def test_no_sentinel_or_missing_meaning_in_the_reference():
    text = scenario_docs_markdown()
    assert "PydanticUndefined" not in text
    rows = [line.split(" | ") for line in text.splitlines() if line.startswith("| `")]
    assert rows and all(row[1].strip() not in ("None", "") for row in rows), \
        [row[0] for row in rows if row[1].strip() in ("None", "")]


def test_a_fault_kind_is_required_and_explained():
    text = scenario_docs_markdown()
    assert "| `faults[] kind: motor_stall.kind` | Which fault this entry is: `motor_stall`. | - | required |" in text
