"""Multiple segmentations for training (method.md §3 "Multiple segmentations", the "w/o Mult. Seg." ablation row).

    from dme.segmentation.multiple import multiple_segmentations, with_multiple_segmentations
    ms = multiple_segmentations(ds, training_objects)
    ms.extra_pairs, ms.extra_demos    # a second correct segmentation per training pair, its demos re-expressed
    ms.candidate_points               # every candidate of the training scenes (part frame) for SDA pre-training
    ds_aug = with_multiple_segmentations(ds, ms)   # the dataset plus the extra pairs/demos (ids in extras)

For each training pair whose object has a labelled scene, the candidate with the highest IoU with the true part
(IoU ≥ ``min_iou`` = 0.5) becomes a second segmentation of that part: a new :class:`Pair` with the same object and
instruction, the candidate's points in the candidate's own frame (``Part.frame = T_scene_cand``), and a copy of
each of the pair's crowd demonstrations re-expressed in that frame:
``τ_cand = T_cand⁻¹ · T_part · τ_part`` (:func:`dme.trajectory.transform`). The paper does not say how the
automatic segmentation is matched to the expert one; best IoU ≥ 0.5 is our choice.

How to train with it (the model owner's side):

* "Our model": for each fold, add the extra pairs of that fold's *training* objects (``ms.origin`` maps an extra
  pair id to its original pair) to the training pairs, with their re-expressed crowd demos; pre-train the
  point-cloud auto-encoder on the compact grids of ``ms.candidate_points`` of the training objects (plus the
  training parts). Never evaluate on extra pairs; test pairs stay the expert segmentations.
* "w/o Mult. Seg.": the same run without the extra pairs and without the candidate grids.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field, replace

import numpy as np

from dme.data.dataset import Dataset
from dme.data.types import Demonstration, Pair, Part
from dme.segmentation.candidates import SegmentationConfig
from dme.segmentation.scenes import SceneSegmentation, part_index, segment_scenes
from dme.trajectory import invert_transform, transform

EXTRA_SUFFIX = "@ms"


@dataclass(eq=False)
class MultipleSegmentations:
    extra_pairs: list[Pair]
    extra_demos: list[Demonstration]
    origin: dict[int, int]  # extra pair id → original pair id
    candidate_points: list[np.ndarray]  # part-frame points of every candidate of the training scenes
    candidate_objects: list[str]  # the object of each entry of candidate_points
    candidate_frames: list[np.ndarray] = field(default_factory=list)  # T_scene_cand of each entry (scene context)
    ious: dict[int, float] = field(default_factory=dict)  # extra pair id → IoU of its candidate with the part

    def pretraining_grids(self, ds: Dataset, with_scene: bool = True) -> np.ndarray:
        """(n, 2000) compact grids of every candidate (``dme.grids.compact_grids``), with the scene's points and
        the sensor in the candidate's frame as context when ``with_scene`` — inputs for SDA pre-training."""
        from dme.grids import compact_grids, to_part_frame

        out = np.zeros((len(self.candidate_points), 2000), np.float32)
        for i, (pts, oid, T) in enumerate(
            zip(self.candidate_points, self.candidate_objects, self.candidate_frames, strict=True)
        ):
            scene = ds.scenes.get(oid) if with_scene else None
            if scene is None:
                out[i] = compact_grids(pts)
            else:
                origin = to_part_frame(scene.sensor_origin[None], T)[0]
                out[i] = compact_grids(pts, to_part_frame(scene.points, T), origin)
        return out


def multiple_segmentations(
    ds: Dataset,
    objects: Iterable[str],
    config: SegmentationConfig | None = None,
    min_iou: float = 0.5,
    segmentations: dict[str, SceneSegmentation] | None = None,
    progress: bool = True,
) -> MultipleSegmentations:
    """Second segmentations of the pairs of ``objects`` and all their scenes' candidates (see the docstring)."""
    objs = sorted(set(objects))
    segs = segmentations if segmentations is not None else segment_scenes(ds, objs, config, progress)
    next_id = max((p.pair_id for p in ds.pairs), default=-1) + 1
    extra_pairs: list[Pair] = []
    extra_demos: list[Demonstration] = []
    origin: dict[int, int] = {}
    ious: dict[int, float] = {}
    for p in ds.pairs_of_objects(set(objs)):
        if p.object_id not in segs or p.part is None:
            continue
        ss = segs[p.object_id]
        k = part_index(ss.scene, p)
        if k < 0:
            continue
        c, iou = ss.best_for_part(k)
        if c < 0 or iou < min_iou:
            continue
        cand = ss.candidates[c]
        part = Part(f"{p.part.name}{EXTRA_SUFFIX}", cand.part_points(), cand.frame, category=p.part.category)
        new = replace(p, pair_id=next_id, part=part, grid=None, part_name=part.name)
        origin[next_id] = p.pair_id
        ious[next_id] = iou
        T = invert_transform(cand.frame) @ p.part.frame  # part frame → candidate frame
        for i in ds.crowd_demos_of.get(p.pair_id, []):
            d = ds.demos[i]
            extra_demos.append(Demonstration(f"{d.demo_id}{EXTRA_SUFFIX}", next_id, transform(d.trajectory, T)))
        extra_pairs.append(new)
        next_id += 1
    points: list[np.ndarray] = []
    owners: list[str] = []
    frames: list[np.ndarray] = []
    for oid in objs:
        if oid in segs:
            for cand in segs[oid].candidates:
                points.append(cand.part_points())
                owners.append(oid)
                frames.append(cand.frame)
    return MultipleSegmentations(extra_pairs, extra_demos, origin, points, owners, frames, ious)


def with_multiple_segmentations(ds: Dataset, ms: MultipleSegmentations) -> Dataset:
    """A copy of ``ds`` with the extra pairs and demos appended; ``extras["multiple_segmentations"]`` maps each
    extra pair id to its original pair id (so harnesses can keep them out of test folds)."""
    n_crowd = sum(not d.expert for d in ds.demos)
    demos = ds.demos[:n_crowd] + ms.extra_demos + ds.demos[n_crowd:]  # crowd demos first, expert ones last
    extras = dict(ds.extras)
    extras["multiple_segmentations"] = dict(ms.origin)
    return Dataset(
        name=ds.name,
        folds=dict(ds.folds),
        pairs=ds.pairs + ms.extra_pairs,
        demos=demos,
        manuals=list(ds.manuals),
        scenes=ds.scenes,
        description=ds.description,
        extras=extras,
    )
