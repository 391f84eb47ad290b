"""Multiple segmentations (second correct segmentation, re-expressed demos) and the Table-II report, on a tiny
labelled dataset of two toy scenes."""

from __future__ import annotations

import numpy as np
import pytest

from dme.data.dataset import Dataset
from dme.data.types import Demonstration, Instruction, Manual, Pair, Part, Trajectory
from dme.segmentation.candidates import SegmentationConfig
from dme.segmentation.evaluate import report_markdown, segmentation_report
from dme.segmentation.frames import part_frame, to_part_frame
from dme.segmentation.multiple import multiple_segmentations, with_multiple_segmentations
from dme.segmentation.toy import toy_scene
from dme.trajectory import invert_transform, transform

TEXTS = ("pull the lever down", "open the door with the handle")


def _trajectory(k: int) -> Trajectory:
    pos = np.array([[0.0, 0.02 * k, 0.06], [0.01, 0.0, 0.01], [0.0, -0.03, 0.0], [0.0, -0.05, 0.04]])
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (4, 1))
    return Trajectory(np.array([0, 1, 1, 0], np.int8), pos, quat)


@pytest.fixture(scope="module")
def toy_dataset() -> Dataset:
    scenes, pairs, demos, manuals = {}, [], [], []
    for o, (oid, seed) in enumerate((("a", 1), ("b", 2))):
        scene = toy_scene("box_lever_handle", 80_000, seed=seed)
        scene = type(scene)(oid, scene.points, scene.labels, scene.part_names, scene.sensor_origin, kind="box")
        scenes[oid] = scene
        for k, name in enumerate(scene.part_names):
            pts = scene.points[scene.labels == k]
            T = part_frame(pts, np.array([0.0, -1.0, 0.0]), scene.sensor_origin)
            pid = 2 * o + k
            part = Part(name, to_part_frame(pts, T), T, category=name)
            pairs.append(Pair(pid, oid, Instruction(TEXTS[k]), part, part_name=name))
            demos.append(Demonstration(f"{oid}-{k}-crowd", pid, _trajectory(k)))
        manuals.append(Manual(f"{oid}:m", oid, (2 * o + 1, 2 * o)))
    for p in pairs:
        demos.append(Demonstration(f"{p.object_id}-{p.pair_id}-expert", p.pair_id, _trajectory(p.pair_id % 2), True))
    return Dataset("toy", {"a": 1, "b": 2}, pairs, demos, manuals, scenes)


def test_second_segmentation_and_reexpressed_demos(toy_dataset: Dataset) -> None:
    ds = toy_dataset
    ms = multiple_segmentations(ds, ["a", "b"], progress=False)
    assert len(ms.extra_pairs) == 4 and all(iou >= 0.5 for iou in ms.ious.values())
    assert len(ms.extra_demos) == 4
    for extra in ms.extra_pairs:
        orig = ds.pair_by_id[ms.origin[extra.pair_id]]
        assert extra.instruction == orig.instruction and extra.object_id == orig.object_id
        d_orig = ds.demos[ds.crowd_demos_of[orig.pair_id][0]].trajectory
        d_new = next(d for d in ms.extra_demos if d.pair_id == extra.pair_id).trajectory
        # the same motion in the scene: T_cand · τ_cand == T_part · τ_part
        a, b = transform(d_new, extra.part.frame), transform(d_orig, orig.part.frame)
        np.testing.assert_allclose(a.positions, b.positions, atol=1e-9)
        np.testing.assert_allclose(np.abs(np.sum(a.orientations * b.orientations, axis=1)), 1.0, atol=1e-9)
        # the candidate frame is close to the labelled one (same convention)
        assert np.linalg.norm(extra.part.frame[:3, 3] - orig.part.frame[:3, 3]) < 0.02
        assert extra.part.frame[:3, 2] @ orig.part.frame[:3, 2] > 0.95
    assert len(ms.candidate_points) == len(ms.candidate_objects) == len(ms.candidate_frames) > 4
    grids = ms.pretraining_grids(ds)
    assert grids.shape == (len(ms.candidate_points), 2000) and np.all(grids.max(axis=1) > 0)
    aug = with_multiple_segmentations(ds, ms)
    assert len(aug.pairs) == 8 and aug.extras["multiple_segmentations"] == ms.origin
    expert = [d.expert for d in aug.demos]
    assert expert == sorted(expert)  # crowd demos first, expert ones last


def test_segmentation_report_with_oracle_predictor(toy_dataset: Dataset) -> None:
    ds = toy_dataset

    def oracle(pair: Pair, part: Part, indices: np.ndarray) -> Trajectory:  # the expert demo, in the candidate frame
        expert = ds.demos[ds.expert_of[pair.pair_id]].trajectory
        return transform(expert, invert_transform(part.frame) @ pair.part.frame)

    # the toy scenes' noise is 1 mm, isotropic: no range-dependent background band (with it, one of object a's 31
    # candidates goes, which moves the one-object ranking database enough to lose both of b's pairs)
    seg = SegmentationConfig(plane_noise_1m=0.0)
    report = segmentation_report(ds, held_out={"b"}, seg_config=seg, predict=oracle, progress=False)
    overall = report["overall"]
    assert overall["pairs"] == 2
    assert overall["segmentation"] == 100.0 and overall["ranking"] == 100.0 and overall["manual_ranking"] == 100.0
    assert overall["trajectory"] == 100.0
    assert all(r["dtw_mt"] < 1e-6 for r in report["rows"])
    assert "| **all** |" in report_markdown(report)


def test_model_predictor_context_leaves_the_candidate_out(toy_dataset: Dataset) -> None:
    """The end-to-end predictor builds a candidate's input as training does: the scene's *other* points only."""
    from types import SimpleNamespace

    from dme.segmentation.evaluate import model_predictor

    ds = toy_dataset
    seen: dict[str, int] = {}

    class Model:
        config = SimpleNamespace(train=SimpleNamespace(use_scene=True))

        def trajectory_inputs(self, trajs: list[Trajectory]) -> np.ndarray:
            return np.zeros((len(trajs), 3), np.float32)

        def embed_trajectories(self, x: np.ndarray) -> np.ndarray:
            return np.eye(len(x), 3, dtype=np.float32)

        def pair_inputs(
            self, points: np.ndarray, tokens: list[str], scene_points: np.ndarray, sensor_origin: np.ndarray
        ):
            seen["scene_points"] = len(scene_points)
            return np.zeros((1, 3), np.float32), np.zeros((1, 1), np.float32)

        def embed_pairs(self, pc: np.ndarray, bow: np.ndarray) -> np.ndarray:
            return np.ones((1, 3), np.float32)

    pair = next(p for p in ds.pairs if p.object_id == "b" and p.part is not None)
    scene = ds.scenes[pair.object_id]
    indices = np.flatnonzero(scene.labels == scene.part_names.index(pair.part_name or pair.part.name))
    predict = model_predictor(Model(), ds, {o for o in {q.object_id for q in ds.pairs} if o != "b"})
    predict(pair, pair.part, indices)
    assert seen["scene_points"] == len(scene.points) - len(indices) > 0
