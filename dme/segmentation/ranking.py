"""Segment ranking (docs/method.md §3 "Segment ranking"): which candidate is the part an instruction is about.

    from dme.segmentation.ranking import SegmentDatabase, build_segment_database, rank_candidates
    db = build_segment_database(ds, training_objects)          # once, offline (index builder)
    db.save("segments.npz"); db = SegmentDatabase.load("segments.npz")
    ranked = rank_candidates(scene.points, result.candidates, tokenize("pull the lever"), db, scene.sensor_origin)

Score of candidate c for instruction l:  ψ(c, l) = ψ_feat(c)^a · (ψ_pc(c, l) + w · ψ_lang(c, l)) · s(c, l); the paper's
form has a = w = 1 and no s (``PAPER_RANKING``); a = ``feat_power``, w = ``lang_weight``, and s, the location-word
multiplier, are ours (below).

* ψ_pc: mean over the ``k_p`` training segments most similar to c (cosine of occupancy grids) of
  ``sim_grid + β · sim_lang(best instruction of that segment, l)``; a non-manipulable segment (a candidate of a
  training scene that is no part) contributes the set value ``non_manipulable_value`` instead.
* ψ_lang: over the ``k_l`` training instructions most similar to l, the grid cosine between their
  (expert/labelled) segment and c, averaged with the language similarities as weights (our choice: an unweighted
  mean lets the k_l-th, barely related instruction count as much as an identical one).
* ψ_feat = sigmoid(wᵀφ(c)), φ = [facing the sensor (cos of the angle between the body normal and the line to the
  sensor), on the object's front (that angle < 45°), reach from an imaginary 170 cm person (distance to a
  shoulder 0.2 m below the sensor), distance from the central view ray, 1]; w is fitted by logistic regression on
  the candidates of training scenes (IoU ≥ 0.5 with a labelled part = positive).
* an optional pointed 3D point multiplies ψ by exp(−d²/(2σ²)), d = distance of the candidate to it (separates
  identical parts; a fixed kernel since training scenes have no pointing).
* s (:func:`.spatial.spatial_preference`, ours): instructions often say which of several identical parts ("the left
  handle", "the top knob": 118 of the 244 synthetic and 47 of the 246 real-pack instructions have left / right /
  top / bottom / middle); the candidates within ``spatial_ratio`` of the best ψ are ordered along the user's right
  (from the view direction) or up, and scaled by 1 − λ + λ·(position preference). Without such words, or when a
  pointed point is given (it says where more precisely; ordering the overlapping candidates of the pointed part by
  position only picks sub-segments: with simulated pointing the words lower ranking given segmentation), s = 1.
* size (:mod:`.size`, ours; ``size_sigma`` > 0): every grid cosine is multiplied by the size similarity of the
  candidate's principal extents to the segment's, so a housing or a door does not match a button's grid.
* the constants (k_p, β, a, w, λ, ratio) are not in the paper; ``build_segment_database(..., tune=tune_ranking_config)``
  chooses them by leave-objects-out on the training objects (:mod:`.tuning`); the defaults are the paper-like
  k_p = k_l = 5, β = 8, a = w = 1 with λ = 0.9, ratio = 0.3 (the value every split's tuning chose on the synthetic set).

Grids: the full 100³ grid of the paper (``dme.grids.full_grid`` of the part alone, no context cells: candidates
and training segments are compared on their own shape), averaged over 2×2×2 blocks to 50³ (0.5 cm) — the grid is
smooth at that scale (spread kernel exp(−d/1 cell)); cosines of similar shapes stay close to the 100³ grid's
(``tests/segmentation/test_ranking.py`` bounds the difference), at 1/8 of the memory — stored sparse (CSR,
values < 1e-3 of the maximum dropped, float16 on disk), rows L2-normalised, so all cosines are one sparse matrix
product. Language (``RankingConfig.language``): ``bow`` — tf-idf weighted bag of words over the training vocabulary
(``<unk>`` ignored), L2-normalised; ``minilm`` — the cosine of the sentence embeddings of
:mod:`dme.language_encoder` (the training instructions' embeddings are stored in the database, with the encoder's
id); ``both`` — the mean of the two cosines. The location words of s are read from the tokens in every mode.

Run the tests: ``pytest tests/segmentation/test_ranking.py``.
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage, sparse
from scipy.optimize import linear_sum_assignment

from dme.data.dataset import Dataset
from dme.data.types import Pair
from dme.grids import CELL_M, HALF_EXTENT_M, N_CELLS, GridConfig, spread_kernel_1d
from dme.language import Vocabulary
from dme.segmentation.candidates import SegmentationConfig, segmentation_config_from_dict
from dme.segmentation.frames import UP
from dme.segmentation.scenes import SceneSegmentation, part_index, segment_scenes
from dme.segmentation.size import extents_of, size_similarity
from dme.segmentation.spatial import spatial_preference

GRID_BLOCK = 2
GRID_SIDE = N_CELLS // GRID_BLOCK  # 50
GRID_DIM = GRID_SIDE**3
SPARSE_MIN = 1e-3
N_FEATURES = 5  # facing, front, reach, view-ray distance, bias
SHOULDER_BELOW_SENSOR_M = 0.2
_GRID_CONFIG = GridConfig()


RANKING_LANGUAGES = ("bow", "minilm", "both")


@dataclass(frozen=True)
class RankingConfig:
    k_p: int = 5
    k_l: int = 5
    beta: float = 8.0  # weight of the language term in ψ_pc (not given in the paper; swept 0.5–20 on synthetic folds)
    non_manipulable_value: float = 0.0
    pointed_sigma: float = 0.05  # m
    negative_iou: float = 0.2  # training candidates with IoU below this with every part are non-manipulable
    positive_iou: float = 0.5
    # ψ = ψ_feat^feat_power · (ψ_pc + lang_weight · ψ_lang) · spatial; feat_power = lang_weight = 1 and
    # spatial_weight = 0 is the paper's form
    feat_power: float = 1.0
    lang_weight: float = 1.0
    spatial_weight: float = 0.9  # λ of the spatial-word term (left/right/top/bottom/middle; see spatial_preference)
    spatial_ratio: float = 0.3  # candidates with ψ ≥ ratio · max ψ compete on position
    # σ (log units) of the size similarity multiplying every grid cosine (:mod:`.size`); 0 = off (the paper)
    size_sigma: float = 0.0
    language: str = "bow"  # the instruction similarity: bow (tf-idf) | minilm (sentence encoder) | both (mean)

    def __post_init__(self) -> None:
        if self.language not in RANKING_LANGUAGES:
            raise ValueError(f"ranking language {self.language!r}: choose one of {', '.join(RANKING_LANGUAGES)}")


PAPER_RANKING = RankingConfig(spatial_weight=0.0)  # the paper's ψ with the previous constants (no location words)


# --------------------------------------------------------------------------------------------------------------
# grids


def segment_grid(part_points: np.ndarray, config: GridConfig = _GRID_CONFIG) -> np.ndarray:
    """(50,50,50) float32: ``dme.grids.full_grid(part_points)`` averaged over 2×2×2 blocks, computed on the
    occupied sub-box only (the same values, ~30× faster for a hand-sized part)."""
    p = np.asarray(part_points, np.float64).reshape(-1, 3)
    ijk = np.floor((p + HALF_EXTENT_M) / CELL_M).astype(np.int64)
    ijk = ijk[np.all((ijk >= 0) & (ijk < N_CELLS), axis=1)]
    out = np.zeros((GRID_SIDE,) * 3, np.float32)
    if ijk.size == 0:
        return out
    r = config.spread_radius_cells
    lo = np.maximum(ijk.min(axis=0) - r, 0)
    hi = np.minimum(ijk.max(axis=0) + r + 1, N_CELLS)
    lo -= lo % GRID_BLOCK
    hi += (-hi) % GRID_BLOCK
    shape = hi - lo
    local = ijk - lo
    flat = (local[:, 0] * shape[1] + local[:, 1]) * shape[2] + local[:, 2]
    sub = np.bincount(flat, minlength=int(np.prod(shape))).reshape(shape).astype(np.float32)
    k = spread_kernel_1d(config)
    for axis in range(3):
        sub = ndimage.convolve1d(sub, k, axis=axis, mode="constant", cval=0.0)
    sub /= float(sub.max())
    b = GRID_BLOCK
    n = shape // b
    blocks = sub.reshape(n[0], b, n[1], b, n[2], b).mean(axis=(1, 3, 5))
    lb = lo // b
    out[lb[0] : lb[0] + n[0], lb[1] : lb[1] + n[1], lb[2] : lb[2] + n[2]] = blocks
    return out


def sparse_grids(grids: Sequence[np.ndarray]) -> sparse.csr_matrix:
    """Stack grids into a CSR matrix (n, 50³) with small values dropped and L2-normalised rows."""
    rows = []
    for g in grids:
        v = np.asarray(g, np.float32).reshape(-1)
        m = float(v.max()) if v.size else 0.0
        idx = np.flatnonzero(v > SPARSE_MIN * m) if m > 0 else np.zeros(0, np.int64)
        vals = v[idx]
        norm = float(np.linalg.norm(vals))
        rows.append((idx, vals / norm if norm > 0 else vals))
    indptr = np.zeros(len(rows) + 1, np.int64)
    indptr[1:] = np.cumsum([len(i) for i, _ in rows])
    indices = np.concatenate([i for i, _ in rows]).astype(np.int32) if rows else np.zeros(0, np.int32)
    data = np.concatenate([v for _, v in rows]).astype(np.float32) if rows else np.zeros(0, np.float32)
    return sparse.csr_matrix((data, indices, indptr), shape=(len(rows), GRID_DIM))


# --------------------------------------------------------------------------------------------------------------
# language


def tfidf_matrix(vocab: Vocabulary, idf: np.ndarray, token_lists: Sequence[Sequence[str]]) -> np.ndarray:
    """(n, |V|) L2-normalised tf-idf rows; the ``<unk>`` column is zeroed (unknown words never match)."""
    bow = vocab.bag_of_words_batch(list(token_lists)).astype(np.float64).reshape(len(token_lists), len(vocab))
    bow[:, 0] = 0.0
    x = bow * idf[None, :]
    norm = np.linalg.norm(x, axis=1, keepdims=True)
    return (x / np.where(norm > 0, norm, 1.0)).astype(np.float32)


def instruction_embeddings(
    language: str, token_lists: Sequence[Sequence[str]], texts: Sequence[str] | None = None
) -> np.ndarray | None:
    """(n, 384) sentence embeddings of the instructions (of ``texts``, default the token lists joined) when
    ``language`` uses the encoder, else None."""
    if language == "bow":
        return None
    from dme.language_encoder import DIM, embed_texts, encoder_text

    texts = [encoder_text(t) for t in token_lists] if texts is None else list(texts)
    if len(texts) != len(token_lists):
        raise ValueError(f"segment database: {len(texts)} texts for {len(token_lists)} instructions")
    return embed_texts(texts) if texts else np.zeros((0, DIM), np.float32)


def _encoder_id(language: str) -> str | None:
    if language == "bow":
        return None
    from dme.language_encoder import ENCODER_ID

    return ENCODER_ID


# --------------------------------------------------------------------------------------------------------------
# scene features


def scene_features(
    scene_points: np.ndarray,
    centroids: np.ndarray,
    body_normals: np.ndarray,
    sensor_origin: np.ndarray,
    up: np.ndarray = UP,
    view_target: np.ndarray | None = None,
) -> np.ndarray:
    """(C, 5) φ per candidate: [cos(body normal, line to sensor), that angle < 45°, reach (m) from a 170 cm person's
    shoulder (0.2 m below the sensor), distance (m) from the central view ray, 1].

    The central view ray runs from the sensor to ``view_target`` (default: the centroid of the scene points, where
    a sensor pointed at the object looks).
    """
    c = np.asarray(centroids, np.float64).reshape(-1, 3)
    o = np.asarray(sensor_origin, np.float64)
    to_sensor = o - c
    dist = np.linalg.norm(to_sensor, axis=1, keepdims=True)
    facing = np.sum(np.asarray(body_normals, np.float64).reshape(-1, 3) * to_sensor / np.maximum(dist, 1e-9), axis=1)
    front = (facing > np.cos(np.radians(45.0))).astype(np.float64)
    shoulder = o - SHOULDER_BELOW_SENSOR_M * np.asarray(up, np.float64)
    reach = np.linalg.norm(c - shoulder, axis=1)
    target = np.asarray(scene_points, np.float64).mean(axis=0) if view_target is None else np.asarray(view_target)
    ray = target - o
    ray /= max(float(np.linalg.norm(ray)), 1e-9)
    rel = c - o
    off_ray = np.linalg.norm(rel - np.outer(rel @ ray, ray), axis=1)
    return np.stack([facing, front, reach, off_ray, np.ones(len(c))], axis=1)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -50, 50)))


# --------------------------------------------------------------------------------------------------------------
# the database


@dataclass(eq=False)
class SegmentDatabase:
    """Training segments (grids), their instructions (tf-idf) and the feature weights; numpy only, no pickle."""

    grids: sparse.csr_matrix  # (S, 50³) float32, L2-normalised rows
    manipulable: np.ndarray  # (S,) bool
    instruction_segment: np.ndarray  # (I,) int: the segment each training instruction refers to
    instruction_vectors: np.ndarray  # (I, |V|) float32 tf-idf, L2-normalised
    vocab: Vocabulary
    idf: np.ndarray  # (|V|,)
    feature_weights: np.ndarray = field(default_factory=lambda: np.zeros(N_FEATURES))
    config: RankingConfig = field(default_factory=RankingConfig)
    segment_names: tuple[str, ...] = ()  # e.g. "obj001/knob_0" (manipulable) or "obj001/cand_3"
    # (I, 384) float32 unit rows: the training instructions' sentence embeddings (config.language minilm | both)
    instruction_embeddings: np.ndarray | None = None
    extents: np.ndarray | None = None  # (S, 3) principal extents of the segments (m), for config.size_sigma
    # the segmentation the training candidates came from, and so the one a scene to rank must be segmented with
    segmentation: SegmentationConfig | None = None

    def __post_init__(self) -> None:
        s = self.grids.shape[0]
        if self.manipulable.shape != (s,):
            raise ValueError(f"segment database: {s} grids but {self.manipulable.shape} manipulable flags")
        if self.instruction_segment.size and (
            self.instruction_segment.min() < 0 or self.instruction_segment.max() >= s
        ):
            raise ValueError("segment database: an instruction refers to an unknown segment")
        if self.instruction_vectors.shape != (self.instruction_segment.size, len(self.vocab)):
            raise ValueError("segment database: instruction vectors do not match the instructions/vocabulary")
        if self.config.language != "bow":
            from dme.language_encoder import DIM

            e = self.instruction_embeddings
            if e is None or e.shape != (self.instruction_segment.size, DIM):
                raise ValueError(
                    f"segment database: ranking language {self.config.language} needs the training instructions' "
                    f"({self.instruction_segment.size}, {DIM}) sentence embeddings, got "
                    f"{None if e is None else e.shape}"
                )
        # per segment: its instructions (for ψ_pc's language term)
        self._seg_instr = sparse.csr_matrix(
            (
                np.ones(self.instruction_segment.size),
                (self.instruction_segment, np.arange(self.instruction_segment.size)),
            ),
            shape=(s, self.instruction_segment.size),
        )

    @classmethod
    def from_segments(
        cls,
        segment_points: Sequence[np.ndarray],
        manipulable: Sequence[bool],
        instructions: Sequence[tuple[int, Sequence[str]]],
        config: RankingConfig | None = None,
        names: Sequence[str] = (),
        texts: Sequence[str] | None = None,
    ) -> SegmentDatabase:
        """Build from part-frame point clouds, their manipulable flags and (segment index, tokens) instructions;
        ``texts``: what the sentence encoder sees of each instruction (default: its tokens joined)."""
        vocab = Vocabulary.build(t for _, t in instructions)
        docs = np.stack([vocab.bag_of_words(t) > 0 for _, t in instructions]) if instructions else np.zeros((0, 1))
        df = docs.sum(axis=0) if len(instructions) else np.zeros(len(vocab))
        idf = np.log((1.0 + len(instructions)) / (1.0 + df)) + 1.0
        cfg = config or RankingConfig()
        return cls(
            grids=sparse_grids([segment_grid(p) for p in segment_points]),
            manipulable=np.asarray(manipulable, bool),
            instruction_segment=np.asarray([s for s, _ in instructions], np.int64),
            instruction_vectors=tfidf_matrix(vocab, idf, [t for _, t in instructions]),
            vocab=vocab,
            idf=idf,
            config=cfg,
            segment_names=tuple(names),
            instruction_embeddings=instruction_embeddings(cfg.language, [t for _, t in instructions], texts),
            extents=extents_of(segment_points),
        )

    def __len__(self) -> int:
        return int(self.grids.shape[0])

    @property
    def nbytes(self) -> int:
        """In-memory size of the arrays (bytes)."""
        g = self.grids
        e = 0 if self.instruction_embeddings is None else self.instruction_embeddings.nbytes
        return int(g.data.nbytes + g.indices.nbytes + g.indptr.nbytes + self.instruction_vectors.nbytes + e)

    # ---- queries ---------------------------------------------------------------------------------------------
    def grid_similarities(self, candidate_grids: sparse.csr_matrix) -> np.ndarray:
        """(C, S) cosine similarities of candidate grids (rows of :func:`sparse_grids`) to every segment."""
        return np.asarray((candidate_grids @ self.grids.T).todense(), np.float64)

    def language_similarities(self, tokens: Sequence[str]) -> np.ndarray:
        """(I,) similarity of the query to every training instruction (``config.language``): the cosine of tf-idf
        vectors (bow), of sentence embeddings (minilm), or their mean (both)."""
        language = self.config.language
        sims = []
        if language in ("bow", "both"):
            q = tfidf_matrix(self.vocab, self.idf, [list(tokens)])[0]
            sims.append(self.instruction_vectors.astype(np.float64) @ q.astype(np.float64))
        if language in ("minilm", "both"):
            from dme.language_encoder import embed_tokens

            assert self.instruction_embeddings is not None  # __post_init__ checked it
            z = embed_tokens([list(tokens)])[0]
            sims.append(self.instruction_embeddings.astype(np.float64) @ z.astype(np.float64))
        return sims[0] if len(sims) == 1 else 0.5 * (sims[0] + sims[1])

    def segment_language(self, instruction_sims: np.ndarray) -> np.ndarray:
        """(S,) per segment: the best similarity of one of its instructions to the query (0 without any)."""
        m = self._seg_instr.multiply(instruction_sims[None, :]).tocsr()
        out = np.zeros(len(self))
        if m.nnz:
            out = np.asarray(m.max(axis=1).todense()).reshape(-1)
        return out

    def psi(self, candidate_grids: sparse.csr_matrix, tokens: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """(ψ_pc, ψ_lang), each (C,)."""
        return self.psi_from_similarities(self.grid_similarities(candidate_grids), tokens)

    def psi_from_similarities(self, g: np.ndarray, tokens: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """(ψ_pc, ψ_lang) from the (C, S) grid similarities ``g`` of :meth:`grid_similarities`."""
        cfg = self.config
        lsim = self.language_similarities(tokens)  # (I,)
        a, b, c = self.psi_pc_parts(g, self.segment_language(lsim), cfg.k_p)
        return a + cfg.beta * b + cfg.non_manipulable_value * c, self.psi_lang_from(g, lsim, cfg.k_l)

    def psi_pc_parts(self, g: np.ndarray, seg_l: np.ndarray, k_p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ψ_pc = A + β·B + non_manipulable_value·C over the ``k_p`` nearest segments: A = mean grid cosine of the
        manipulable ones (0 for the others), B = mean language similarity of their instructions, C = the share of
        non-manipulable segments."""
        kp = min(k_p, len(self))
        if not kp:
            z = np.zeros(g.shape[0])
            return z, z, z
        nn = np.argpartition(-g, kp - 1, axis=1)[:, :kp]
        man = self.manipulable[nn]
        return (
            np.where(man, np.take_along_axis(g, nn, axis=1), 0.0).mean(axis=1),
            np.where(man, seg_l[nn], 0.0).mean(axis=1),
            (~man).mean(axis=1),
        )

    def psi_lang_from(self, g: np.ndarray, lsim: np.ndarray, k_l: int) -> np.ndarray:
        """ψ_lang: the grid cosine of each candidate to the segments of the ``k_l`` training instructions most
        similar to the query (similarities ``lsim``), averaged with those similarities as weights."""
        kl = min(k_l, lsim.size)
        if not kl:
            return np.zeros(g.shape[0])
        top = np.argpartition(-lsim, kl - 1)[:kl]
        w = np.maximum(lsim[top], 0.0)
        w = w / w.sum() if w.sum() > 0 else np.full(kl, 1.0 / kl)
        return g[:, self.instruction_segment[top]] @ w

    def psi_feat(self, features: np.ndarray) -> np.ndarray:
        return _sigmoid(np.asarray(features, np.float64) @ self.feature_weights)

    # ---- persistence (npz + JSON, no pickle) -----------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        g = self.grids
        meta = {
            "config": asdict(self.config),
            "vocab": json.loads(self.vocab.to_json()),
            "format": 1,
            "language_encoder": _encoder_id(self.config.language),
            "segmentation": None if self.segmentation is None else asdict(self.segmentation),
        }
        extra = {}
        if self.instruction_embeddings is not None:
            extra["instruction_embeddings"] = self.instruction_embeddings.astype(np.float32)
        if self.extents is not None:
            extra["extents"] = self.extents.astype(np.float32)
        with open(path, "wb") as f:
            np.savez_compressed(
                f,
                **extra,
                grid_data=g.data.astype(np.float16),
                grid_indices=g.indices.astype(np.int32),
                grid_indptr=g.indptr.astype(np.int64),
                manipulable=self.manipulable,
                instruction_segment=self.instruction_segment,
                instruction_vectors=self.instruction_vectors.astype(np.float16),
                idf=self.idf,
                feature_weights=self.feature_weights,
                segment_names=np.array(self.segment_names, dtype=str),
                meta=np.array(json.dumps(meta)),
            )

    @classmethod
    def load(cls, path: str | Path) -> SegmentDatabase:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("format") != 1:
                raise ValueError(f"{path}: unknown segment database format {meta.get('format')!r}")
            n = z["manipulable"].shape[0]
            config = RankingConfig(**meta["config"])  # files from before the language setting: bow
            encoder = _encoder_id(config.language)
            if meta.get("language_encoder") != encoder:
                raise ValueError(
                    f"{path}: instruction embeddings made with {meta.get('language_encoder')!r}, this code has "
                    f"{encoder!r} (ranking language {config.language}); rebuild the segment database"
                )
            emb = z["instruction_embeddings"].astype(np.float32) if "instruction_embeddings" in z.files else None
            grids = sparse.csr_matrix(
                (z["grid_data"].astype(np.float32), z["grid_indices"], z["grid_indptr"]), shape=(n, GRID_DIM)
            )
            return cls(
                grids=grids,
                manipulable=z["manipulable"].astype(bool),
                instruction_segment=z["instruction_segment"].astype(np.int64),
                instruction_vectors=z["instruction_vectors"].astype(np.float32),
                vocab=Vocabulary(tuple(meta["vocab"]["words"])),
                idf=z["idf"].astype(np.float64),
                feature_weights=z["feature_weights"].astype(np.float64),
                config=config,
                segment_names=tuple(str(s) for s in z["segment_names"]),
                instruction_embeddings=emb,
                extents=z["extents"].astype(np.float64) if "extents" in z.files else None,
                segmentation=None
                if meta.get("segmentation") is None
                else segmentation_config_from_dict(meta["segmentation"]),
            )


