"""The baselines of Table I that need no training: chance, oracle and nearest-neighbour transfer.

* ``chance`` — a random pool trajectory; scored by its *expected* DTW-MT over the whole pool (and the share
  of the pool under each threshold), so it has no sampling noise. Its recorded pick is one seeded draw.
* ``oracle`` — the pool trajectory closest to the target by DTW-MT: the upper bound of any transfer method.
* ``lang-nn`` / ``grid-nn`` / ``lang-grid-nn`` — the training pair most similar to the test pair by cosine
  similarity of bags of words, of coarse 10³ grids, or of both summed; the pick is the medoid of that pair's
  pool demos. When several training pairs tie for the highest similarity (common for identical instructions),
  the pick is the medoid of all their demos together, so the result does not depend on data order.
* ``lang-nn+mbr`` / ``grid-nn+mbr`` / ``lang-grid-nn+mbr`` — the same similarities given to every pool demo of each
  training pair, decoded by consensus (:mod:`dme.evaluation.decoding`): a similarity-weighted medoid over the
  nearest pairs' demos instead of the medoid of the single nearest pair. The NN baseline for ``dme+mbr``.

The language similarity follows the setting ``model.language``
(``dme evaluate --method "lang-nn model.language=minilm"``; the row is named by that spec): ``bow`` (default) —
the cosine of bags of words over the training vocabulary; ``minilm`` — the cosine of the sentence embeddings of
:mod:`dme.language_encoder`; ``both`` — the mean of the two.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dme.evaluation.decoding import DECODINGS, DEFAULT_MBR_TEMPERATURE, mbr_pick
from dme.evaluation.fusion import unit_rows
from dme.evaluation.protocol import FoldSplit
from dme.features import bag_of_words, coarse_grids, training_vocabulary
from dme.model.config import LANGUAGES

TIE_TOLERANCE = 1e-9


@dataclass
class ChanceMethod:
    name: str = "chance"
    seed: int = 0

    def fit(self, split: FoldSplit) -> None:
        pass

    def predict(self, split: FoldSplit, pair_ids: Sequence[int]) -> np.ndarray:
        rng = np.random.default_rng([self.seed, split.fold])
        return rng.choice(split.pool, size=len(pair_ids))

    def expected_dtw(self, split: FoldSplit, targets: np.ndarray) -> np.ndarray:
        """(n_targets, n_pool) DTW-MT of every pool trajectory: chance is scored by averaging over it."""
        return split.dtw[np.ix_(targets, split.pool)]


@dataclass
class OracleMethod:
    name: str = "oracle"

    def fit(self, split: FoldSplit) -> None:
        pass

    def predict(self, split: FoldSplit, pair_ids: Sequence[int]) -> np.ndarray:
        targets = split.target_rows(pair_ids)
        d = split.dtw[np.ix_(targets, split.pool)]
        return split.pool[np.argmin(d, axis=1)]


@dataclass
class NearestNeighbourMethod:
    """Transfer from the most similar training pair by language, point cloud, or both (cosine, summed)."""

    modality: str = "lang-grid"  # "lang", "grid" or "lang-grid"
    name: str = ""
    decode: str = "argmax"  # "argmax": medoid of the most similar pair(s); "mbr": consensus over all pool demos
    mbr_temperature: float = DEFAULT_MBR_TEMPERATURE
    language: str = "bow"  # the language similarity: bow | minilm | both (mean of the two cosines)
    _train_pairs: list[int] = field(default_factory=list, repr=False)
    _lang: np.ndarray | None = field(default=None, repr=False)
    _grid: np.ndarray | None = field(default=None, repr=False)
    _vocab: object = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.modality not in ("lang", "grid", "lang-grid"):
            raise ValueError(f"unknown modality {self.modality!r}; choose lang, grid or lang-grid")
        if self.decode not in DECODINGS:
            raise ValueError(f"unknown decoding {self.decode!r}; choose one of {', '.join(DECODINGS)}")
        if self.language not in LANGUAGES:
            raise ValueError(f"model.language {self.language!r}: choose one of {', '.join(LANGUAGES)}")
        setting = f" model.language={self.language}" if self.language != "bow" else ""
        self.name = self.name or f"{self.modality}-nn" + ("+mbr" if self.decode == "mbr" else "") + setting

    def _language(self, split: FoldSplit, pair_ids: Sequence[int]) -> np.ndarray:
        """Unit rows whose dot products are the language similarities of ``language``."""
        ds = split.dataset
        parts = []
        if self.language in ("bow", "both"):
            parts.append(unit_rows(bag_of_words(ds, self._vocab, pair_ids)))  # type: ignore[arg-type]
        if self.language in ("minilm", "both"):
            from dme.language_encoder import embed_texts, instruction_text
            from dme.spelling import correct_text

            texts = [correct_text(instruction_text(ds.pair_by_id[p].instruction), self._vocab) for p in pair_ids]
            parts.append(unit_rows(embed_texts(texts)))
        # both: [a, b] / √2 · [a', b'] / √2 = (a·a' + b·b') / 2, the mean of the two cosines
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1) / np.sqrt(2.0)

    def _features(self, split: FoldSplit, pair_ids: Sequence[int]) -> tuple[np.ndarray | None, np.ndarray | None]:
        ds = split.dataset
        lang = self._language(split, pair_ids) if "lang" in self.modality else None
        grid = unit_rows(coarse_grids(ds, pair_ids)) if "grid" in self.modality else None
        return lang, grid

    def fit(self, split: FoldSplit) -> None:
        pool = set(split.pool.tolist())
        self._train_pairs = [p for p in split.train_pairs if any(r in pool for r in split.demos_of(p))]
        self._vocab = training_vocabulary(split.dataset, self._train_pairs)
        self._lang, self._grid = self._features(split, self._train_pairs)

    def similarity(self, split: FoldSplit, pair_ids: Sequence[int]) -> np.ndarray:
        """(len(pair_ids), n_train_pairs) summed cosine similarities."""
        lang, grid = self._features(split, pair_ids)
        sim = np.zeros((len(pair_ids), len(self._train_pairs)))
        if lang is not None:
            sim += lang @ self._lang.T  # type: ignore[union-attr]
        if grid is not None:
            sim += grid @ self._grid.T  # type: ignore[union-attr]
        return sim

    def scores(self, split: FoldSplit, pair_ids: Sequence[int]) -> np.ndarray:
        """(len(pair_ids), len(split.pool)): each pool demo scored with its training pair's similarity."""
        column = {p: i for i, p in enumerate(self._train_pairs)}
        demo_pair = [column[split.dataset.demos[int(r)].pair_id] for r in split.pool]
        return self.similarity(split, pair_ids)[:, demo_pair]

    def predict(self, split: FoldSplit, pair_ids: Sequence[int]) -> np.ndarray:
        if self.decode == "mbr":
            pool_rows = np.asarray(split.pool, np.int64)
            if len(pair_ids) == 0:
                return np.zeros(0, np.int64)
            pool_dtw = split.dtw[np.ix_(pool_rows, pool_rows)]
            return pool_rows[mbr_pick(self.scores(split, pair_ids), pool_dtw, self.mbr_temperature)]
        sim = self.similarity(split, pair_ids)
        pool = set(split.pool.tolist())
        picks = []
        for row in sim:
            best = np.nonzero(row >= row.max() - TIE_TOLERANCE)[0]
            rows = [r for i in best for r in split.demos_of(self._train_pairs[i]) if r in pool]
            picks.append(split.medoid(rows))
        return np.asarray(picks, np.int64)


