"""``dme.segmentation.scoring.step_probabilities``: the per-step renormalised scores the manual choice picks from
(the service lists runner-up candidates from them).

pytest tests/segmentation/test_scoring.py
"""

from __future__ import annotations

import numpy as np

from dme.language import tokenize
from dme.segmentation.scenes import segment_scene
from dme.segmentation.scoring import choose_parts_for_manual, rank_candidates, step_probabilities
from dme.segmentation.segment_database import SegmentDatabase
from dme.segmentation.toy import toy_scene

LEVER = "pull the lever down"
HANDLE = "open the door with the handle"


def test_step_probabilities_are_what_the_manual_choice_picks_from() -> None:
    train = segment_scene(toy_scene("box_lever_handle", 60_000, seed=1))
    test = segment_scene(toy_scene("box_lever_handle", 50_000, seed=2))
    lever, handle = (int(np.argmax(train.iou[:, k])) for k in (0, 1))
    negatives = [i for i in range(len(train.candidates)) if train.iou[i].max() < 0.2]
    points = [train.candidates[i].part_points() for i in (lever, handle, *negatives)]
    db = SegmentDatabase.from_segments(
        points, [True, True] + [False] * len(negatives), [(0, tokenize(LEVER)), (1, tokenize(HANDLE))]
    )
    steps = [tokenize(HANDLE), tokenize(LEVER)]
    origin = test.scene.sensor_origin
    p = step_probabilities(test.scene.points, test.candidates, steps, db, origin)
    assert p.shape == (2, len(test.candidates)) and np.all(p >= 0)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    chosen = choose_parts_for_manual(test.scene.points, test.candidates, steps, db, origin)
    assert [(int(np.argmax(row)), float(row.max())) for row in p] == chosen
    for k, tokens in enumerate(steps):  # the same order as the single-instruction ranking (positive scores)
        ranked = [i for i, s in rank_candidates(test.scene.points, test.candidates, tokens, db, origin) if s > 0]
        assert list(np.argsort(-p[k], kind="stable")[: len(ranked)]) == ranked
