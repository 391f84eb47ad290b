"""benchmarks/paraphrase_robustness.py: the reworded dataset, parity of the original rows with ``dme evaluate``,
and the bag of words' invariance to word order (the script's whole runs are in docs/results.md).

pytest tests/benchmarks/test_paraphrase_robustness.py
"""

from __future__ import annotations

import numpy as np
import pytest

from dme.evaluation.methods import method_factory
from dme.evaluation.protocol import ProtocolConfig
from dme.evaluation.run import evaluate
from dme.language import tokenize
from tests.benchmarks.conftest import load_benchmark
from tests.model.conftest import encoding_dtw, tiny_dataset

robustness = load_benchmark("paraphrase_robustness")


def test_reworded_dataset_keeps_everything_but_the_instructions() -> None:
    ds = tiny_dataset()
    out, changed = robustness.reworded_dataset(ds, "politeness", 0, ["<unk>"])
    assert [p.pair_id for p in out.pairs] == [p.pair_id for p in ds.pairs]
    assert out.demos is ds.demos and out.folds == ds.folds
    assert changed == len(ds.pairs)
    for a, b in zip(ds.pairs, out.pairs, strict=True):
        assert a.object_id == b.object_id and np.array_equal(a.grid, b.grid)
        assert set(tokenize(a.instruction.text)) < set(b.instruction.tokens)  # words added, none lost


def test_original_rows_are_dme_evaluate_and_rewording_is_applied() -> None:
    ds = tiny_dataset(n_objects=20)
    dtw = encoding_dtw(ds)
    report = robustness.synthetic_robustness(["lang-nn", "lang-grid-nn+mbr"], seed=0, ds=ds, dtw=dtw)
    ref = evaluate(ds, [method_factory("lang-nn"), method_factory("lang-grid-nn+mbr")], ProtocolConfig(), dtw, False)
    for name in ("lang-nn", "lang-grid-nn+mbr"):
        rows = report["methods"][name]
        assert rows["original"]["folds"] == pytest.approx([f.accuracy for f in ref.methods[name].folds])
        # the bag of words cannot see word order: the same picks, the same accuracy
        assert rows["word_order"]["hits"] == rows["original"]["hits"]
    # the motion word (push / pull / turn) carries the tiny data's trajectory; its synonyms are unknown words
    lang = report["methods"]["lang-nn"]
    assert lang["synonym"]["accuracy"] < lang["original"]["accuracy"] - 20
    assert report["n"] == len(lang["original"]["hits"]) == sum(f.n_test_pairs for f in ref.methods["lang-nn"].folds)


def test_table_has_one_row_per_kind_with_drops() -> None:
    m = {
        name: {v: {"accuracy": 50.0 if v == "original" else 40.0 + i} for i, v in enumerate(robustness.VARIANTS)}
        for name in ("a", "b")
    }
    text = robustness.table({"methods": m, "n": 10, "changed": dict.fromkeys(robustness.VARIANTS, 10)}, "a", "b")
    lines = text.splitlines()
    assert len(lines) == 2 + len(robustness.VARIANTS)
    assert lines[2].startswith("| original | 10 |  | 50.0 |  |")
    assert "| synonym | 10 | 10 | 41.0 | +9.0 | 41.0 | +9.0 |" in lines


def test_memoised_grid_similarities_are_the_same_values_and_follow_new_grids() -> None:
    from dme.segmentation.grid_features import segment_grid, sparse_grids
    from dme.segmentation.segment_database import SegmentDatabase

    rng = np.random.default_rng(0)
    clouds = [rng.normal(0, 0.02 + 0.01 * k, (300, 3)) for k in range(4)]
    db = SegmentDatabase.from_segments(clouds, [True] * 4, [(k, ("open", "the", "drawer")) for k in range(4)])
    g1 = sparse_grids([segment_grid(c) for c in clouds[:2]])
    g2 = sparse_grids([segment_grid(c) for c in clouds[2:]])
    want1, want2 = db.grid_similarities(g1), db.grid_similarities(g2)
    robustness.memoise_grid_similarities(db)
    got1 = db.grid_similarities(g1)
    assert db.grid_similarities(g1) is got1  # the same grids: not recomputed
    np.testing.assert_array_equal(got1, want1)
    np.testing.assert_array_equal(db.grid_similarities(g2), want2)  # new grids: recomputed


def test_scene_table_reports_accuracy_given_segmentation_and_same_choice() -> None:
    m = {
        lang: {
            v: {"accuracy_given_segmentation": 30.0 if v == "original" else 20.0, "same_choice": 100.0 - i}
            for i, v in enumerate(robustness.VARIANTS)
        }
        for lang in ("bow", "minilm")
    }
    lines = robustness.scene_table({"methods": m, "segmented": 7}).splitlines()
    assert len(lines) == 2 + len(robustness.VARIANTS)
    assert "| unseen_word | 7 | 20.0 | +10.0 | 20.0 | +10.0 | 94.0 | 94.0 |" in lines
