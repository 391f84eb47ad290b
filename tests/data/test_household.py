"""Tests of the household world of the synthetic generator: pytest tests/data/test_household.py."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dme.data.scene_set import MOTION_KINDS
from dme.data.synthetic import SyntheticConfig, generate
from dme.data.synthetic.geometry import axis_angle, box
from dme.data.synthetic.household import HOUSEHOLD_KINDS, household_motion, make_household_object
from dme.data.synthetic.motions import (
    HOUSEHOLD_MOTIONS,
    MOTION_KIND,
    MOTIONS,
    OPEN,
    expert_trajectory,
    nominal_params,
)
from dme.data.synthetic.sensor import REALSENSE, SensorConfig, render
from dme.data.synthetic.shapes import PartModel
from dme.utils.simd import simd_family

SMALL = SyntheticConfig(world="household", n_objects=12, points_per_scene=6000)
NEW_CATEGORIES = {
    "drawer",
    "door",
    "knob",
    "button",
    "mixer",
    "tap",
    "spout",
    "window",
    "sliding door",
    "switch",
    "carry handle",
    "lid knob",
    "handle",
}


@pytest.fixture(scope="module")
def small():
    return generate(SMALL)


@pytest.fixture(scope="module")
def medium():
    return generate(SyntheticConfig(world="household", n_objects=70, points_per_scene=4000, old_share=0.1))


def scene_digest(ds) -> str:  # type: ignore[no-untyped-def]
    """sha256 over ``content_hash`` plus every scene's points, labels and sensor origin, every pair's text,
    motion and frame, and the manuals: what "byte-identical" means for a generated dataset."""
    h = hashlib.sha256(ds.content_hash.encode())
    for oid in sorted(ds.scenes):
        s = ds.scenes[oid]
        h.update(oid.encode() + s.kind.encode() + "|".join(s.part_names).encode())
        h.update(np.ascontiguousarray(s.points).tobytes() + np.ascontiguousarray(s.labels).tobytes())
        h.update(np.ascontiguousarray(s.sensor_origin).tobytes())
    for p in ds.pairs:
        h.update(f"{p.pair_id}|{p.instruction.text}|{p.motion}|{p.part.category}|".encode())
        h.update(np.ascontiguousarray(p.part.frame).tobytes())
    for m in ds.manuals:
        h.update(f"{m.manual_id}:{m.steps}".encode())
    return h.hexdigest()


# Golden values (content hash, scene digest) of SyntheticConfig(n_objects=6, points_per_scene=4000), per family of
# numpy SIMD kernels (dme/utils/simd.py: the AVX-512 ones round sin/cos/exp differently in the last bit): the
# avx512_skx pair computed with this very digest on commit 95eebd9 (before the household world existed), the
# baseline pair on an AVX2 machine with commit 2c900ff (whose CI had passed the avx512_skx pair). The Table-I
# dataset must stay byte-identical for its seed on each; if a change to the generator moves these, it changed
# `synthetic`.
SYNTHETIC_GOLDEN = {
    "avx512_skx": (
        "7ea901c05f5d4eaed3b1ca50562d62c0e00008cc279b0939519e756a13b674c9",
        "f4d48243310773e9cc27c2715e5b4da444a2c78dd6968c5aafcb66684ff20bc2",
    ),
    "baseline": (
        "b2f67be72f05f059c150d0d62f7c5693f2ee580b9713aea3960b02e13743749a",
        "7434c5483f22e3654a820c5a296a3ec71e35d23a6ca1d4b8bbeb4f04789d3bc7",
    ),
}


def test_synthetic_world_is_unchanged() -> None:
    ds = generate(SyntheticConfig(n_objects=6, points_per_scene=4000))
    assert ds.name == "synthetic"
    content_hash, digest = SYNTHETIC_GOLDEN[simd_family()]
    assert ds.content_hash == content_hash
    assert scene_digest(ds) == digest


def test_deterministic_for_a_seed(small) -> None:
    assert small.name == "household"
    assert scene_digest(generate(SMALL)) == scene_digest(small)
    other = generate(SyntheticConfig(world="household", seed=1, n_objects=12, points_per_scene=6000))
    assert other.content_hash != small.content_hash


def test_bad_world_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown world 'kitchen'"):
        SyntheticConfig(world="kitchen")
    with pytest.raises(ValueError, match="old_share"):
        SyntheticConfig(world="household", old_share=1.5)


def test_every_new_part_kind_and_motion_appears(medium) -> None:
    cats = {p.part.category for p in medium.pairs}
    assert cats >= NEW_CATEGORIES, NEW_CATEGORIES - cats
    # every household motion is reachable from the object kinds (built directly: some are rare in 70 objects)
    motions: set[str] = set()
    for k, kind in enumerate(sorted(HOUSEHOLD_KINDS)):
        for s in range(12):
            model = make_household_object(np.random.default_rng([7, k, s]), "o", kind)
            for part in model.parts:
                m = household_motion(part, np.random.default_rng([8, k, s, part.index]))
                if m is not None:
                    motions.add(m)
    assert motions >= set(HOUSEHOLD_MOTIONS), set(HOUSEHOLD_MOTIONS) - motions
    assert len({p.object_id for p in medium.pairs if p.part.category in ("drawer", "knob")}) >= 10
    normals = {tuple(np.round(p.part.frame[:3, 2]).astype(int)) for p in medium.pairs if p.part.category == "button"}
    assert {(0, -1, 0), (0, 0, 1)} <= normals  # buttons on fronts and on tops
    # several alike parts on one object are common
    per_object: dict[tuple[str, str], int] = {}
    for p in medium.pairs:
        per_object[(p.object_id, p.part.category)] = per_object.get((p.object_id, p.part.category), 0) + 1
    assert sum(n >= 2 for n in per_object.values()) >= 15


def test_labels_and_part_frames_are_consistent(small) -> None:
    for p in small.pairs:
        scene = small.scenes[p.object_id]
        k = scene.part_names.index(p.part_name)
        sel = scene.points[scene.labels == k].astype(np.float64)
        assert len(sel) >= SMALL.min_points()
        inv = np.linalg.inv(p.part.frame)
        np.testing.assert_allclose(p.part.points, sel @ inv[:3, :3].T + inv[:3, 3], atol=2e-5)
        # z is the mounting face's outward normal: the part stands out of it (up to noise and flush fronts)
        assert np.median(p.part.points[:, 2]) > -0.006, (scene.kind, p.part.category)


def test_frame_z_points_out_of_the_body(medium) -> None:
    """Behind every closed front part the body lies at z < 0 in the part frame, in front of it nothing does."""
    checked = 0
    for p in medium.pairs:
        if p.part.category not in ("drawer", "door", "knob", "button") or not str(p.motion).endswith(
            ("open", "cw", "ccw", "push")
        ):
            continue
        scene = medium.scenes[p.object_id]
        if scene.kind not in HOUSEHOLD_KINDS:
            continue
        inv = np.linalg.inv(p.part.frame)
        body = scene.points[scene.labels == -1].astype(np.float64) @ inv[:3, :3].T + inv[:3, 3]
        near = body[np.hypot(body[:, 0], body[:, 1]) < 0.08]
        if len(near) < 20:
            continue
        checked += 1
        assert np.mean(near[:, 2] < 0.012) > 0.9, (scene.kind, p.part.category, p.motion)
    assert checked >= 10


def test_motion_kinds_are_recorded(medium) -> None:
    assert set(MOTION_KIND.values()) <= set(MOTION_KINDS)
    assert set(MOTION_KIND) >= set(HOUSEHOLD_MOTIONS)
    assert set(MOTIONS) - set(MOTION_KIND) == {"nozzle_hold_below", "nozzle_hold_front"}
    kinds = medium.extras["motion_kinds"]
    assert set(kinds) == {p.pair_id for p in medium.pairs}
    for p in medium.pairs:
        if medium.scenes[p.object_id].kind in HOUSEHOLD_KINDS:
            assert kinds[p.pair_id] in MOTION_KINDS, p.motion


def _closed_segment(traj) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    """Positions and rotations of the waypoints where the gripper acts on the part (not open)."""
    on = np.nonzero(traj.gripper != OPEN)[0]
    return traj.positions[on], Rotation.from_quat(traj.orientations[on])


def test_each_household_expert_moves_the_way_its_kind_says(medium) -> None:
    """pull: out along +z; push: in along -z; lift / push_down: up / down in the world; turn_cw / turn_ccw: a
    negative / positive rotation about z; slide: a move in the face plane."""
    seen: set[str] = set()
    for p in medium.pairs:
        if medium.scenes[p.object_id].kind not in HOUSEHOLD_KINDS or p.part.category == "switch":
            continue
        kind = MOTION_KIND[str(p.motion)]
        e = medium.demos[medium.expert_of[p.pair_id]].trajectory
        pos, rot = _closed_segment(e)
        d = pos[-1] - pos[0]
        if p.motion == "drawer_push_closed" or p.motion == "door_push_closed":
            d = pos[-2] - pos[0]  # the last closed waypoint is the retreat
        up = p.part.frame[:3, :3].T @ np.array([0, 0, 1.0])
        turn = (rot[len(rot) - 1] * rot[0].inv()).as_rotvec()
        if kind == "pull":
            assert d[2] > 0.05, (p.motion, d)
        elif kind == "push":
            assert d[2] < -0.02, (p.motion, d)
        elif kind == "lift":
            assert d @ up > 0.02, (p.motion, d)
        elif kind == "push_down":
            assert d @ up < -0.005, (p.motion, d)
        elif kind == "turn_cw":
            assert turn[2] < -np.radians(20), (p.motion, turn)
        elif kind == "turn_ccw":
            assert turn[2] > np.radians(20), (p.motion, turn)
        elif kind == "slide":
            assert np.hypot(d[0], d[1]) > 0.05 and abs(d[2]) < np.hypot(d[0], d[1]), (p.motion, d)
        elif kind == "press":
            assert pos[:, 2].min() < pos[2, 2] - 0.003, p.motion  # pressed in past the contact
        seen.add(kind)
    assert seen >= {"pull", "push", "lift", "turn_cw", "turn_ccw", "slide", "press"}


def _parts(kind: str, category: str, n: int = 40) -> list[PartModel]:
    out = []
    for s in range(n):
        model = make_household_object(np.random.default_rng([11, s]), "o", kind)
        out += [p for p in model.parts if p.category == category]
    return out


def test_drawer_pull_moves_out_along_the_normal_by_the_travel() -> None:
    parts = _parts("chest of drawers", "drawer")
    closed = [p for p in parts if p.variant.startswith("closed")]
    opened = [p for p in parts if p.variant.startswith("open")]
    assert closed and opened
    for part in closed[:5]:
        P = nominal_params(part, "drawer_pull_open", np.random.default_rng(0))
        pos, _ = _closed_segment(expert_trajectory(part, "drawer_pull_open", P))
        d = pos[-1] - pos[0]
        travel = part.params["travel_max"] - part.params["open"]
        assert np.allclose(d[:2], 0) and 0.6 * travel - 1e-9 <= d[2] <= 1.15 * travel + 1e-9
        g = np.array([part.params["gx"], part.params["gy"], part.params["gz"]])
        np.testing.assert_allclose(pos[0], g)  # the grasp is at the handle
    for part in opened[:5]:
        P = nominal_params(part, "drawer_push_closed", np.random.default_rng(0))
        pos, _ = _closed_segment(expert_trajectory(part, "drawer_push_closed", P))
        assert pos[-2][2] == pytest.approx(pos[2][2] - part.params["open"])  # pushed in by its opening


def test_door_swing_is_about_the_hinge() -> None:
    parts = _parts("kitchen cabinet", "door") + _parts("range cooker", "door", 10)
    hinges = {p.variant.split("_")[1] for p in parts}
    assert hinges == {"left", "right", "bottom"}
    for part in parts[:12]:
        prm = part.params
        h = np.array([prm["hx"], prm["hy"], prm["hz"]])
        k = np.array([prm["kx"], prm["ky"], prm["kz"]])
        P = nominal_params(part, "door_pull_open", np.random.default_rng(1))
        pos, _ = _closed_segment(expert_trajectory(part, "door_pull_open", P))
        rel = pos - h
        radial = rel - np.outer(rel @ k, k)
        r = np.linalg.norm(radial, axis=1)
        np.testing.assert_allclose(r, r[0], atol=1e-9)  # a circle about the hinge line
        np.testing.assert_allclose(rel @ k, rel[0] @ k, atol=1e-9)
        ang = np.arctan2(np.cross(radial[0], radial[-1]) @ k, radial[0] @ radial[-1])
        assert np.radians(19) < ang <= np.radians(116)  # opened (positive about k), by at least 20°
        if prm["angle"] == 0.0:
            assert pos[-1][2] > pos[0][2] + 0.05  # from closed, the handle comes out towards the user
        if prm["angle"] > 0.1:
            P = nominal_params(part, "door_push_closed", np.random.default_rng(1))
            pos, _ = _closed_segment(expert_trajectory(part, "door_push_closed", P))
            rel = pos[:-1] - h
            radial = rel - np.outer(rel @ k, k)
            ang = np.arctan2(np.cross(radial[2], radial[-1]) @ k, radial[2] @ radial[-1])
            assert ang == pytest.approx(-prm["angle"])  # swung back shut


def test_knob_and_mixer_turns_rotate_about_z_in_the_named_sense() -> None:
    knob = _parts("range cooker", "knob", 3)[0]
    mixer = _parts("kitchen tap", "mixer", 3)[0]
    for part, cw, ccw in ((knob, "knob_rotate_cw", "knob_rotate_ccw"), (mixer, "mixer_turn_left", "mixer_turn_right")):
        P = nominal_params(part, cw, np.random.default_rng(2))
        for motion, sign in ((cw, -1), (ccw, 1)):
            _, rot = _closed_segment(expert_trajectory(part, motion, P))
            rv = (rot[len(rot) - 1] * rot[0].inv()).as_rotvec()
            assert np.sign(rv[2]) == sign and abs(rv[2]) > np.radians(20), (motion, rv)
            assert MOTION_KIND[motion] == ("turn_cw" if sign < 0 else "turn_ccw")


def test_instructions_use_household_words(medium) -> None:
    texts = [p.instruction.text.lower() for p in medium.pairs if p.part.category in NEW_CATEGORIES]
    words = {t for p in medium.pairs for t in p.instruction.tokens}
    for group in (
        ("tap", "faucet"),
        ("cupboard", "cabinet"),
        ("hob", "stove", "cooker"),
        ("dial", "knob"),
        ("press", "push"),
        ("open", "pull"),
        ("close", "shut"),
    ):
        assert sum(w in words for w in group) >= 2, group
    assert {"drawer", "door", "slide", "lift"} <= words
    assert words & {"second", "third"} and words & {"leftmost", "rightmost", "far"} and words & {"top", "bottom"}
    assert any(t.startswith(("please", "could you", "can you")) for t in texts)
    assert any(t.endswith("?") for t in texts)


def test_crowd_demos_scatter_around_the_expert(small) -> None:
    from dme.dtw_mt import dtw_mt

    vals = []
    for pid, rows in small.crowd_demos_of.items():
        e = small.demos[small.expert_of[pid]].trajectory
        vals += [dtw_mt(small.demos[r].trajectory, e) for r in rows]
    assert 1.0 < np.median(vals) < 12.0
    assert 0.01 < np.mean(np.asarray(vals) > 10) < 0.5


def test_household_view_is_realsense_like(small) -> None:
    for scene in small.scenes.values():
        assert 0.8 * SMALL.points_per_scene <= len(scene.points) <= SMALL.points_per_scene
        assert np.isfinite(scene.points).all()
        d = np.linalg.norm(scene.points - scene.sensor_origin, axis=1)
        assert 0.3 < np.median(d) < 2.0
    background = [np.mean(s.labels == -2) for s in small.scenes.values()]
    assert 0.3 < np.median(background) < 0.95


def test_mixed_pixels_and_glass() -> None:
    """Flying pixels land between a box and the wall behind it only when switched on; glass returns few rays."""
    wall = box([0, 1.0, 0], (1.0, 0.01, 1.0), -2)
    block = box([0, 0.7, 0], (0.1, 0.05, 0.1), 0)
    R = np.stack([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]], axis=1)  # looking along +y
    base = SensorConfig(holes=(0, 0), isolated_dropout=0.0, quantize=False, noise_coeff=1e-5)
    for mixed, want in ((0.0, False), (0.5, True)):
        cfg = SensorConfig(**{**base.__dict__, "mixed_pixels": mixed})
        v = render(np.random.default_rng(0), [wall, block], [block], np.zeros(3), R, 8000, cfg)
        between = np.sum((v.points[:, 1] > 0.66) & (v.points[:, 1] < 0.98) & (np.abs(v.points[:, 1] - 0.65) > 0.01))
        assert (between > 20) == want, between
    pane = box([0, 0.5, 0], (0.3, 0.002, 0.3), 1)
    v = render(np.random.default_rng(0), [wall], [pane], np.zeros(3), R, 5000, base, glass=[pane])
    share = np.mean(v.labels == 1)
    assert 0.03 < share < 0.2  # glass_return = 0.1 of the rays through the pane
    assert REALSENSE.grazing_floor > 0 and REALSENSE.crop and REALSENSE.fov_deg == (87.0, 58.0)


def test_load_dataset_knows_household() -> None:
    from dme.data import DATASET_NAMES, DataError, load_dataset

    assert "household" in DATASET_NAMES
    ds = load_dataset("household", n_objects=3, points_per_scene=3000)
    assert ds.name == "household" and ds.extras["world"] == "household" and len(ds.scenes) == 3
    with pytest.raises(DataError, match="world is given by the dataset name"):
        load_dataset("synthetic", world="household")


# kinds dme.motion may read off an expert whose label says otherwise: a door already wide open, pulled further,
# swings mostly sideways; a lifting sash moves up. Pushes shut with closed fingers (drawers, doors) go in along the
# normal and back out, which a reader of the geometry may call a (long) press: they are left out here, their
# direction is checked by test_each_household_expert_moves_the_way_its_kind_says.
GEOMETRY_ALSO = {"door_pull_open": {"slide"}, "sash_slide_up": {"lift"}}


def test_dme_motion_reads_the_recorded_kind_off_the_experts(medium) -> None:
    """An independent reading: dme.motion.motion_kind of each household expert (in the scene frame) gives the
    pair's MOTION_KIND (or one of the documented geometric alternatives)."""
    from dme.motion import motion_kind
    from dme.trajectory import transform

    n = hit = 0
    for p in medium.pairs:
        if medium.scenes[p.object_id].kind not in HOUSEHOLD_KINDS or p.part.category == "switch":
            continue
        if MOTION_KIND[str(p.motion)] == "push":
            continue
        e = medium.demos[medium.expert_of[p.pair_id]].trajectory
        got = motion_kind(transform(e, p.part.frame), p.part.frame)
        want = {MOTION_KIND[str(p.motion)]} | GEOMETRY_ALSO.get(str(p.motion), set())
        n += 1
        hit += got in want
        if str(p.motion) not in GEOMETRY_ALSO:
            assert got in want, (p.motion, got)
    assert n > 80 and hit == n


