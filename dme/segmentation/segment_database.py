"""The segment database of ranking: training segments (grids), their instructions and the feature weights, with
the ψ_pc / ψ_lang / ψ_feat queries and its storage (npz + JSON, no pickle).

    from dme.segmentation.segment_database import SegmentDatabase
    db = SegmentDatabase.from_segments(part_points, manipulable, [(segment, tokens), ...], config)
    db.save("segments.npz"); db = SegmentDatabase.load("segments.npz")
    psi_pc, psi_lang = db.psi(candidate_grids(candidates), tokens)

The terms are described in :mod:`dme.segmentation.scoring`; a database of a dataset is built by
:func:`dme.segmentation.training_segments.build_segment_database`.

Run the tests: ``pytest tests/segmentation/test_ranking.py tests/segmentation/test_ranking_language.py``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy import sparse

from dme.language import Vocabulary
from dme.language_encoder import encoder_id
from dme.segmentation.candidates import SegmentationConfig, segmentation_config_from_dict
from dme.segmentation.grid_features import GRID_DIM, segment_grid, sparse_grids
from dme.segmentation.instruction_features import idf_of, instruction_embeddings, tfidf_matrix
from dme.segmentation.ranking_config import RankingConfig
from dme.segmentation.scene_features import N_FEATURES, sigmoid
from dme.segmentation.size import extents_of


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
        grids: sparse.csr_matrix | None = None,
    ) -> SegmentDatabase:
        """Build from part-frame point clouds, their manipulable flags and (segment index, tokens) instructions;
        ``texts``: what the sentence encoder sees of each instruction (default: its tokens joined); ``grids``: the
        precomputed :func:`~.grid_features.sparse_grids` of ``segment_points`` (default: computed here)."""
        vocab = Vocabulary.build(t for _, t in instructions)
        idf = idf_of(vocab, [t for _, t in instructions])
        cfg = config or RankingConfig()
        return cls(
            grids=sparse_grids([segment_grid(p) for p in segment_points]) if grids is None else grids,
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
        """(C, S) cosine similarities of candidate grids (rows of :func:`sparse_grids`) to every segment: the
        database's sparse grids times the candidates' grids made dense, 64 candidates (32 MB) at a time — half the
        time of the sparse × sparse product, which converts the transposed database on every call."""
        c = candidate_grids.shape[0]
        out = np.empty((c, len(self)), np.float64)
        for i in range(0, c, 64):
            dense = candidate_grids[i : i + 64].toarray()
            out[i : i + 64] = (self.grids @ dense.T).T
        return out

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
            from dme.spelling import correct_tokens

            z = embed_tokens([correct_tokens(tokens, self.vocab)])[0]  # typos corrected (dme.spelling)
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
        return sigmoid(np.asarray(features, np.float64) @ self.feature_weights)

    # ---- persistence (npz + JSON, no pickle) -----------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        g = self.grids
        meta = {
            "config": asdict(self.config),
            "vocab": json.loads(self.vocab.to_json()),
            "format": 1,
            "language_encoder": encoder_id(self.config.language),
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
            encoder = encoder_id(config.language)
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
                # a file from before the noise-dependent background band was segmented with the fixed one
                else segmentation_config_from_dict({"plane_noise_1m": 0.0, **meta["segmentation"]}),
            )