def fit_feature_weights(features: np.ndarray, positive: np.ndarray, c: float = 1.0) -> np.ndarray:
    """Logistic-regression weights w (bias last) for ψ_feat from training candidates' features and labels."""
    from sklearn.linear_model import LogisticRegression

    y = np.asarray(positive, bool)
    if y.all() or not y.any():
        return np.zeros(N_FEATURES)
    lr = LogisticRegression(C=c, max_iter=1000)
    lr.fit(np.asarray(features)[:, :-1], y)
    return np.concatenate([lr.coef_[0], lr.intercept_])


# --------------------------------------------------------------------------------------------------------------
# ranking


def candidate_grids(candidates: Sequence[object]) -> sparse.csr_matrix:
    """Sparse grids of candidates (objects with ``part_points()``, e.g. :class:`~.candidates.Candidate`)."""
    return sparse_grids([segment_grid(c.part_points()) for c in candidates])  # type: ignore[attr-defined]


@dataclass(eq=False)
class RankingTerms:
    """All terms of ψ per candidate, for inspection and for manuals."""

    score: np.ndarray  # (C,)
    psi_pc: np.ndarray
    psi_lang: np.ndarray
    psi_feat: np.ndarray
    pointing: np.ndarray
    spatial: np.ndarray | None = None  # the location-word multiplier (ones when unused)


