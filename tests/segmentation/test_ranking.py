"""Segment ranking: the labelled part wins for its instruction; grids match dme.grids; the database round-trips."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from dme.data.types import Scene
from dme.grids_reference import block_average, full_grid
from dme.language import tokenize
from dme.segmentation.candidates import SegmentationConfig
from dme.segmentation.grid_features import candidate_grids, segment_grid, sparse_grids
from dme.segmentation.ranking_config import PAPER_RANKING, RankingConfig
from dme.segmentation.scenes import SceneSegmentation, segment_scene
from dme.segmentation.scoring import (
    FACE_HOLD_RATIO,
    FACE_HOLD_SHARE,
    candidate_overlaps,
    choose_parts_for_manual,
    face_holdings,
    framed_as_held_face,
    held_face_scores,
    overlap_support,
    rank_candidates,
    score_candidates,
    step_probabilities,
)
from dme.segmentation.segment_database import SegmentDatabase
from dme.segmentation.toy import toy_scene

LEVER = "pull the lever down"
HANDLE = "open the door with the handle"


@pytest.fixture(scope="module")
def train_and_test() -> tuple[SceneSegmentation, SceneSegmentation]:
    return segment_scene(toy_scene("box_lever_handle", 100_000, seed=1)), segment_scene(
        toy_scene("box_lever_handle", 80_000, seed=2)
    )


def _database(train: SceneSegmentation) -> SegmentDatabase:
    lever, handle = (int(np.argmax(train.iou[:, k])) for k in (0, 1))
    assert train.iou[lever, 0] >= 0.5 and train.iou[handle, 1] >= 0.5
    negatives = [i for i in range(len(train.candidates)) if train.iou[i].max() < 0.2]
    points = [train.candidates[i].part_points() for i in (lever, handle, *negatives)]
    manip = [True, True] + [False] * len(negatives)
    return SegmentDatabase.from_segments(points, manip, [(0, tokenize(LEVER)), (1, tokenize(HANDLE))])


def test_ranking_picks_the_labelled_part(train_and_test) -> None:
    train, test = train_and_test
    db = _database(train)
    scene = test.scene
    for text, part in ((LEVER, 0), (HANDLE, 1)):
        ranked = rank_candidates(scene.points, test.candidates, tokenize(text), db, scene.sensor_origin)
        top = ranked[0][0]
        assert test.iou[top, part] >= 0.5, text
        assert [s for _, s in ranked] == sorted((s for _, s in ranked), reverse=True)


def test_manual_gets_one_part_per_step(train_and_test) -> None:
    train, test = train_and_test
    db = _database(train)
    steps = [tokenize(HANDLE), tokenize(LEVER)]
    for distinct in (False, True):
        chosen = choose_parts_for_manual(
            test.scene.points, test.candidates, steps, db, test.scene.sensor_origin, distinct=distinct
        )
        assert test.iou[chosen[0][0], 1] >= 0.5 and test.iou[chosen[1][0], 0] >= 0.5
        assert all(0.0 < p <= 1.0 for _, p in chosen)


def test_kind_term_grids_only_the_named_kind_and_scores_as_with_every_grid(train_and_test) -> None:
    """With kind_weight 1 the candidates of the other kind score 0 whatever their grid, so step_probabilities
    grids only the named kind's: the probabilities equal those from every candidate's grid."""
    train, test = train_and_test
    db = _database(train)
    scene = test.scene
    # the toy scene has no panels: mark every other candidate as one
    cands = [replace(c, panel=bool(i % 2)) for i, c in enumerate(test.candidates)]
    grids = candidate_grids(cands)
    for text in ("pull the door handle", "open the door", "pull the lever down", "push it"):
        tokens = tokenize(text)
        got = step_probabilities(scene.points, cands, [tokens], db, scene.sensor_origin)[0]
        s = np.maximum(score_candidates(scene.points, cands, tokens, db, scene.sensor_origin, grids=grids).score, 0)
        np.testing.assert_allclose(got, s / s.sum(), rtol=1e-6, atol=1e-12)
    handle = step_probabilities(scene.points, cands, [tokenize("pull the door handle")], db, scene.sensor_origin)[0]
    assert np.all(handle[1::2] == 0) and handle[0::2].sum() == pytest.approx(1.0)


def test_pointed_point_separates_identical_parts() -> None:
    base = toy_scene("panel_knob", 20_000)
    knob = base.labels == 0
    shift = np.array([-0.12, 0.0, 0.0], np.float32)  # a second, identical knob 12 cm to the left
    pts = np.concatenate([base.points, base.points[knob] + shift])
    labels = np.concatenate([base.labels, np.full(int(knob.sum()), 1, np.int32)])
    scene = Scene("two_knobs", pts, labels, ("knob_a", "knob_b"), base.sensor_origin)
    seg = segment_scene(scene, SegmentationConfig())
    a, b = (int(np.argmax(seg.iou[:, k])) for k in (0, 1))
    assert seg.iou[a, 0] >= 0.5 and seg.iou[b, 1] >= 0.5
    db = SegmentDatabase.from_segments([seg.candidates[a].part_points()], [True], [(0, tokenize("turn the knob"))])
    for target, want in ((a, 0), (b, 1)):
        pointed = seg.candidates[target].points.mean(axis=0)
        top = rank_candidates(scene.points, seg.candidates, tokenize("turn the knob"), db, None, pointed)[0][0]
        assert seg.iou[top, want] >= 0.5


def test_segment_grid_is_the_block_averaged_full_grid() -> None:
    rng = np.random.default_rng(0)
    for scale in ([0.02, 0.01, 0.005], [0.08, 0.03, 0.01]):  # a small part, and one reaching the cube's faces
        pts = rng.normal(scale=scale, size=(600, 3))
        np.testing.assert_allclose(segment_grid(pts), block_average(full_grid(pts), 2), atol=1e-6)
    a = rng.normal(scale=[0.02, 0.01, 0.005], size=(600, 3))
    b = a + rng.normal(scale=0.003, size=a.shape)
    fa, fb = full_grid(a), full_grid(b)
    cos_full = float((fa * fb).sum() / np.linalg.norm(fa) / np.linalg.norm(fb))
    s = sparse_grids([segment_grid(a), segment_grid(b)])
    cos_ours = float((s @ s.T).toarray()[0, 1])
    assert abs(cos_ours - cos_full) < 0.06


def test_candidate_grids_on_threads_and_grid_similarities_match_the_sparse_product(train_and_test) -> None:
    _, test = train_and_test
    cands = test.candidates
    assert len(cands) > 2
    one, two = candidate_grids(cands), candidate_grids(cands, threads=2)
    assert (one != two).nnz == 0  # the same grids, in the same order
    db = SegmentDatabase.from_segments([c.part_points() for c in cands], [True] * len(cands), [(0, ("push",))])
    np.testing.assert_allclose(db.grid_similarities(one), (one @ db.grids.T).toarray(), atol=1e-6)


def test_database_round_trip(tmp_path: Path, train_and_test) -> None:
    train, test = train_and_test
    db = _database(train)
    db.feature_weights = np.array([1.0, 0.5, -1.0, -2.0, 0.1])
    path = tmp_path / "segments.npz"
    db.save(path)
    back = SegmentDatabase.load(path)
    assert len(back) == len(db) and back.vocab == db.vocab
    scene = test.scene
    r1 = rank_candidates(scene.points, test.candidates, tokenize(LEVER), db, scene.sensor_origin)
    r2 = rank_candidates(scene.points, test.candidates, tokenize(LEVER), back, scene.sensor_origin)
    assert [i for i, _ in r1][:3] == [i for i, _ in r2][:3]
    np.testing.assert_allclose([s for _, s in r1], [s for _, s in r2], rtol=2e-3)  # float16 storage
    with np.load(path, allow_pickle=False) as z:  # loads without pickle
        assert "grid_data" in z


def test_database_keeps_the_segmentation_it_was_built_with(tmp_path: Path) -> None:
    """The stored segmentation comes back as saved; a file written before the noise-dependent background band (no
    ``plane_noise_1m`` key) comes back with the fixed band it was segmented with, not today's default."""
    import json

    from dme.segmentation.candidates import SegmentationConfig

    db = SegmentDatabase.from_segments([np.zeros((20, 3), np.float32)], [True], [(0, ("push",))])
    db.segmentation = SegmentationConfig()
    db.save(tmp_path / "now.npz")
    assert SegmentDatabase.load(tmp_path / "now.npz").segmentation == SegmentationConfig()
    with np.load(tmp_path / "now.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    del meta["segmentation"]["plane_noise_1m"], meta["segmentation"]["plane_noise_k"]
    del meta["segmentation"]["patch_noise_k"]
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez_compressed(tmp_path / "old.npz", **arrays)
    old = SegmentDatabase.load(tmp_path / "old.npz").segmentation
    assert old is not None and old.plane_noise_1m == 0.0 and SegmentationConfig().plane_noise_1m > 0


def test_candidate_overlaps_against_sets(train_and_test: tuple[SceneSegmentation, SceneSegmentation]) -> None:
    cands = train_and_test[1].candidates
    got = candidate_overlaps(cands)
    sets = [set(c.indices.tolist()) for c in cands]
    for a in range(len(cands)):
        for b in range(len(cands)):
            want = 0.0 if a == b else len(sets[a] & sets[b]) / len(sets[a] | sets[b])
            assert abs(got[a, b] - want) < 1e-9
    assert got.shape == (len(cands), len(cands)) and (got > 0).any()


def test_overlap_support_is_applied_last(train_and_test: tuple[SceneSegmentation, SceneSegmentation]) -> None:
    """The score with the support = the score s without it times 1 + α · (IoU @ s) / max s (after every other
    term)."""
    train, test = train_and_test
    db = _database(train)
    off_db = replace(db, config=replace(db.config, overlap_support=0.0))
    on_db = replace(db, config=replace(db.config, overlap_support=0.7))
    sc = test.scene
    for text in (LEVER, HANDLE, "pull the left lever"):
        off = score_candidates(sc.points, test.candidates, tokenize(text), off_db, sc.sensor_origin)
        on = score_candidates(sc.points, test.candidates, tokenize(text), on_db, sc.sensor_origin)
        want = off.score * 0.7 * (candidate_overlaps(test.candidates) @ off.score) / off.score.max()
        np.testing.assert_allclose(on.support, want, atol=1e-12)
        np.testing.assert_allclose(on.score, off.score + want, atol=1e-12)
        assert not off.support.any()


def test_overlap_support_prefers_a_part_found_twice_over_a_lone_sliver() -> None:
    overlaps = np.array([[0.0, 0.6, 0.0], [0.6, 0.0, 0.0], [0.0, 0.0, 0.0]])  # two cuts of one knob, one sliver
    scores = np.array([0.9, 0.8, 1.0])
    out = scores + overlap_support(scores, overlaps, RankingConfig(overlap_support=1.0))
    assert int(np.argmax(scores)) == 2 and int(np.argmax(out)) == 0
    zero = overlap_support(np.array([0.0, 0.8, 1.0]), overlaps, RankingConfig(overlap_support=1.0))
    assert zero[0] == 0.0  # a candidate the other terms scored 0 (the wrong kind) gains nothing
    assert PAPER_RANKING.overlap_support == 0.0 and RankingConfig().overlap_support == 0.0  # the artifact opts in


def _sets(rng: np.random.Generator, n: int) -> list[SimpleNamespace]:
    """Random candidates over 400 rows: faces (panels) and clusters, some built around a face."""
    out = []
    for k in range(n):
        if k % 3 == 0:
            rows = rng.choice(400, int(rng.integers(20, 60)), replace=False)
            out.append(SimpleNamespace(indices=np.sort(rows), panel=True))
        else:
            base = out[-1].indices if out and rng.random() < 0.7 else np.zeros(0, np.int64)
            keep = base[rng.random(base.size) < rng.uniform(0.6, 1.0)]
            extra = rng.choice(400, int(rng.integers(0, 150)), replace=False)
            out.append(SimpleNamespace(indices=np.unique(np.concatenate([keep, extra])), panel=False))
    return out


def test_face_holdings_against_sets() -> None:
    rng = np.random.default_rng(3)
    cands = _sets(rng, 24)
    got = set(zip(*(a.tolist() for a in face_holdings(cands)), strict=True))
    want = set()
    for c, a in enumerate(cands):
        for f, b in enumerate(cands):
            sa, sb = set(a.indices.tolist()), set(b.indices.tolist())
            holds = len(sa & sb) >= FACE_HOLD_SHARE * len(sb) and len(sa) <= FACE_HOLD_RATIO * len(sb)
            if not a.panel and b.panel and holds:
                want.add((c, f))
    assert got == want and want  # some clusters hold a face, and exactly those are found
    assert face_holdings([SimpleNamespace(indices=np.arange(5), panel=True)])[0].size == 0


def test_a_cluster_scores_as_the_best_face_it_holds() -> None:
    scores = np.array([0.5, 0.0, 0.8, 0.0, 0.9])  # faces 0, 2; clusters 1 (holds 0 and 2), 3 (none), 4 (holds 0)
    holdings = (np.array([1, 1, 4]), np.array([0, 2, 0]))
    out = held_face_scores(scores, holdings, RankingConfig(face_cluster_gain=1.05))
    np.testing.assert_allclose(out, [0.5, 0.84, 0.8, 0.0, 0.9])  # max(own, best held face × g)
    assert PAPER_RANKING.face_cluster_gain == 0.0


def test_an_open_drawer_with_its_box_beats_its_front(
    train_and_test: tuple[SceneSegmentation, SceneSegmentation],
) -> None:
    """A face named by the words: the cluster holding the front panel (the drawer with its box) is chosen with the
    term, the front without it; words naming a feature are not touched."""
    train, test = train_and_test
    db = _database(train)
    sc = test.scene
    front = next(i for i, c in enumerate(test.candidates) if len(c) > 200)
    rows = test.candidates[front].indices
    box = np.union1d(rows, np.setdiff1d(np.arange(len(sc.points)), rows)[: len(rows)])  # the front and as much again
    panel = replace(test.candidates[front], panel=True, body_normal=np.array([0.0, -1.0, 0.0]))
    cluster = replace(test.candidates[front], indices=box, points=sc.points[box], panel=False)
    cands = [panel, cluster]
    off_db = replace(db, config=replace(db.config, face_cluster_gain=0.0))
    on_db = replace(db, config=replace(db.config, face_cluster_gain=1.05))
    words = tokenize("open the drawer")
    off = score_candidates(sc.points, cands, words, off_db, sc.sensor_origin)
    on = score_candidates(sc.points, cands, words, on_db, sc.sensor_origin)
    assert off.score[0] > 0 and off.score[1] == 0.0  # the kind term: a cluster is no face
    assert on.score[1] == pytest.approx(1.05 * on.score[0]) and on.score[0] == off.score[0]
    feature = tokenize("pull the handle")
    np.testing.assert_array_equal(
        score_candidates(sc.points, cands, feature, on_db, sc.sensor_origin).score,
        score_candidates(sc.points, cands, feature, off_db, sc.sensor_origin).score,
    )


def test_a_cluster_chosen_for_its_face_keeps_the_face_frame(
    train_and_test: tuple[SceneSegmentation, SceneSegmentation],
) -> None:
    """Chosen for the face it holds, the cluster comes back with that face's frame and body normal and its own point
    rows; chosen for words naming a feature, or with the term off, it is returned as it is."""
    train, test = train_and_test
    db = _database(train)
    sc = test.scene
    front = next(i for i, c in enumerate(test.candidates) if len(c) > 200)
    rows = test.candidates[front].indices
    box = np.union1d(rows, np.setdiff1d(np.arange(len(sc.points)), rows)[: len(rows)])
    frame = np.eye(4)
    frame[:3, 3] = sc.points[rows].mean(axis=0)
    panel = replace(test.candidates[front], panel=True, body_normal=np.array([0.0, -1.0, 0.0]), frame=frame)
    cluster = replace(test.candidates[front], indices=box, points=sc.points[box], panel=False)
    cands = [panel, cluster]
    words = [tokenize("open the drawer"), tokenize("pull the handle")]
    p = step_probabilities(sc.points, cands, words, db, sc.sensor_origin)
    assert int(np.argmax(p[0])) == 1  # the drawer with its box
    got = framed_as_held_face(cands, p, [1, 1], words, db.config)
    np.testing.assert_array_equal(got[0].frame, panel.frame)
    np.testing.assert_array_equal(got[0].body_normal, panel.body_normal)
    assert got[0].indices is cluster.indices and got[0] is not cluster
    assert got[1] is cluster  # a feature named: the cluster's own frame
    off = replace(db.config, face_cluster_gain=0.0)
    assert framed_as_held_face(cands, p, [1, 1], words, off)[0] is cluster
