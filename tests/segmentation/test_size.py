"""Principal extents and the size and shape similarities of the ranking (dme/segmentation/size.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from dme.segmentation.ranking_config import PAPER_RANKING, RankingConfig
from dme.segmentation.scoring import score_candidates
from dme.segmentation.segment_database import SegmentDatabase
from dme.segmentation.size import principal_extents, shape_similarity, size_similarity


def _box(rng: np.random.Generator, sides: tuple[float, float, float], n: int = 2000) -> np.ndarray:
    return rng.uniform(-0.5, 0.5, size=(n, 3)) * np.asarray(sides)


def test_principal_extents_are_rotation_invariant_and_sorted() -> None:
    rng = np.random.default_rng(0)
    pts = _box(rng, (0.02, 0.3, 0.1))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    for p in (pts, pts @ q.T + 1.0):
        np.testing.assert_allclose(principal_extents(p), [0.3, 0.1, 0.02], atol=0.01)
    assert np.all(principal_extents(pts[:1]) == 0)


def test_size_similarity_against_a_loop() -> None:
    rng = np.random.default_rng(1)
    a, b = rng.uniform(0.005, 0.5, (4, 3)), rng.uniform(0.005, 0.5, (5, 3))
    got = size_similarity(a, b, 0.5)
    for i in range(4):
        for j in range(5):
            d = np.log(np.maximum(a[i], 0.01)) - np.log(np.maximum(b[j], 0.01))
            assert abs(got[i, j] - np.exp(-(d @ d) / (2 * 0.25))) < 1e-12
    np.testing.assert_allclose(size_similarity(a, a, 0.5).diagonal(), 1.0)


def test_shape_similarity_against_a_loop_and_at_any_scale() -> None:
    rng = np.random.default_rng(4)
    a = np.sort(rng.uniform(0.02, 0.5, (4, 3)), axis=1)[:, ::-1]
    b = np.sort(rng.uniform(0.02, 0.5, (5, 3)), axis=1)[:, ::-1]
    got = shape_similarity(a, b, 0.75)
    for i in range(4):
        for j in range(5):
            d = np.log(a[i, 1:] / a[i, 0]) - np.log(b[j, 1:] / b[j, 0])
            assert abs(got[i, j] - np.exp(-(d @ d) / (2 * 0.75**2))) < 1e-12
    np.testing.assert_allclose(shape_similarity(a, 3.0 * a, 0.75).diagonal(), 1.0)  # size does not count
    knob, sliver = np.array([[0.10, 0.09, 0.07]]), np.array([[0.05, 0.04, 0.012]])
    assert shape_similarity(knob, np.array([[0.04, 0.035, 0.03]]), 0.75)[0, 0] > 0.9
    assert shape_similarity(sliver, np.array([[0.04, 0.035, 0.03]]), 0.75)[0, 0] < 0.5


class _Cand:
    def __init__(self, points: np.ndarray, panel: bool = False) -> None:
        self.points = points.astype(np.float32)
        self.body_normal = np.array([0.0, -1.0, 0.0])
        self.panel = panel

    def part_points(self) -> np.ndarray:
        return self.points - self.points.mean(axis=0)


def test_size_term_prefers_the_candidate_of_the_instructed_size() -> None:
    """A small button and a big panel-shaped housing: 'press the button' must not pick the housing."""
    rng = np.random.default_rng(2)
    button = _box(rng, (0.02, 0.02, 0.01), 500)
    panel = _box(rng, (0.40, 0.30, 0.01), 3000)
    door = _box(rng, (0.45, 0.35, 0.01), 3000)
    db = SegmentDatabase.from_segments(
        [button, door],
        [True, True],
        [(0, ("press", "the", "button")), (1, ("open", "the", "door"))],
        RankingConfig(k_p=1, k_l=1),
    )
    cands = [_Cand(panel + np.array([0.0, 0.0, 0.5])), _Cand(button + np.array([0.2, 0.0, 0.5]))]
    scene = np.concatenate([c.points for c in cands])
    origin = np.array([0.0, -1.0, 0.5])
    off = score_candidates(scene, cands, ["press", "the", "button"], db, origin)
    db_on = replace(db, config=replace(db.config, size_sigma=0.5))
    on = score_candidates(scene, cands, ["press", "the", "button"], db_on, origin)
    # ψ_lang: the grid cosine to the button's segment, now weighted by how button-sized the candidate is
    assert on.psi_lang[0] < 1e-3 * off.psi_lang[0]
    assert abs(on.psi_lang[1] - off.psi_lang[1]) < 1e-3
    assert on.score[1] / on.score[0] > off.score[1] / off.score[0] and int(np.argmax(on.score)) == 1


def test_extents_survive_save_and_load(tmp_path) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(3)
    db = SegmentDatabase.from_segments([_box(rng, (0.1, 0.05, 0.02))], [True], [(0, ("pull",))])
    db.save(tmp_path / "s.npz")
    back = SegmentDatabase.load(tmp_path / "s.npz")
    np.testing.assert_allclose(back.extents, db.extents, rtol=1e-3)


def test_shape_term_scales_the_feature_candidates_and_leaves_panels() -> None:
    """ψ_lang (k_l = 1, one segment) of each feature candidate is its grid cosine times its shape similarity to the
    training knob, a big knob keeps it and a thin sliver loses it; a panel of the sliver's shape keeps its own."""
    rng = np.random.default_rng(5)
    knob_seg = _box(rng, (0.04, 0.035, 0.03), 800)
    db = SegmentDatabase.from_segments(
        [knob_seg], [True], [(0, ("turn", "the", "knob"))], RankingConfig(k_p=1, k_l=1, shape_sigma=0.0)
    )
    big_knob = _box(rng, (0.10, 0.09, 0.07), 1500) + np.array([0.0, 0.0, 0.5])
    sliver = _box(rng, (0.05, 0.04, 0.004), 300) + np.array([0.2, 0.0, 0.5])
    cands = [_Cand(big_knob), _Cand(sliver), _Cand(sliver + np.array([0.2, 0.0, 0.0]), panel=True)]
    scene = np.concatenate([c.points for c in cands])
    origin = np.array([0.0, -1.0, 0.5])
    tokens = ["turn", "the", "knob"]
    off = score_candidates(scene, cands, tokens, db, origin)
    on = score_candidates(scene, cands, tokens, replace(db, config=replace(db.config, shape_sigma=0.75)), origin)
    ext = np.stack([principal_extents(c.points) for c in cands])
    want = shape_similarity(ext, principal_extents(knob_seg)[None], 0.75)[:, 0]
    np.testing.assert_allclose(on.psi_lang[:2], off.psi_lang[:2] * want[:2], rtol=1e-5)
    assert want[0] > 0.8 and want[1] < 0.3
    assert abs(on.psi_lang[2] - off.psi_lang[2]) < 1e-9  # a panel is compared by its size and position instead


def test_the_papers_ranking_has_no_shape_term() -> None:
    assert PAPER_RANKING.shape_sigma == 0.0 and RankingConfig().shape_sigma > 0