def score_candidates(
    scene_points: np.ndarray,
    candidates: Sequence[object],
    instruction_tokens: Sequence[str],
    db: SegmentDatabase,
    sensor_origin: np.ndarray | None = None,
    pointed: np.ndarray | None = None,
    grids: sparse.csr_matrix | None = None,
    features: np.ndarray | None = None,
    extents: np.ndarray | None = None,
) -> RankingTerms:
    """ψ and its terms for every candidate (see the module docstring)."""
    n = len(candidates)
    if n == 0:
        z = np.zeros(0)
        return RankingTerms(z, z, z, z, z, z)
    g = candidate_grids(candidates) if grids is None else grids
    sim = db.grid_similarities(g)
    if db.config.size_sigma > 0 and db.extents is not None:
        ext = extents_of([c.points for c in candidates]) if extents is None else extents  # type: ignore[attr-defined]
        sim = sim * size_similarity(ext, db.extents, db.config.size_sigma)
    psi_pc, psi_lang = db.psi_from_similarities(sim, instruction_tokens)
    cents = np.stack([np.asarray(c.points, np.float64).mean(axis=0) for c in candidates])  # type: ignore[attr-defined]
    if features is None:
        features = candidate_features(scene_points, candidates, sensor_origin)
    psi_feat = db.psi_feat(features)
    cfg = db.config
    pointing = np.ones(n)
    if pointed is not None:
        d = np.linalg.norm(cents - np.asarray(pointed, np.float64).reshape(1, 3), axis=1)
        pointing = np.exp(-(d**2) / (2 * cfg.pointed_sigma**2))
    score = psi_feat**cfg.feat_power * (psi_pc + cfg.lang_weight * psi_lang) * pointing
    spatial = np.ones(n)
    if cfg.spatial_weight > 0 and pointed is None:  # a pointed point says where more precisely than words
        origin = np.zeros(3) if sensor_origin is None else np.asarray(sensor_origin, np.float64)
        target = np.asarray(scene_points, np.float64).mean(axis=0)
        spatial = spatial_preference(cents, score, instruction_tokens, origin, target, cfg)
        score = score * spatial
    return RankingTerms(score, psi_pc, psi_lang, psi_feat, pointing, spatial)