NN_NAMES = ("lang-nn", "grid-nn", "lang-grid-nn")
BASELINES = ("chance", "oracle", *NN_NAMES, *(f"{n}+mbr" for n in NN_NAMES))


BASELINE_SETTINGS = ("model.language",)  # what `dme evaluate --method "lang-nn model.language=minilm"` may set


def make_baseline(name: str, seed: int = 0, **settings: Any) -> ChanceMethod | OracleMethod | NearestNeighbourMethod:
    """A baseline by name; ``settings`` (``**{"model.language": "minilm"}``) only for the NN baselines that use
    language (unknown keys, or a setting for another baseline, raise ``ValueError``)."""
    unknown = sorted(set(settings) - set(BASELINE_SETTINGS))
    if unknown:
        raise ValueError(
            f"baseline {name}: unknown setting(s) {', '.join(unknown)} (baselines take {', '.join(BASELINE_SETTINGS)}; "
            "other settings apply to trained methods only)"
        )
    base, plus, _ = name.partition("+")
    if settings and not (name in BASELINES and base in NN_NAMES and "lang" in base):
        raise ValueError(f"baseline {name}: model.language applies to lang-nn and lang-grid-nn (+mbr) only")
    if name == "chance":
        return ChanceMethod(seed=seed)
    if name == "oracle":
        return OracleMethod()
    if name in BASELINES and base in NN_NAMES:
        language = str(settings.get("model.language", "bow"))
        return NearestNeighbourMethod(
            modality=base.removesuffix("-nn"), decode="mbr" if plus else "argmax", language=language
        )
    raise ValueError(f"unknown baseline {name!r}; choose one of {', '.join(BASELINES)}")
