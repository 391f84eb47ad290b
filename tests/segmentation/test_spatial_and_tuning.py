"""Location words ("the left knob") in ranking, and leave-objects-out tuning of the ranking constants."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dme.data.synthetic import SyntheticConfig, generate
from dme.language import tokenize
from dme.segmentation.candidates import SegmentationConfig
from dme.segmentation.ranking_config import PAPER_RANKING, RankingConfig
from dme.segmentation.scenes import part_index, segment_scene, segment_scenes
from dme.segmentation.scoring import rank_candidates, score_candidates
from dme.segmentation.segment_database import SegmentDatabase
from dme.segmentation.toy import two_knobs_scene
from dme.segmentation.training_segments import (
    build_segment_database,
    collect_training_segments,
    database_from_training_segments,
)
from dme.segmentation.tuning import TuningGrid, _groups, tune_ranking_config

SENSOR = np.array([0.0, -1.0, 0.5])  # looking along +y: the user's right is +x, up is +z
TARGET = np.array([0.0, 0.0, 0.5])


def test_left_and_right_words_separate_identical_knobs() -> None:
    scene = two_knobs_scene(20_000)  # a second, identical knob 12 cm to the left (−x) of the first
    seg = segment_scene(scene, SegmentationConfig())
    db = SegmentDatabase.from_segments(
        [seg.candidates[int(np.argmax(seg.iou[:, 0]))].part_points()], [True], [(0, tokenize("turn the knob"))]
    )
    for text, part in (("turn the left knob", 1), ("turn the right knob", 0)):
        top = rank_candidates(scene.points, seg.candidates, tokenize(text), db, scene.sensor_origin)[0][0]
        assert seg.iou[top, part] >= 0.5, text
        other = seg.candidates[int(np.argmax(seg.iou[:, 1 - part]))].points.mean(axis=0)
        top = rank_candidates(scene.points, seg.candidates, tokenize(text), db, scene.sensor_origin, other)[0][0]
        assert seg.iou[top, 1 - part] >= 0.5, text  # a pointed point overrides the words
    db.config = PAPER_RANKING  # the paper's ψ cannot tell them apart: the same candidate wins both ways
    tops = {
        rank_candidates(scene.points, seg.candidates, tokenize(t), db, scene.sensor_origin)[0][0]
        for t in ("turn the left knob", "turn the right knob")
    }
    assert len(tops) == 1


@pytest.fixture(scope="module")
def small() -> tuple:
    ds = generate(SyntheticConfig(n_objects=10, seed=5))
    return ds, segment_scenes(ds, ds.objects, progress=False)


def test_database_of_a_subset_is_a_subset(small) -> None:
    ds, segs = small
    train = sorted(ds.objects)[:6]
    direct = build_segment_database(ds, train, segmentations=segs, progress=False)
    ts = collect_training_segments(ds, ds.objects, segmentations=segs, progress=False)
    sub = database_from_training_segments(ts, None, train)
    assert direct.segment_names == sub.segment_names
    assert (direct.grids != sub.grids).nnz == 0
    np.testing.assert_array_equal(direct.instruction_segment, sub.instruction_segment)
    np.testing.assert_allclose(direct.feature_weights, sub.feature_weights)


def test_tuning_counts_match_the_slow_reference(small) -> None:
    """The tuner's success count for the base constants = ranking each group against a database built the
    ordinary way from the other groups (score_candidates, location words off)."""
    ds, segs = small
    objs = sorted(ds.objects)
    base = replace(RankingConfig(), spatial_weight=0.0)
    grid = TuningGrid(k_p=(5,), beta=(8.0, 2.0), feat_power=(1.0, 0.0), lang_weight=(1.0,), min_pairs=1)
    cfg, info = tune_ranking_config(ds, objs, segs, base, grid, n_groups=3, progress=False)
    ref, n = 0, 0
    for held in _groups(ds, objs, 3):
        db = build_segment_database(ds, [o for o in objs if o not in held], base, segmentations=segs, progress=False)
        for oid in sorted(held):
            ss = segs[oid]
            if not ss.candidates:
                continue
            for p in ds.pairs_of_objects({oid}):
                k = part_index(ss.scene, p)
                if k < 0:
                    continue
                t = score_candidates(ss.scene.points, ss.candidates, p.instruction.tokens, db, ss.scene.sensor_origin)
                ref += bool(ss.iou[int(np.argmax(t.score)), k] >= 0.5)
                n += 1
    assert info["pairs"] == n > 0
    assert info["base_successes"] == ref
    assert info["chosen_successes"] >= ref
    assert cfg.k_p == 5 and cfg.beta in (8.0, 2.0) and cfg.feat_power in (1.0, 0.0)
    assert max(info["stage1"].values()) <= info["chosen_successes"]