def rank_candidates(
    scene_points: np.ndarray,
    candidates: Sequence[object],
    instruction_tokens: Sequence[str],
    db: SegmentDatabase,
    sensor_origin: np.ndarray | None = None,
    pointed: np.ndarray | None = None,
) -> list[tuple[int, float]]:
    """Candidates sorted by ψ, best first: ``[(candidate_index, score), ...]``."""
    terms = score_candidates(scene_points, candidates, instruction_tokens, db, sensor_origin, pointed)
    order = np.argsort(-terms.score, kind="stable")
    return [(int(i), float(terms.score[i])) for i in order]


def choose_parts_for_manual(
    scene_points: np.ndarray,
    candidates: Sequence[object],
    steps_tokens: Sequence[Sequence[str]],
    db: SegmentDatabase,
    sensor_origin: np.ndarray | None = None,
    pointed: Sequence[np.ndarray | None] | None = None,
    distinct: bool = False,
) -> list[tuple[int, float]]:
    """One candidate per manual step: ``[(candidate_index, renormalised score), ...]`` in step order.

    Scores are renormalised over the candidates within each step (ψ / Σψ), so steps are comparable; each step
    then takes its best candidate. ``distinct=True`` instead solves the assignment that maximises the summed
    log-probabilities with every candidate used at most once (when there are at least as many candidates as
    steps) — for manuals whose steps are known to touch different parts.
    """
    if not steps_tokens:
        return []
    if not candidates:
        return [(-1, 0.0) for _ in steps_tokens]
    grids = candidate_grids(candidates)
    origin = np.zeros(3) if sensor_origin is None else np.asarray(sensor_origin, np.float64)
    feats = candidate_features(scene_points, candidates, origin)
    sized = db.config.size_sigma > 0 and db.extents is not None
    ext = extents_of([c.points for c in candidates]) if sized else None  # type: ignore[attr-defined]
    probs = []
    for k, tokens in enumerate(steps_tokens):
        pt = None if pointed is None else pointed[k]
        s = score_candidates(scene_points, candidates, tokens, db, origin, pt, grids, feats, ext).score
        s = np.maximum(s, 0.0)
        total = float(s.sum())
        probs.append(s / total if total > 0 else np.full(len(s), 1.0 / len(s)))
    p = np.stack(probs)  # (steps, C)
    if distinct and p.shape[1] >= p.shape[0]:
        rows, cols = linear_sum_assignment(-np.log(p + 1e-12))
        choice = dict(zip(rows.tolist(), cols.tolist(), strict=True))
        return [(int(choice[k]), float(p[k, choice[k]])) for k in range(p.shape[0])]
    best = p.argmax(axis=1)
    return [(int(b), float(p[k, b])) for k, b in enumerate(best)]


