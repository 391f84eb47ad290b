"""Principal extents and the size similarity of the ranking (dme/segmentation/size.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from dme.segmentation.ranking_config import RankingConfig
from dme.segmentation.scoring import score_candidates
from dme.segmentation.segment_database import SegmentDatabase
from dme.segmentation.size import principal_extents, size_similarity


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


class _Cand:
    def __init__(self, points: np.ndarray) -> None:
        self.points = points.astype(np.float32)
        self.body_normal = np.array([0.0, -1.0, 0.0])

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