@pytest.mark.slow
def test_default_household_counts_and_runtime() -> None:
    """The default household dataset (115 objects, 30k points per scene): every household motion occurs."""
    import time

    t0 = time.perf_counter()
    ds = generate(SyntheticConfig(world="household"))
    elapsed = time.perf_counter() - t0
    s = ds.summary()
    assert s["objects"] == 115 and s["scenes"] == 115 and 350 <= s["pairs"] <= 650
    assert {p.part.category for p in ds.pairs} >= NEW_CATEGORIES
    assert {p.motion for p in ds.pairs} >= set(HOUSEHOLD_MOTIONS) - {"mixer_lift", "mixer_push_down", "sash_slide_up"}
    assert all(len(sc.points) == 30000 for sc in ds.scenes.values())
    assert elapsed < 420  # about 140 s at a load of 8 on 2 cores


def test_a_handle_is_its_own_part_and_moves_with_its_panel() -> None:
    """Each drawer and door has its handle as a separate part, framed on the panel's front where it is now; the
    expert in the handle's frame is the panel's expert (same parameters), seen in the scene frame."""
    from dme.trajectory import transform

    checked = 0
    for kind in ("kitchen cabinet", "chest of drawers", "fridge"):
        for s in range(6):
            model = make_household_object(np.random.default_rng([13, s]), "o", kind)
            for panel, handle in zip(model.parts[:-1], model.parts[1:], strict=True):
                if panel.category not in ("drawer", "door") or handle.category != "handle":
                    continue
                assert handle.variant.startswith(panel.category)
                if panel.category == "door" and "bottom" in panel.variant:
                    continue  # approach tilts differ: the handle's "up" turned with the door
                n = np.array([0, -1.0, 0])  # the panel's current outward normal: the handle's z
                if panel.category == "door":
                    k = panel.frame[:3, :3] @ np.array([panel.params[c] for c in ("kx", "ky", "kz")])
                    n = axis_angle(k, panel.params["angle"]) @ n
                np.testing.assert_allclose(handle.frame[:3, 2], n, atol=1e-9)
                for motion in (f"{panel.category}_pull_open", f"{panel.category}_push_closed"):
                    P = nominal_params(panel, motion, np.random.default_rng(3))
                    a = transform(expert_trajectory(panel, motion, P), panel.frame)
                    b = transform(expert_trajectory(handle, motion, P), handle.frame)
                    np.testing.assert_allclose(a.positions, b.positions, atol=1e-9)
                checked += 1
    assert checked >= 10


def test_demos_start_near_their_part_frame(medium) -> None:
    """Every demo, expert or crowd, comes within 25 cm of its part frame's origin: DTW-MT weighs a waypoint by
    exp(-4/m x its distance to the origin), so a demo that stays far away (a fridge door framed at its closed centre,
    a drawer pulled out half a metre, a crowd demo on a part a metre away) would be close to every other demo, a hub
    every pair retrieves. And no demo is such a hub: none is within DTW-MT 10 of most others."""
    from dme.dtw_mt import dtw_mt_matrix

    nearest = np.array([np.linalg.norm(d.trajectory.positions, axis=1).min() for d in medium.demos])
    assert nearest.max() < 0.25, [medium.demos[i].demo_id for i in np.flatnonzero(nearest >= 0.25)]
    sample = medium.demos[::5]
    D = dtw_mt_matrix([d.trajectory for d in sample], use_cache=False, progress=False)
    close = (D < 10).mean(axis=1)
    assert close.max() < 0.6, [(sample[i].demo_id, round(float(close[i]), 2)) for i in np.argsort(-close)[:5]]
