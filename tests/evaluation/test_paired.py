"""McNemar's exact test of two methods on the same test pairs, against a hand-written binomial sum.

pytest tests/evaluation/test_paired.py
"""

from __future__ import annotations

from math import comb

import pytest

from dme.evaluation.paired import default_comparisons, holm, markdown_section, paired_test
from dme.evaluation.run import FoldResult, MethodResult


def _method(name: str, dtw: list[float], accuracy: float = 50.0) -> MethodResult:
    fold = FoldResult(1, len(dtw), 0.0, accuracy, 0.0, [0.0], 0.0, 0.0)
    preds = [{"fold": 1 + i % 2, "pair_id": i, "dtw_mt": d} for i, d in enumerate(dtw)]
    return MethodResult(name, [fold], preds)


def _reference_p(k: int, n: int) -> float:
    """Two-sided exact binomial p at 1/2: twice the smaller tail, capped at 1."""
    tail = sum(comb(n, i) for i in range(min(k, n - k) + 1)) / 2**n
    return min(1.0, 2 * tail)


@pytest.mark.parametrize(("only_a", "only_b", "both", "neither"), [(12, 25, 126, 83), (5, 5, 10, 0), (0, 7, 3, 1)])
def test_counts_and_p_value_match_the_binomial_reference(only_a: int, only_b: int, both: int, neither: int) -> None:
    a = [5.0] * only_a + [15.0] * only_b + [2.0] * both + [30.0] * neither
    b = [15.0] * only_a + [5.0] * only_b + [9.9] * both + [10.0] * neither  # 10.0 is not a success (< 10)
    t = paired_test(_method("a", a), _method("b", b))
    assert (t.pairs, t.only_first, t.only_second) == (len(a), only_a, only_b)
    assert (t.first_successes, t.second_successes) == (only_a + both, only_b + both)
    assert t.p_value == pytest.approx(_reference_p(only_a, only_a + only_b), rel=1e-9)


def test_identical_methods_and_partial_overlap() -> None:
    m = _method("m", [1.0, 20.0, 3.0])
    assert paired_test(m, m).p_value == 1.0 and paired_test(m, m).only_first == 0
    short = MethodResult("s", m.folds, m.predictions[:2])
    assert paired_test(m, short).pairs == 2  # only the pairs both methods predicted


def test_default_comparisons_use_the_strongest_baseline_and_the_full_model() -> None:
    methods = {
        "lang-nn": _method("lang-nn", [5.0, 20.0, 20.0], accuracy=30.0),
        "lang-grid-nn": _method("lang-grid-nn", [5.0, 5.0, 20.0], accuracy=60.0),
        "chance": _method("chance", [20.0, 20.0, 20.0]),
        "dme": _method("dme", [5.0, 5.0, 5.0]),
        "dme-lmnn": _method("dme-lmnn", [20.0, 5.0, 5.0]),
    }
    rows = [(t.first, t.second) for t in default_comparisons(methods)]
    assert rows == [("dme-lmnn", "lang-grid-nn"), ("dme", "lang-grid-nn"), ("dme", "dme-lmnn")]
    assert "McNemar" in markdown_section(default_comparisons(methods))


def test_holm_adjustment_against_hand_computed_values() -> None:
    # sorted 0.01, 0.02, 0.04, 0.5 → ×4, ×3, ×2, ×1 = 0.04, 0.06, 0.08, 0.5 (monotone already)
    assert holm([0.04, 0.5, 0.01, 0.02]) == pytest.approx([0.08, 0.5, 0.04, 0.06])
    # sorted 0.01, 0.03, 0.045 → 0.03, 0.06, 0.045 → the running max makes the last 0.06 (monotone)
    assert holm([0.01, 0.045, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.9, 0.8]) == pytest.approx([1.0, 1.0])


def test_mbr_rows_are_compared_among_themselves_and_with_the_paper_decoding() -> None:
    methods = {
        "lang-grid-nn": _method("lang-grid-nn", [5.0, 5.0, 20.0], accuracy=60.0),
        "lang-grid-nn+mbr": _method("lang-grid-nn+mbr", [5.0, 5.0, 5.0], accuracy=90.0),
        "dme": _method("dme", [5.0, 5.0, 5.0]),
        "dme+mbr": _method("dme+mbr", [5.0, 20.0, 5.0]),
        "dme-lmnn+mbr": _method("dme-lmnn+mbr", [20.0, 5.0, 5.0]),
    }
    rows = [(t.first, t.second) for t in default_comparisons(methods)]
    assert rows == [
        ("dme", "lang-grid-nn"),
        ("dme-lmnn+mbr", "lang-grid-nn+mbr"),
        ("dme+mbr", "lang-grid-nn+mbr"),
        ("dme+mbr", "dme-lmnn+mbr"),
        ("dme+mbr", "dme"),
    ]


def test_a_row_with_settings_is_compared_with_its_method_and_the_baseline_of_its_decoding() -> None:
    methods = {
        "lang-grid-nn": _method("lang-grid-nn", [5.0, 5.0, 20.0], accuracy=60.0),
        "lang-grid-nn+mbr": _method("lang-grid-nn+mbr", [5.0, 5.0, 5.0], accuracy=90.0),
        "dme+mbr": _method("dme+mbr", [5.0, 20.0, 5.0]),
        "dme+mbr train.pc_features=coarse": _method("dme+mbr train.pc_features=coarse", [20.0, 20.0, 5.0]),
        "dme train.t_s=5": _method("dme train.t_s=5", [5.0, 20.0, 20.0]),  # no plain "dme" row: baseline only
    }
    rows = [(t.first, t.second) for t in default_comparisons(methods)]
    assert rows == [
        ("dme+mbr", "lang-grid-nn+mbr"),
        ("dme train.t_s=5", "lang-grid-nn"),
        ("dme+mbr train.pc_features=coarse", "dme+mbr"),
        ("dme+mbr train.pc_features=coarse", "lang-grid-nn+mbr"),
    ]
    coarse = default_comparisons(methods)[2]
    assert (coarse.only_first, coarse.only_second) == (0, 1)


def test_a_baseline_row_with_settings_is_compared_once_when_its_base_is_the_best_baseline() -> None:
    methods = {
        "lang-nn": _method("lang-nn", [5.0, 5.0, 20.0], accuracy=60.0),
        "grid-nn": _method("grid-nn", [20.0, 5.0, 20.0], accuracy=30.0),
        "lang-nn model.language=minilm": _method("lang-nn model.language=minilm", [5.0, 20.0, 20.0]),
    }
    rows = [(t.first, t.second) for t in default_comparisons(methods)]
    assert rows == [("lang-nn model.language=minilm", "lang-nn")]
