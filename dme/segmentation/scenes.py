"""Candidates of a dataset's labelled scenes and their overlap with the true parts (shared by ranking training,
multiple segmentations and evaluation).

    from dme.segmentation.scenes import segment_scenes
    segs = segment_scenes(ds, ds.objects)     # {object_id: SceneSegmentation}
    segs["obj001"].iou                        # (candidates, parts) IoU matrix against Scene.labels
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from dme.data.dataset import Dataset
from dme.data.types import Pair, Scene
from dme.segmentation.candidates import SegmentationConfig, SegmentationResult, generate_candidates


@dataclass(eq=False)
class SceneSegmentation:
    scene: Scene
    result: SegmentationResult
    iou: np.ndarray  # (C, P) IoU of candidate c with part p (Scene.part_names order)

    @property
    def candidates(self) -> list:
        return self.result.candidates

    def best_for_part(self, part_index: int) -> tuple[int, float]:
        """(candidate index, IoU) of the candidate overlapping the part most; (-1, 0.0) without candidates."""
        if self.iou.shape[0] == 0:
            return -1, 0.0
        c = int(np.argmax(self.iou[:, part_index]))
        return c, float(self.iou[c, part_index])


def iou_matrix(result: SegmentationResult, labels: np.ndarray, n_parts: int) -> np.ndarray:
    """(C, P) IoU of every candidate (rows of the input cloud) with every labelled part."""
    counts = np.bincount(labels[labels >= 0], minlength=n_parts)[:n_parts]
    out = np.zeros((len(result.candidates), n_parts))
    for i, c in enumerate(result.candidates):
        lab = labels[c.indices]
        inter = np.bincount(lab[lab >= 0], minlength=n_parts)[:n_parts]
        out[i] = inter / np.maximum(len(c) + counts - inter, 1)
    return out


def segment_scene(scene: Scene, config: SegmentationConfig | None = None) -> SceneSegmentation:
    result = generate_candidates(scene.points, scene.sensor_origin, config)
    return SceneSegmentation(scene, result, iou_matrix(result, scene.labels, len(scene.part_names)))


def segment_scenes(
    ds: Dataset, objects: Iterable[str], config: SegmentationConfig | None = None, progress: bool = True
) -> dict[str, SceneSegmentation]:
    """Segment the scenes of ``objects`` (objects without a scene are skipped)."""
    todo = [o for o in objects if o in ds.scenes]
    out: dict[str, SceneSegmentation] = {}
    for oid in tqdm(todo, desc="segmenting scenes", disable=not progress, leave=False):
        out[oid] = segment_scene(ds.scenes[oid], config)
    return out


def part_index(scene: Scene, pair: Pair) -> int:
    """The label index of the pair's part in its scene (-1 when the scene does not name it)."""
    name = pair.part_name or (pair.part.name if pair.part is not None else None)
    return scene.part_names.index(name) if name in scene.part_names else -1
