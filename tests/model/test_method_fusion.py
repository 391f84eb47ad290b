"""``train.lang_fusion`` in DMEMethod: the weight chosen on the validation pairs, and the fused prediction.

pytest tests/model/test_method_fusion.py
"""

from __future__ import annotations

import numpy as np
import pytest

from dme.evaluation.fusion import AUTO_WEIGHTS, fuse
from dme.evaluation.protocol import FoldSplit


def test_auto_chooses_the_best_weight_on_the_validation_pairs(tiny_split: FoldSplit) -> None:
    from dme.model.method import make_method

    split = tiny_split
    assert split.val_pairs and split.test_pairs
    m = make_method("dme", eval_every=0, max_epochs=1, pretrain="none", progress=False, **{"train.lang_fusion": "auto"})
    m.fit(split)
    assert m.fusion_weight in AUTO_WEIGHTS and m.chosen_settings() == {"train.lang_fusion": m.fusion_weight}
    s = m.scores(split, split.val_pairs)
    lang = m.language_similarities(split, split.val_pairs)
    pool = np.asarray(split.pool)
    # the reference: best accuracy, then the lower mean DTW-MT, then the smaller weight
    keys = []
    for w in AUTO_WEIGHTS:
        d = split.dtw[split.val_targets, pool[fuse(s, lang, w).argmax(1)]]
        keys.append((-float(np.mean(d < 10.0)), float(d.mean()), w))
    assert m.fusion_weight == min(keys)[2]
    picks = m.predict(split, split.test_pairs)
    want = pool[fuse(m.scores(split, split.test_pairs), m.language_similarities(split, split.test_pairs),
                     m.fusion_weight).argmax(1)]  # fmt: skip
    np.testing.assert_array_equal(picks, want)


def test_language_similarities_are_the_instructions_cosines(tiny_split: FoldSplit) -> None:
    from dme.model.method import make_method

    split = tiny_split
    assert split.val_pairs and split.test_pairs
    m = make_method("dme", eval_every=0, max_epochs=1, pretrain="none", progress=False, **{"train.lang_fusion": 1.0})
    m.fit(split)
    assert m.fusion_weight == 1.0 and m.chosen_settings() == {}
    ds, vocab = split.dataset, m.trained.vocab  # type: ignore[union-attr]
    lang = m.language_similarities(split, split.test_pairs[:3])
    for i, p in enumerate(split.test_pairs[:3]):
        q = vocab.bag_of_words(ds.pair_by_id[p].instruction.tokens).astype(float)
        q[0] = 0.0
        for j in (0, len(split.pool) // 2, len(split.pool) - 1):
            d = vocab.bag_of_words(ds.pair_by_id[ds.demos[int(split.pool[j])].pair_id].instruction.tokens).astype(float)
            d[0] = 0.0
            assert lang[i, j] == pytest.approx(q @ d / (np.linalg.norm(q) * np.linalg.norm(d)))