# --------------------------------------------------------------------------------------------------------------
# building the database from a dataset (offline)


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
    precomputed :func:`sparse_grids` of all of ``ts.points``, row-sliced instead of recomputed)."""
    keep_obj = None if objects is None else set(objects)
    seg_obj = ts.segment_objects
    keep = [i for i in range(len(ts.points)) if keep_obj is None or seg_obj[i] in keep_obj]
    new_index = {old: new for new, old in enumerate(keep)}
    instructions = [(new_index[i], t) for i, t in ts.instructions if i in new_index]
    if grids is None:
        db = SegmentDatabase.from_segments(
            [ts.points[i] for i in keep],
            [ts.manipulable[i] for i in keep],
            instructions,
            config,
            [ts.names[i] for i in keep],
        )
    else:
        vocab = Vocabulary.build(t for _, t in instructions)
        docs = np.stack([vocab.bag_of_words(t) > 0 for _, t in instructions]) if instructions else np.zeros((0, 1))
        df = docs.sum(axis=0) if instructions else np.zeros(len(vocab))
        idf = np.log((1.0 + len(instructions)) / (1.0 + df)) + 1.0
        cfg = config or RankingConfig()
        db = SegmentDatabase(
            grids=grids[keep],
            manipulable=np.asarray([ts.manipulable[i] for i in keep], bool),
            instruction_segment=np.asarray([i for i, _ in instructions], np.int64),
            instruction_vectors=tfidf_matrix(vocab, idf, [t for _, t in instructions]),
            vocab=vocab,
            idf=idf,
            config=cfg,
            segment_names=tuple(ts.names[i] for i in keep),
            instruction_embeddings=instruction_embeddings(cfg.language, [t for _, t in instructions]),
            extents=extents_of([ts.points[i] for i in keep]),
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


def candidate_features(
    scene_points: np.ndarray, candidates: Sequence[object], sensor_origin: np.ndarray | None
) -> np.ndarray:
    """:func:`scene_features` of candidates (objects with ``points`` and ``body_normal``)."""
    if not candidates:
        return np.zeros((0, N_FEATURES))
    origin = np.zeros(3) if sensor_origin is None else np.asarray(sensor_origin, np.float64)
    cents = np.stack([np.asarray(c.points, np.float64).mean(axis=0) for c in candidates])  # type: ignore[attr-defined]
    normals = np.stack([c.body_normal for c in candidates])  # type: ignore[attr-defined]
    return scene_features(scene_points, cents, normals, origin)
