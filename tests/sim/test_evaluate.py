"""The success table of dme.sim.evaluate: Wilson intervals and per-row / per-part-kind counts."""

from __future__ import annotations

import pytest

from dme.sim.evaluate import summary, table_markdown, wilson


def test_wilson_matches_known_values() -> None:
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    assert wilson(0, 0) == (0.0, 1.0)


def _rec(row: str, kind: str, ok: bool, stage: str | None = None) -> dict:
    return {"row": row, "part_kind": kind, "success": ok, "failure_stage": stage, "wall_s": 1.0}


def test_summary_counts_rows_kinds_and_stages() -> None:
    recs = [_rec("a", "drawer", True), _rec("a", "knob", False, "slip"), _rec("b", "drawer", False, "wrong segment")]
    s = summary(recs)
    assert s["rows"]["a"]["n"] == 2 and s["rows"]["a"]["success"] == 1
    assert s["by_part_kind"]["a"]["knob"]["success"] == 0
    assert s["by_part_kind"]["b"]["knob"]["n"] == 0
    assert s["failure_stages"]["b"]["wrong segment"] == 1 and s["failure_stages"]["a"]["slip"] == 1
    table = table_markdown(s)
    assert "| a | 1/2 = 0.50" in table and "| b | 0/1 = 0.00" in table
