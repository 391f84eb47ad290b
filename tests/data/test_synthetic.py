"""Tests of the synthetic dataset generator: pytest tests/data/test_synthetic.py (add -m slow for the default size)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from dme.data.synthetic import SyntheticConfig, generate
from dme.data.synthetic.geometry import axis_angle, box, cylinder, pose, raycast
from dme.data.synthetic.motions import expert_trajectory, nominal_params
from dme.data.synthetic.sensor import SensorConfig, render
from dme.data.synthetic.shapes import PartModel, _knob

SMALL = SyntheticConfig(n_objects=15, points_per_scene=8000)


@pytest.fixture(scope="module")
def small():
    return generate(SMALL)


@pytest.fixture(scope="module")
def medium():
    return generate(SyntheticConfig(n_objects=60, points_per_scene=6000))


def test_deterministic_for_a_seed(small) -> None:
    again = generate(SMALL)
    assert again.content_hash == small.content_hash
    other = generate(SyntheticConfig(seed=1, n_objects=15, points_per_scene=8000))
    assert other.content_hash != small.content_hash


def test_small_config_is_fast() -> None:
    t0 = time.perf_counter()
    generate(SyntheticConfig(n_objects=15, points_per_scene=8000, seed=3))
    assert time.perf_counter() - t0 < 6.0


def test_structure_and_counts_of_a_small_dataset(small) -> None:
    s = small.summary()
    assert s["name"] == "synthetic" and s["objects"] == 15 and s["scenes"] == 15
    assert 15 <= s["pairs"] <= 60
    assert 2 * s["pairs"] <= s["crowd_demos"] <= 9 * s["pairs"]
    assert s["expert_demos"] == s["pairs"]
    assert set(small.expert_of) == {p.pair_id for p in small.pairs}
    assert all(2 <= len(v) <= 9 for v in small.crowd_demos_of.values())
    # folds 1..5, balanced
    counts = np.bincount(list(small.folds.values()), minlength=6)[1:]
    assert counts.tolist() == [3, 3, 3, 3, 3]
    # manuals reference this object's pairs, each pair in exactly one manual
    steps = [pid for m in small.manuals for pid in m.steps]
    assert sorted(steps) == sorted(p.pair_id for p in small.pairs)
    for m in small.manuals:
        assert all(small.pair_by_id[pid].object_id == m.object_id for pid in m.steps)


def test_part_points_are_the_labelled_scene_points_in_the_part_frame(small) -> None:
    for p in small.pairs:
        scene = small.scenes[p.object_id]
        assert p.part is not None and p.part_name in scene.part_names
        k = scene.part_names.index(p.part_name)
        sel = scene.points[scene.labels == k].astype(np.float64)
        assert len(sel) >= SMALL.min_points()
        inv = np.linalg.inv(p.part.frame)
        np.testing.assert_allclose(p.part.points, sel @ inv[:3, :3].T + inv[:3, 3], atol=2e-5)
        assert p.part.category is not None and p.motion is not None
        # part frame: z is the mounting face's outward normal, so the part lies at z >= 0 (up to sensor noise)
        assert np.median(p.part.points[:, 2]) > -0.005
        assert np.linalg.norm(np.median(p.part.points, axis=0)) < 0.12


def test_scenes_are_one_depth_view(small) -> None:
    for scene in small.scenes.values():
        assert scene.points.shape == (SMALL.points_per_scene, 3)
        assert set(np.unique(scene.labels)) >= {-2, -1, 0}
        d = np.linalg.norm(scene.points - scene.sensor_origin, axis=1)
        assert 0.4 < np.median(d) < 2.0


def test_instructions_use_synonyms_and_positions(medium) -> None:
    words = {t for p in medium.pairs for t in p.instruction.tokens}
    for group in (("turn", "rotate", "twist"), ("push", "press"), ("nozzle", "spout", "tap"), ("under", "below")):
        assert sum(w in words for w in group) >= 2, group
    assert words & {"left", "right", "top", "bottom"}
    assert words & {"clockwise", "counterclockwise", "anticlockwise"}


def test_same_words_cover_different_motions(medium) -> None:
    """The language alone must not determine the motion: the same key words go with several motions."""
    seen: dict[str, set[str]] = {"push down lever": set(), "hold": set(), "pull handle": set()}
    for p in medium.pairs:
        t = set(p.instruction.tokens)
        for key in seen:
            if set(key.split()) <= t:
                seen[key].add(str(p.motion))
    assert seen["push down lever"] >= {"lever_push_down", "lever_slide_down"}
    assert seen["hold"] >= {"nozzle_hold_below", "nozzle_hold_front"}
    assert len(seen["pull handle"]) >= 3


@pytest.mark.slow
def test_table_one_baselines_need_both_modalities() -> None:
    """The project's Table-I harness (pool = crowd demos, pick = medoid, target = expert) on 40 objects: language
    alone and point cloud alone each fall clearly short of both; chance is far off (~15 s)."""
    from dme.evaluation.baselines import make_baseline
    from dme.evaluation.run import evaluate

    names = ("chance", "lang-nn", "grid-nn", "lang-grid-nn")
    ds = generate(SyntheticConfig(n_objects=40, points_per_scene=6000))
    res = evaluate(ds, [make_baseline(b) for b in names], progress=False)
    acc = {k: m.aggregate("accuracy")[0] for k, m in res.methods.items()}
    dtw = {k: m.aggregate("dtw_per_instruction")[0] for k, m in res.methods.items()}
    assert acc["chance"] < 20 and dtw["chance"] > 19, (acc, dtw)
    assert acc["lang-grid-nn"] > acc["lang-nn"] + 8 and acc["lang-grid-nn"] > acc["grid-nn"] + 8, acc


def test_alike_buttons_and_spouts_need_the_words() -> None:
    """A button pressed or slid up / down, a spout held under or pulled out / swung out: same shape, motions
    far apart by DTW-MT, told apart only by the words."""
    from dme.data.synthetic.language import instruction_text
    from dme.dtw_mt import dtw_mt

    R_front = np.stack([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]], axis=1)
    R_under = np.stack([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]], axis=1)  # z down, y towards the user
    from dme.data.synthetic.shapes import _button, _nozzle

    rng = np.random.default_rng(0)
    for R, make, motions in (
        (R_front, _button, ("button_push", "button_slide_up", "button_slide_down")),
        (R_under, _nozzle, ("nozzle_hold_below", "nozzle_pull_down", "nozzle_swing_aside")),
    ):
        prims, params = make(rng)
        cat = "button" if make is _button else "nozzle"
        part = PartModel(0, cat, "push" if cat == "button" else "below", "front", pose(R, np.zeros(3)), prims, params)
        P = nominal_params(part, motions[0], np.random.default_rng(2))
        trajs = [expert_trajectory(part, m, P) for m in motions]
        for a in range(3):
            for b in range(a + 1, 3):
                assert dtw_mt(trajs[a], trajs[b]) > 10, (motions[a], motions[b])
        texts = [instruction_text(np.random.default_rng(5), m, cat, "faucet", "", "") for m in motions]
        assert len(set(texts)) == 3, texts


def _knob_part(variant: str, R: np.ndarray) -> PartModel:
    rng = np.random.default_rng(0)
    prims, params = _knob(rng, variant)
    return PartModel(0, "knob", variant, "front", pose(R, np.zeros(3)), prims, params)


def test_expert_knob_direction_and_bar_orientation_change_the_trajectory() -> None:
    from dme.dtw_mt import dtw_mt

    R_front = np.stack([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]], axis=1)  # x right, y up, z towards the user
    part = _knob_part("bar_h", R_front)
    P = nominal_params(part, "knob_rotate_cw", np.random.default_rng(1))
    cw = expert_trajectory(part, "knob_rotate_cw", P)
    ccw = expert_trajectory(part, "knob_rotate_ccw", P)
    np.testing.assert_allclose(cw.positions[:4], ccw.positions[:4])  # same approach and grasp
    assert dtw_mt(cw, ccw) > 10
    # clockwise seen from outside = negative rotation about the part's +z
    from scipy.spatial.transform import Rotation

    r = Rotation.from_quat(cw.orientations)
    rel = (r[len(cw) - 2] * r[3].inv()).as_rotvec()
    assert rel[2] < -np.radians(45)
    vert = _knob_part("bar_v", R_front)
    cw_v = expert_trajectory(vert, "knob_rotate_cw", P)
    angle = (Rotation.from_quat(cw_v.orientations[3]) * Rotation.from_quat(cw.orientations[3]).inv()).magnitude()
    assert np.degrees(angle) > 60  # the roll of the grasp follows the bar


def test_crowd_demos_scatter_around_the_expert(small) -> None:
    from dme.dtw_mt import dtw_mt

    vals = []
    for pid, rows in small.crowd_demos_of.items():
        e = small.demos[small.expert_of[pid]].trajectory
        vals += [dtw_mt(small.demos[r].trajectory, e) for r in rows]
    assert 1.0 < np.median(vals) < 10.0
    assert 0.01 < np.mean(np.asarray(vals) > 10) < 0.5


def test_raycast_matches_ray_marching_reference() -> None:
    rng = np.random.default_rng(0)
    R = axis_angle(np.array([1.0, 2.0, 0.5]), 0.7)
    prims = [box([0.1, 0.0, 0.0], (0.05, 0.08, 0.03), 0, R), cylinder([-0.1, 0.0, -0.05], [0, 0.3, 1.0], 0.04, 0.1, 1)]
    origin = np.array([0.0, -1.0, 0.2])
    dirs = rng.normal([0, 1.0, -0.2], 0.08, (300, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    t, lab, _ = raycast(origin, dirs, prims)
    steps = np.arange(0.5, 1.6, 2e-4)

    def inside(p: np.ndarray) -> np.ndarray:
        out = np.full(len(p), -3)
        for pr in prims[::-1]:
            loc = (p - pr.pose[:3, 3]) @ pr.pose[:3, :3]
            if pr.size[2] > 0:
                ok = np.all(np.abs(loc) <= np.array(pr.size), axis=1)
            else:
                ok = (np.hypot(loc[:, 0], loc[:, 1]) <= pr.size[0]) & (np.abs(loc[:, 2]) <= pr.size[1])
            out[ok] = pr.label
        return out

    for i in range(len(dirs)):
        hit = inside(origin + steps[:, None] * dirs[i])
        first = np.nonzero(hit >= 0)[0]
        if first.size == 0:
            assert not np.isfinite(t[i])
        else:
            assert abs(t[i] - steps[first[0]]) < 5e-4
            assert lab[i] == hit[first[0]]


def test_depth_noise_is_kinect_like() -> None:
    wall = [box([0, 1.0, 0], (1.0, 0.01, 1.0), -2)]
    cfg = SensorConfig(holes=(0, 0), isolated_dropout=0.0, quantize=False)
    R = np.stack([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]], axis=1)  # looking along +y
    v = render(np.random.default_rng(0), wall, [box([0, 0.99, 0], (0.2, 0.001, 0.2), -2)], np.zeros(3), R, 5000, cfg)
    depth = v.points[:, 1]
    assert abs(np.std(depth - 0.99) - 1.5e-3 * 0.99**2) < 2e-4
    assert len(v.points) == 5000


@pytest.mark.slow
def test_default_counts_and_runtime() -> None:
    t0 = time.perf_counter()
    ds = generate()
    elapsed = time.perf_counter() - t0
    s = ds.summary()
    assert s["objects"] == 115 and s["scenes"] == 115
    assert 215 <= s["pairs"] <= 290
    assert 1000 <= s["crowd_demos"] <= 1500
    assert 125 <= s["manuals"] <= 180
    assert elapsed < 60
