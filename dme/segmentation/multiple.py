"""Multiple segmentations for training (docs/method.md §3 "Multiple segmentations", the "w/o Mult. Seg." ablation row).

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

Training does this through ``train.multiple_segmentations`` (``dme.model.data.build_fold_data``); the scenes of a
dataset are segmented once and cached (:func:`cached_multiple_segmentations`, npz under ``$DME_CACHE_DIR/multiseg``),
then :func:`restrict` keeps a fold's training objects.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dme.data.dataset import Dataset
from dme.data.types import Demonstration, Pair, Part, Scene
from dme.segmentation.candidates import SegmentationConfig
from dme.segmentation.scenes import SceneSegmentation, part_index, segment_scenes
from dme.trajectory import invert_transform, transform

EXTRA_SUFFIX = "@ms"
CACHE_VERSION = "1"


@dataclass(eq=False)
class MultipleSegmentations:
    extra_pairs: list[Pair]
    extra_demos: list[Demonstration]
    origin: dict[int, int]  # extra pair id → original pair id
    candidate_points: list[np.ndarray]  # part-frame points of every candidate of the training scenes
    candidate_objects: list[str]  # the object of each entry of candidate_points
    candidate_frames: list[np.ndarray] = field(default_factory=list)  # T_scene_cand of each entry (scene context)
    ious: dict[int, float] = field(default_factory=dict)  # extra pair id → IoU of its candidate with the part
    candidate_indices: list[np.ndarray] = field(default_factory=list)  # scene rows of each candidate
    extra_indices: dict[int, np.ndarray] = field(default_factory=dict)  # extra pair id → its candidate's scene rows

    def pretraining_grids(self, ds: Dataset, with_scene: bool = True, progress: bool = False) -> np.ndarray:
        """(n, 2000) compact grids of every candidate (``dme.grids.compact_grids``), with the scene's other points
        and the sensor in the candidate's frame as context when ``with_scene`` — inputs for SDA pre-training
        (built like a training pair's input, :func:`candidate_input`)."""
        out = np.zeros((len(self.candidate_points), 2000), np.float32)
        rows = self.candidate_indices or [None] * len(self.candidate_points)
        items = zip(self.candidate_points, self.candidate_objects, self.candidate_frames, rows, strict=True)
        bar = tqdm(items, total=len(out), desc="candidate grids", disable=not progress, leave=False)
        for i, (pts, oid, T, idx) in enumerate(bar):
            scene = ds.scenes.get(oid) if with_scene else None
            out[i] = candidate_input(pts, T, scene, idx)
        return out


def candidate_context(
    scene: Scene | None, frame: np.ndarray, indices: np.ndarray | None
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The scene's points other than the candidate's rows ``indices`` and the sensor origin, both in the candidate's
    frame: :func:`dme.model.inputs.scene_context` with the candidate in place of the labelled part (a parity test
    checks that the true part's rows and frame give the training pair's own input)."""
    from dme.grids import to_part_frame

    if scene is None:
        return None, None
    keep = np.ones(len(scene.points), bool)
    if indices is not None:
        keep[np.asarray(indices, np.int64)] = False
    pts = to_part_frame(scene.points[keep], frame)
    origin = to_part_frame(scene.sensor_origin[None], frame)[0]
    return pts, origin


def candidate_input(
    points: np.ndarray, frame: np.ndarray, scene: Scene | None, indices: np.ndarray | None
) -> np.ndarray:
    """(2000,) compact grids of a candidate (part-frame ``points``), with its scene as context when ``scene``."""
    from dme.grids import compact_grids

    ctx, origin = candidate_context(scene, frame, indices)
    return compact_grids(points, ctx, origin)


@dataclass(frozen=True, eq=False)
class _SceneRecord:
    """What multiple segmentations needs of one segmented scene (and what the cache stores)."""

    indices: list[np.ndarray]  # scene rows of each candidate
    frames: np.ndarray  # (C, 4, 4) T_scene_cand
    iou: np.ndarray  # (C, P) IoU with the scene's labelled parts


def _record(ss: SceneSegmentation) -> _SceneRecord:
    c = ss.candidates
    frames = np.stack([x.frame for x in c]) if c else np.zeros((0, 4, 4))
    return _SceneRecord([np.asarray(x.indices, np.int64) for x in c], np.asarray(frames, np.float64), ss.iou)


def _part_points(scene: Scene, rows: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """:meth:`Candidate.part_points` from the scene rows (the segmenter keeps the cloud as float32)."""
    pts = np.ascontiguousarray(scene.points, np.float32)[rows]
    R, t = frame[:3, :3], frame[:3, 3]
    return ((pts - t) @ R).astype(np.float32)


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
    return _from_records(ds, objs, {o: _record(s) for o, s in segs.items()}, min_iou)


def _from_records(
    ds: Dataset, objs: list[str], records: dict[str, _SceneRecord], min_iou: float
) -> MultipleSegmentations:
    next_id = max((p.pair_id for p in ds.pairs), default=-1) + 1
    extra_pairs: list[Pair] = []
    extra_demos: list[Demonstration] = []
    origin: dict[int, int] = {}
    ious: dict[int, float] = {}
    extra_rows: dict[int, np.ndarray] = {}
    objset = set(objs)
    for p in ds.pairs:
        if p.object_id not in objset or p.object_id not in records or p.part is None:
            continue
        rec, scene = records[p.object_id], ds.scenes[p.object_id]
        k = part_index(scene, p)
        if k < 0 or rec.iou.shape[0] == 0:
            continue
        c = int(np.argmax(rec.iou[:, k]))
        iou = float(rec.iou[c, k])
        if iou < min_iou:
            continue
        frame = rec.frames[c]
        pts = _part_points(scene, rec.indices[c], frame)
        part = Part(f"{p.part.name}{EXTRA_SUFFIX}", pts, frame, category=p.part.category)
        new = replace(p, pair_id=next_id, part=part, grid=None, part_name=part.name)
        origin[next_id] = p.pair_id
        ious[next_id] = iou
        extra_rows[next_id] = rec.indices[c]
        T = invert_transform(frame) @ p.part.frame  # part frame → candidate frame
        for i in ds.crowd_demos_of.get(p.pair_id, []):
            d = ds.demos[i]
            extra_demos.append(Demonstration(f"{d.demo_id}{EXTRA_SUFFIX}", next_id, transform(d.trajectory, T)))
        extra_pairs.append(new)
        next_id += 1
    points: list[np.ndarray] = []
    owners: list[str] = []
    frames: list[np.ndarray] = []
    rows: list[np.ndarray] = []
    for oid in objs:
        if oid in records:
            rec = records[oid]
            for idx, frame in zip(rec.indices, rec.frames, strict=True):
                points.append(_part_points(ds.scenes[oid], idx, frame))
                owners.append(oid)
                frames.append(frame)
                rows.append(idx)
    return MultipleSegmentations(extra_pairs, extra_demos, origin, points, owners, frames, ious, rows, extra_rows)


def restrict(ms: MultipleSegmentations, objects: Iterable[str]) -> MultipleSegmentations:
    """The part of ``ms`` that belongs to ``objects`` (e.g. a fold's training objects); ids are kept."""
    keep = set(objects)
    pairs = [p for p in ms.extra_pairs if p.object_id in keep]
    ids = {p.pair_id for p in pairs}
    sel = [i for i, o in enumerate(ms.candidate_objects) if o in keep]
    return MultipleSegmentations(
        extra_pairs=pairs,
        extra_demos=[d for d in ms.extra_demos if d.pair_id in ids],
        origin={k: v for k, v in ms.origin.items() if k in ids},
        candidate_points=[ms.candidate_points[i] for i in sel],
        candidate_objects=[ms.candidate_objects[i] for i in sel],
        candidate_frames=[ms.candidate_frames[i] for i in sel] if ms.candidate_frames else [],
        ious={k: v for k, v in ms.ious.items() if k in ids},
        candidate_indices=[ms.candidate_indices[i] for i in sel] if ms.candidate_indices else [],
        extra_indices={k: v for k, v in ms.extra_indices.items() if k in ids},
    )


# ---- a cache of the scene segmentation of a whole dataset -----------------------------------------------------


def default_cache_dir() -> Path:
    """``$DME_CACHE_DIR/multiseg`` if set, else ``~/.cache/dme/multiseg``."""
    env = os.environ.get("DME_CACHE_DIR")
    return Path(env) / "multiseg" if env else Path.home() / ".cache" / "dme" / "multiseg"


def cache_key(ds: Dataset, config: SegmentationConfig) -> str:
    """sha256 over the cache version, the dataset content, its scenes and the segmentation config."""
    h = hashlib.sha256(f"multiseg|{CACHE_VERSION}|{ds.content_hash}|{config!r}".encode())
    for oid in sorted(ds.scenes):
        sc = ds.scenes[oid]
        h.update(f"|{oid}|{len(sc.points)}|{','.join(sc.part_names)}|".encode())
        h.update(np.ascontiguousarray(sc.points).tobytes())
        h.update(np.ascontiguousarray(sc.labels).tobytes())
        h.update(np.ascontiguousarray(sc.sensor_origin, np.float64).tobytes())
    return h.hexdigest()


def _save_records(path: Path, records: dict[str, _SceneRecord]) -> None:
    objs = sorted(records)
    n_cand = np.array([len(records[o].indices) for o in objs], np.int64)
    lengths = np.array([len(i) for o in objs for i in records[o].indices], np.int64)
    rows = [i for o in objs for i in records[o].indices]
    arrays = {
        "objects": np.array(objs, dtype=str),
        "n_candidates": n_cand,
        "lengths": lengths,
        "indices": np.concatenate(rows).astype(np.int64) if rows else np.zeros(0, np.int64),
        "frames": np.concatenate([records[o].frames for o in objs]) if objs else np.zeros((0, 4, 4)),
        "n_parts": np.array([records[o].iou.shape[1] for o in objs], np.int64),
        "iou": np.concatenate([records[o].iou.reshape(-1) for o in objs]) if objs else np.zeros(0),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _load_records(path: Path) -> dict[str, _SceneRecord]:
    with np.load(path, allow_pickle=False) as z:
        objs, n_cand, lengths = z["objects"].tolist(), z["n_candidates"], z["lengths"]
        indices, frames, n_parts, iou = z["indices"], z["frames"], z["n_parts"], z["iou"]
    rows = np.split(indices, np.cumsum(lengths)[:-1]) if len(lengths) else []
    out: dict[str, _SceneRecord] = {}
    c0 = i0 = 0
    for o, c, p in zip(objs, n_cand.tolist(), n_parts.tolist(), strict=True):
        out[o] = _SceneRecord(list(rows[c0 : c0 + c]), frames[c0 : c0 + c], iou[i0 : i0 + c * p].reshape(c, p))
        c0 += c
        i0 += c * p
    return out


_MEMO: dict[tuple[str, float], MultipleSegmentations] = {}


def cached_multiple_segmentations(
    ds: Dataset,
    config: SegmentationConfig | None = None,
    min_iou: float = 0.5,
    cache_dir: str | Path | None = None,
    use_cache: bool = True,
    progress: bool = True,
) -> MultipleSegmentations:
    """:func:`multiple_segmentations` of every object with a scene, its segmentation cached on disk (npz, no pickle)
    under ``cache_dir`` (default :func:`default_cache_dir`) and in memory. A scene's candidates depend on that scene
    only, so a fold takes :func:`restrict` of this to its training objects without seeing the other scenes."""
    cfg = config or SegmentationConfig()
    key = cache_key(ds, cfg)
    if use_cache and (key, min_iou) in _MEMO:
        return _MEMO[(key, min_iou)]
    objs = sorted(o for o in ds.objects if o in ds.scenes)
    path = (Path(cache_dir) if cache_dir is not None else default_cache_dir()) / f"segments-{key}.npz"
    records: dict[str, _SceneRecord] | None = None
    if use_cache and path.is_file():
        try:
            records = _load_records(path)
        except (OSError, ValueError, KeyError):
            records = None
        if records is not None and sorted(records) != objs:
            records = None
    if records is None:
        segs = segment_scenes(ds, objs, cfg, progress)
        records = {o: _record(s) for o, s in segs.items()}
        if use_cache:
            _save_records(path, records)
    ms = _from_records(ds, objs, records, min_iou)
    if use_cache:
        _MEMO[(key, min_iou)] = ms
    return ms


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
