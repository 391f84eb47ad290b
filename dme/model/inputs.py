"""Network inputs built exactly the same way in training and at serving time.

* point cloud: ``coarse`` — the 1000-d 10³ grid (the real pack ships CJ's grids; else
  :func:`dme.grids.coarse_grid`); ``compact`` — the 2000-d :func:`dme.grids.compact_grids` of the part's points,
  with the scene's other points and the sensor origin (both mapped into the part frame) when the dataset has scenes;
* language (``model.language``, :func:`language_inputs`): ``bow`` — the bag of words over the training-side
  vocabulary (unknown words counted in ``<unk>``); ``minilm`` — the 384-d sentence embedding of
  :mod:`dme.language_encoder` (open vocabulary); ``both`` — the two concatenated, bag of words first;
* trajectory: :func:`dme.trajectory.encode` (150-d).

:class:`Normalization` holds the input scaling constants (saved as ``normalization.json``): the point-cloud
features are scaled as ``train.pc_norm`` says (``max``: multiplied by ``pc_scale``; ``l2``/``l2-center``: unit
rows, centred or not, then scaled); trajectories are z-scored per dimension.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dme.data.dataset import Dataset
from dme.data.types import Instruction, Pair, Scene
from dme.grids import compact_grids, to_part_frame
from dme.language import Vocabulary
from dme.model.config import LANGUAGES, PC_NORMS

_TRAJ_CACHE: dict[str, np.ndarray] = {}
_PC_CACHE: dict[tuple[str, int, str, bool], np.ndarray] = {}  # (content hash, pair id, mode, use_scene)


@dataclass(frozen=True)
class Normalization:
    """Input scaling. Point clouds by ``pc_norm``: ``max`` — ``x · pc_scale`` (1 / the largest training value);
    ``l2`` — each input divided by its own L2 norm (the NN baseline's cosine geometry: a grid's overall mass no
    longer matters), then ``· pc_scale``; ``l2-center`` — the same minus the training mean of those unit rows
    (``pc_mean``), then ``· pc_scale``. ``pc_scale`` makes the largest training value 1 in every mode."""

    pc_features: str  # "coarse" | "compact"
    pc_scale: float
    traj_mean: np.ndarray  # (150,)
    traj_std: np.ndarray  # (150,)
    pc_norm: str = "max"
    pc_mean: np.ndarray | None = None  # (D_p,) with pc_norm="l2-center"

    def __post_init__(self) -> None:
        if self.pc_norm not in PC_NORMS:
            raise ValueError(f"pc_norm {self.pc_norm!r}: choose one of {', '.join(PC_NORMS)}")
        if (self.pc_norm == "l2-center") != (self.pc_mean is not None):
            raise ValueError("pc_mean is needed with pc_norm='l2-center' and only then")

    def _unscaled(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, np.float32)
        if self.pc_norm == "max":
            return x
        n = np.linalg.norm(x, axis=-1, keepdims=True)
        u = np.divide(x, n, out=np.zeros_like(x), where=n > 0)
        return u - self.pc_mean if self.pc_mean is not None else u

    def pc(self, x: np.ndarray) -> np.ndarray:
        return (self._unscaled(x) * np.float32(self.pc_scale)).astype(np.float32)

    def traj(self, x: np.ndarray) -> np.ndarray:
        return ((np.asarray(x, np.float32) - self.traj_mean) / self.traj_std).astype(np.float32)

    def to_json(self) -> str:
        d = {
            "pc_features": self.pc_features,
            "pc_scale": self.pc_scale,
            "traj_mean": self.traj_mean.tolist(),
            "traj_std": self.traj_std.tolist(),
            "pc_norm": self.pc_norm,
        }
        if self.pc_mean is not None:
            d["pc_mean"] = self.pc_mean.tolist()
        return json.dumps(d, indent=1)

    @classmethod
    def from_json(cls, text: str) -> Normalization:
        d = json.loads(text)
        unknown = set(d) - {"pc_features", "pc_scale", "traj_mean", "traj_std", "pc_norm", "pc_mean"}
        if unknown:
            raise KeyError(f"normalization.json: unknown keys {sorted(unknown)}")
        return cls(
            d["pc_features"],
            float(d["pc_scale"]),
            np.asarray(d["traj_mean"], np.float32),
            np.asarray(d["traj_std"], np.float32),
            d.get("pc_norm", "max"),  # files from before pc_norm: the max scaling they were trained with
            np.asarray(d["pc_mean"], np.float32) if d.get("pc_mean") is not None else None,
        )

    @classmethod
    def fit(
        cls, pc_features: str, pc_raw: np.ndarray, traj_raw: np.ndarray, standardize: bool, pc_norm: str = "max"
    ) -> Normalization:
        if standardize:
            mean = traj_raw.mean(0).astype(np.float32)
            std = np.maximum(traj_raw.std(0), 1e-2).astype(np.float32)  # floor: constant dims (padding, one-hot)
        else:
            mean = np.zeros(traj_raw.shape[1], np.float32)
            std = np.ones(traj_raw.shape[1], np.float32)
        pc_mean = None
        if pc_norm == "l2-center":
            unit = Normalization(pc_features, 1.0, mean, std, "l2")._unscaled(pc_raw)
            pc_mean = unit.mean(0).astype(np.float32) if len(unit) else np.zeros(pc_raw.shape[1], np.float32)
        unscaled = Normalization(pc_features, 1.0, mean, std, pc_norm, pc_mean)._unscaled(pc_raw)
        m = float(np.max(np.abs(unscaled))) if unscaled.size else 1.0
        return cls(pc_features, 1.0 / m if m > 0 else 1.0, mean, std, pc_norm, pc_mean)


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


def language_dim(language: str, vocab_size: int) -> int:
    """The language input size of ``model.language``: |V|, 384 or |V| + 384."""
    from dme.language_encoder import DIM

    if language not in LANGUAGES:
        raise ValueError(f"model.language {language!r}: choose one of {', '.join(LANGUAGES)}")
    return {"bow": vocab_size, "minilm": DIM, "both": vocab_size + DIM}[language]


def language_inputs(
    vocab: Vocabulary, language: str, token_lists: Sequence[Sequence[str]], texts: Sequence[str] | None = None
) -> np.ndarray:
    """(N, :func:`language_dim`) float32 language inputs of tokenised instructions: the bag of words of
    ``token_lists``, the sentence embedding of ``texts`` (default: each token list joined;
    :func:`dme.language_encoder.instruction_text` of a dataset instruction) or both concatenated, as ``language``
    says."""
    dim = language_dim(language, len(vocab))
    if not token_lists:
        return np.zeros((0, dim), np.float32)
    parts = []
    if language in ("bow", "both"):
        parts.append(bag_of_words(vocab, token_lists))
    if language in ("minilm", "both"):
        from dme.language_encoder import embed_texts, encoder_text
        from dme.spelling import correct_text

        if texts is None:
            texts = [encoder_text(t) for t in token_lists]
        if len(texts) != len(token_lists):
            raise ValueError(f"language_inputs: {len(texts)} texts for {len(token_lists)} token lists")
        parts.append(embed_texts([correct_text(t, vocab) for t in texts]))  # typos corrected (dme.spelling)
    return np.concatenate(parts, axis=1).astype(np.float32) if len(parts) > 1 else parts[0]


def instruction_inputs(vocab: Vocabulary, language: str, instructions: Sequence[Instruction]) -> np.ndarray:
    """:func:`language_inputs` of dataset instructions: bags of their ``tokens``, embeddings of their text."""
    from dme.language_encoder import instruction_text

    tokens = [i.tokens for i in instructions]
    return language_inputs(
        vocab, language, tokens, [instruction_text(i) for i in instructions] if language != "bow" else None
    )


def demo_encodings(ds: Dataset) -> np.ndarray:
    """(n_demos, 150) encodings of every demo of ``ds`` (cached per dataset content)."""
    key = ds.content_hash
    if key not in _TRAJ_CACHE:
        from dme.trajectory import encode_batch

        _TRAJ_CACHE[key] = encode_batch([d.trajectory for d in ds.demos])
    return _TRAJ_CACHE[key]
