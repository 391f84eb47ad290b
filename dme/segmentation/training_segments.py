"""What a segment database is built from: the segments, instructions and feature-training candidates of the
training objects of a dataset (offline, in the index builder).

    from dme.segmentation.training_segments import build_segment_database
    from dme.segmentation.tuning import tune_ranking_config
    db = build_segment_database(ds, training_objects)                           # the default constants
    db = build_segment_database(ds, training_objects, tune=tune_ranking_config)  # constants chosen on them

The tuner is passed in (:mod:`.tuning` builds on this module, not the other way round).

Run the tests: ``pytest tests/segmentation/test_spatial_and_tuning.py tests/segmentation/test_ranking.py``.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import sparse

from dme.data.dataset import Dataset
from dme.data.types import Pair
from dme.segmentation.candidates import SegmentationConfig
from dme.segmentation.ranking_config import RankingConfig
from dme.segmentation.scene_features import candidate_features, fit_feature_weights
from dme.segmentation.scenes import SceneSegmentation, part_index, segment_scenes
from dme.segmentation.segment_database import SegmentDatabase


@dataclass(eq=False)
class TrainingSegments:
    """What a segment database is built from (see :func:`collect_training_segments`)."""

    points: list[np.ndarray]  # part-frame points per segment
    manipulable: list[bool]
    names: list[str]  # "objNNN/part" (labelled), "objNNN/part@candK" (matched candidate), "objNNN/candK" (negative)
    instructions: list[tuple[int, tuple[str, ...]]]  # (segment index, tokens)
    instruction_objects: list[str]
    feature_objects: list[str]  # the object of each block of feats / labels
    feats: list[np.ndarray]  # per training scene: (C, N_FEATURES) candidate features
    labels: list[np.ndarray]  # per training scene: (C,) bool, IoU ≥ positive_iou with a labelled part

    @property
    def segment_objects(self) -> list[str]:
        return [n.split("/", 1)[0] for n in self.names]


def collect_training_segments(
    ds: Dataset,
    objects: Iterable[str],
    config: RankingConfig | None = None,
    segmentations: dict[str, SceneSegmentation] | None = None,
    seg_config: SegmentationConfig | None = None,
    max_negatives_per_scene: int = 15,
    include_matched_candidates: bool = True,
    seed: int = 0,
    progress: bool = True,
) -> TrainingSegments:
    """The segments, instructions and feature-training candidates of :func:`build_segment_database`."""
    cfg = config or RankingConfig()
    objs = sorted(set(objects))
    segs = segmentations if segmentations is not None else segment_scenes(ds, objs, seg_config, progress)
    out = TrainingSegments([], [], [], [], [], [], [], [])
    by_part: dict[tuple[str, str], list[Pair]] = {}
    for p in ds.pairs_of_objects(set(objs)):
        if p.part is not None:
            by_part.setdefault((p.object_id, p.part_name or p.part.name), []).append(p)

    def add(points: np.ndarray, manip: bool, name: str, pairs: Sequence[Pair] = ()) -> None:
        idx = len(out.points)
        out.points.append(points)
        out.manipulable.append(manip)
        out.names.append(name)
        for q in pairs:
            out.instructions.append((idx, tuple(q.instruction.tokens)))
            out.instruction_objects.append(q.object_id)

    for key, pairs in sorted(by_part.items()):
        add(pairs[0].part.points, True, f"{key[0]}/{key[1]}", pairs)  # type: ignore[union-attr]
        if include_matched_candidates and key[0] in segs:
            ss = segs[key[0]]
            k = part_index(ss.scene, pairs[0])
            if k >= 0:
                c, iou = ss.best_for_part(k)
                if c >= 0 and iou >= cfg.positive_iou:
                    add(ss.candidates[c].part_points(), True, f"{key[0]}/{key[1]}@cand{c}", pairs)
    for oid in objs:
        if oid not in segs:
            continue
        ss = segs[oid]
        if not ss.candidates:
            continue
        best = ss.iou.max(axis=1) if ss.iou.shape[1] else np.zeros(len(ss.candidates))
        neg = np.flatnonzero(best < cfg.negative_iou)
        if neg.size > max_negatives_per_scene:  # drawn per object: a database of a subset is a subset of the database
            rng = np.random.default_rng([seed, zlib.crc32(oid.encode())])
            neg = np.sort(rng.choice(neg, max_negatives_per_scene, replace=False))
        for c in neg:
            add(ss.candidates[c].part_points(), False, f"{oid}/cand{c}")
        out.feats.append(candidate_features(ss.scene.points, ss.candidates, ss.scene.sensor_origin))
        out.labels.append(best >= cfg.positive_iou)
        out.feature_objects.append(oid)
    return out


def database_from_training_segments(
    ts: TrainingSegments,
    config: RankingConfig | None = None,
    objects: Iterable[str] | None = None,
    grids: sparse.csr_matrix | None = None,
) -> SegmentDatabase:
    """A :class:`SegmentDatabase` from collected segments, optionally only those of ``objects`` (``grids``: the
    precomputed :func:`~.grid_features.sparse_grids` of all of ``ts.points``, row-sliced instead of recomputed)."""
    keep_obj = None if objects is None else set(objects)
    seg_obj = ts.segment_objects
    keep = [i for i in range(len(ts.points)) if keep_obj is None or seg_obj[i] in keep_obj]
    new_index = {old: new for new, old in enumerate(keep)}
    instructions = [(new_index[i], t) for i, t in ts.instructions if i in new_index]
    db = SegmentDatabase.from_segments(
        [ts.points[i] for i in keep],
        [ts.manipulable[i] for i in keep],
        instructions,
        config,
        [ts.names[i] for i in keep],
        grids=None if grids is None else grids[keep],
    )
    fi = [k for k, o in enumerate(ts.feature_objects) if keep_obj is None or o in keep_obj]
    if fi:
        db.feature_weights = fit_feature_weights(
            np.concatenate([ts.feats[k] for k in fi]), np.concatenate([ts.labels[k] for k in fi])
        )
    return db


def build_segment_database(
    ds: Dataset,
    objects: Iterable[str],
    config: RankingConfig | None = None,
    seg_config: SegmentationConfig | None = None,
    segmentations: dict[str, SceneSegmentation] | None = None,
    max_negatives_per_scene: int = 15,
    include_matched_candidates: bool = True,
    seed: int = 0,
    progress: bool = True,
    tune: Callable[..., tuple[RankingConfig, Any]] | None = None,
) -> SegmentDatabase:
    """The ranking database from the training ``objects`` of ``ds``.

    Segments: every labelled training part (``Pair.part.points``, with the instructions of all its pairs); with
    ``include_matched_candidates`` also each part's best candidate (IoU ≥ ``positive_iou``, in its own frame, with
    the same instructions — the multiple-segmentations idea applied to ranking); up to ``max_negatives_per_scene``
    candidates per training scene that overlap no part (IoU < ``negative_iou``) as non-manipulable segments. The
    feature weights are fitted on all candidates of the training scenes. ``tune``: a tuner that chooses the ranking
    constants by leave-objects-out on these training objects, e.g. :func:`dme.segmentation.tuning.tune_ranking_config`
    (passed in: tuning imports this module).
    """
    cfg = config or RankingConfig()
    objs = sorted(set(objects))
    segs = segmentations if segmentations is not None else segment_scenes(ds, objs, seg_config, progress)
    ts = collect_training_segments(
        ds, objs, cfg, segs, max_negatives_per_scene=max_negatives_per_scene,
        include_matched_candidates=include_matched_candidates, seed=seed, progress=progress,
    )  # fmt: skip
    if tune is not None:
        cfg, _ = tune(ds, objs, segs, cfg, training_segments=ts, progress=progress)
    db = database_from_training_segments(ts, cfg)
    db.segmentation = seg_config or SegmentationConfig()
    return db
