"""Network inputs built exactly the same way in training and at serving time.

* point cloud: ``coarse`` — the 1000-d 10³ grid (the real pack ships CJ's grids; else :func:`dme.grids.coarse_grid`);
  ``compact`` — the 2000-d :func:`dme.grids.compact_grids` of the part's points, with the scene's other points and
  the sensor origin (both mapped into the part frame) when the dataset has scenes;
* language: the bag of words over the training-side vocabulary (unknown words counted in ``<unk>``);
* trajectory: :func:`dme.trajectory.encode` (150-d).

:class:`Normalization` holds the input scaling constants (saved as ``normalization.json``): the point-cloud
features are multiplied by ``pc_scale``; trajectories are z-scored per dimension.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dme.data.dataset import Dataset
from dme.data.types import Pair, Scene
from dme.grids import compact_grids, to_part_frame
from dme.language import Vocabulary

_TRAJ_CACHE: dict[str, np.ndarray] = {}
_PC_CACHE: dict[tuple[str, int, str, bool], np.ndarray] = {}  # (content hash, pair id, mode, use_scene)


@dataclass(frozen=True)
class Normalization:
    pc_features: str  # "coarse" | "compact"
    pc_scale: float
    traj_mean: np.ndarray  # (150,)
    traj_std: np.ndarray  # (150,)

    def pc(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, np.float32) * np.float32(self.pc_scale)).astype(np.float32)

    def traj(self, x: np.ndarray) -> np.ndarray:
        return ((np.asarray(x, np.float32) - self.traj_mean) / self.traj_std).astype(np.float32)

    def to_json(self) -> str:
        return json.dumps(
            {
                "pc_features": self.pc_features,
                "pc_scale": self.pc_scale,
                "traj_mean": self.traj_mean.tolist(),
                "traj_std": self.traj_std.tolist(),
            },
            indent=1,
        )

    @classmethod
    def from_json(cls, text: str) -> Normalization:
        d = json.loads(text)
        unknown = set(d) - {"pc_features", "pc_scale", "traj_mean", "traj_std"}
        if unknown:
            raise KeyError(f"normalization.json: unknown keys {sorted(unknown)}")
        return cls(
            d["pc_features"],
            float(d["pc_scale"]),
            np.asarray(d["traj_mean"], np.float32),
            np.asarray(d["traj_std"], np.float32),
        )

    @classmethod
    def fit(cls, pc_features: str, pc_raw: np.ndarray, traj_raw: np.ndarray, standardize: bool) -> Normalization:
        m = float(np.max(pc_raw)) if pc_raw.size else 1.0
        if standardize:
            mean = traj_raw.mean(0).astype(np.float32)
            std = np.maximum(traj_raw.std(0), 1e-2).astype(np.float32)  # floor: constant dims (padding, one-hot)
        else:
            mean = np.zeros(traj_raw.shape[1], np.float32)
            std = np.ones(traj_raw.shape[1], np.float32)
        return cls(pc_features, 1.0 / m if m > 0 else 1.0, mean, std)


def resolve_pc_features(ds: Dataset, mode: str) -> str:
    if mode != "auto":
        return mode
    return "compact" if all(p.part is not None for p in ds.pairs) else "coarse"


def scene_context(scene: Scene | None, pair: Pair) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The scene's points other than this pair's part, and the sensor origin, both in the part frame."""
    if scene is None or pair.part is None:
        return None, None
    name = pair.part_name or pair.part.name
    keep = np.ones(len(scene.points), bool)
    if name in scene.part_names:
        keep = scene.labels != scene.part_names.index(name)
    pts = to_part_frame(scene.points[keep], pair.part.frame)
    origin = to_part_frame(scene.sensor_origin[None], pair.part.frame)[0]
    return pts, origin


def raw_pc_feature(ds: Dataset | None, pair: Pair, mode: str, use_scene: bool = True) -> np.ndarray:
    """Un-normalised point-cloud input of one pair (1000-d ``coarse`` or 2000-d ``compact``)."""
    if mode == "coarse":
        from dme.features import coarse_grid

        return coarse_grid(pair).reshape(-1).astype(np.float32)
    if pair.part is None:
        raise ValueError(f"pair {pair.pair_id}: compact grids need the part's points (the dataset has only grids)")
    scene = ds.scenes.get(pair.object_id) if (ds is not None and use_scene) else None
    scene_pts, origin = scene_context(scene, pair)
    return compact_grids(pair.part.points, scene_pts, origin)


def raw_pc_features(ds: Dataset, pair_ids: Sequence[int], mode: str, use_scene: bool = True) -> np.ndarray:
    """(len(pair_ids), D_p) un-normalised point-cloud inputs (cached per dataset content, pair and mode)."""
    dim = 1000 if mode == "coarse" else 2000
    if not pair_ids:
        return np.zeros((0, dim), np.float32)
    h = ds.content_hash
    rows = []
    for p in pair_ids:
        key = (h, int(p), mode, use_scene)
        if key not in _PC_CACHE:
            _PC_CACHE[key] = raw_pc_feature(ds, ds.pair_by_id[p], mode, use_scene)
        rows.append(_PC_CACHE[key])
    return np.stack(rows).astype(np.float32)


def bag_of_words(vocab: Vocabulary, token_lists: Sequence[Sequence[str]]) -> np.ndarray:
    if not token_lists:
        return np.zeros((0, len(vocab)), np.float32)
    return vocab.bag_of_words_batch(list(token_lists)).astype(np.float32)


def demo_encodings(ds: Dataset) -> np.ndarray:
    """(n_demos, 150) encodings of every demo of ``ds`` (cached per dataset content)."""
    key = ds.content_hash
    if key not in _TRAJ_CACHE:
        from dme.trajectory import encode_batch

        _TRAJ_CACHE[key] = encode_batch([d.trajectory for d in ds.demos])
    return _TRAJ_CACHE[key]
