"""Language fusion of a retrieval (:mod:`dme.evaluation.fusion`) with an artifact's library instructions.

    from index_builder.language_fusion import fuse_retrieved, fusion_k
    scores, ids = artifact.search(q, fusion_k(artifact))
    scores, ids = fuse_retrieved(artifact, scores[0], ids[0], "open the top drawer", weight=2.0, language="minilm")

The retrieved trajectories are re-scored with ``z(similarity) + weight · z(language similarity of the request's
instruction to the trajectory's library instruction)`` over what the index returned and sorted by that score
(best first); a trajectory without an instruction (a user library may have none) has language similarity 0. What
is re-scored is the whole library up to :data:`FUSION_POOL` trajectories, else the index's top that many
(:func:`fusion_k`: a library of 10⁶ is not standardised whole on every request). The
library's instruction vectors are computed once per artifact and language (unique texts only; the bags of words
are over the library's own vocabulary, which may have words the model's lacks) and kept with it. The service
(``DME_LANG_FUSION``, a request's ``lang_fusion``), ``dme evaluate-scenes --lang-fusion`` and ``dme sim-eval
--lang-fusion`` all call :func:`fuse_retrieved`.

Run the tests: ``pytest tests/index_builder/test_language_fusion.py``.
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass

import numpy as np

from dme.evaluation.fusion import FUSION_LANGUAGES, fuse, language_vectors
from dme.language import Vocabulary, tokenize
from index_builder.artifact import Artifact

FUSION_POOL = 4096  # trajectories re-scored: the whole library up to this size, else the index's top this many

_LOCK = threading.Lock()
_TABLES: weakref.WeakKeyDictionary[Artifact, dict[str, _Table]] = weakref.WeakKeyDictionary()


@dataclass(frozen=True)
class _Table:
    vocab: Vocabulary  # the library's own words
    vectors: np.ndarray  # (U, d): one row per distinct library instruction
    of_row: np.ndarray  # (n,) int: each library row's instruction in ``vectors``, −1 for none


def fusion_k(artifact: Artifact) -> int:
    """How many trajectories a fused request retrieves and re-scores (:data:`FUSION_POOL` at most)."""
    return min(len(artifact.library), FUSION_POOL)


def prepare(artifact: Artifact, language: str) -> _Table:
    """The library's instruction vectors for ``language``, made once per artifact (distinct texts only)."""
    with _LOCK:
        cached = _TABLES.get(artifact, {}).get(language)
    if cached is not None:
        return cached
    texts = [e.instruction or "" for e in artifact.library.entries]
    unique = sorted({t for t in texts if t})
    tokens = [tokenize(t) for t in unique]
    vocab = Vocabulary.build(tokens)  # the library's own words: a query word no library instruction has cannot match
    index = {t: i for i, t in enumerate(unique)}
    table = _Table(
        vocab,
        language_vectors(vocab, language, tokens),  # the encoder sees each instruction's tokens joined
        np.array([index.get(t, -1) if t else -1 for t in texts], np.int64),
    )
    with _LOCK:
        return _TABLES.setdefault(artifact, {}).setdefault(language, table)


def library_language(artifact: Artifact, language: str) -> np.ndarray:
    """(len(library), d) rows whose dot products with :func:`query_language` are the language similarities (bow:
    over the vocabulary of the library's instructions); a row without an instruction is zero."""
    t = prepare(artifact, language)
    rows = t.vectors[np.maximum(t.of_row, 0)] if len(t.vectors) else np.zeros((len(t.of_row), 1))
    rows[t.of_row < 0] = 0.0
    return rows


def query_language(artifact: Artifact, instruction: str, language: str) -> np.ndarray:
    """(d,) the request's instruction in the same space as :func:`library_language`."""
    vocab = prepare(artifact, language).vocab
    return language_vectors(vocab, language, [tokenize(instruction)])[0]


def fuse_retrieved(
    artifact: Artifact, scores: np.ndarray, ids: np.ndarray, instruction: str, weight: float, language: str
) -> tuple[np.ndarray, np.ndarray]:
    """(fused scores, ids) of the retrieved trajectories (``ids`` ≥ 0), best first; ``weight`` 0: unchanged."""
    if language not in FUSION_LANGUAGES:
        raise ValueError(f"fusion language {language!r}: choose one of {', '.join(FUSION_LANGUAGES)}")
    if weight == 0:
        return scores, ids
    valid = np.asarray(ids) >= 0
    s, i = np.asarray(scores, np.float64)[valid], np.asarray(ids)[valid]
    table = prepare(artifact, language)
    of = table.of_row[artifact._row_of_id[i]]
    per_text = table.vectors @ query_language(artifact, instruction, language) if len(table.vectors) else np.zeros(1)
    lang = np.where(of >= 0, per_text[np.maximum(of, 0)], 0.0)
    fused = fuse(s[None, :], lang[None, :], weight)[0]
    order = np.argsort(-fused, kind="stable")
    return fused[order], i[order]
