"""Language fusion of a retrieval (:mod:`dme.evaluation.fusion`) with an artifact's library instructions.

    from index_builder.language_fusion import fuse_retrieved
    scores, ids = artifact.search(q, len(artifact.library))
    scores, ids = fuse_retrieved(artifact, scores[0], ids[0], "open the top drawer", weight=2.0, language="minilm")

The retrieved trajectories are re-scored with ``z(similarity) + weight · z(language similarity of the request's
instruction to the trajectory's library instruction)`` over what the index returned and sorted by that score
(best first); a trajectory without an instruction (a user library may have none) has language similarity 0. The
library's instruction vectors are computed once per artifact and language (unique texts only; the bags of words
are over the library's own vocabulary, which may have words the model's lacks) and kept with it. The service
(``DME_LANG_FUSION``, a request's ``lang_fusion``), ``dme evaluate-scenes --lang-fusion`` and ``dme sim-eval
--lang-fusion`` all call :func:`fuse_retrieved`.

Run the tests: ``pytest tests/index_builder/test_language_fusion.py``.
"""

from __future__ import annotations

import threading
import weakref

import numpy as np

from dme.evaluation.fusion import FUSION_LANGUAGES, fuse, language_vectors
from dme.language import Vocabulary, tokenize
from index_builder.artifact import Artifact

_LOCK = threading.Lock()
_VECTORS: weakref.WeakKeyDictionary[Artifact, dict[str, tuple[Vocabulary, np.ndarray]]] = weakref.WeakKeyDictionary()


def _library(artifact: Artifact, language: str) -> tuple[Vocabulary, np.ndarray]:
    with _LOCK:
        cached = _VECTORS.get(artifact, {}).get(language)
    if cached is not None:
        return cached
    texts = [e.instruction or "" for e in artifact.library.entries]
    unique = sorted(set(texts))
    tokens = [tokenize(t) for t in unique]
    vocab = Vocabulary.build(tokens)  # the library's own words: a query word no library instruction has cannot match
    vecs = language_vectors(vocab, language, tokens, unique)
    index = {t: i for i, t in enumerate(unique)}
    rows = vecs[[index[t] for t in texts]]
    rows[[i for i, t in enumerate(texts) if not t]] = 0.0  # no instruction: no language evidence
    with _LOCK:
        cached = _VECTORS.setdefault(artifact, {}).setdefault(language, (vocab, rows))
    return cached


def library_language(artifact: Artifact, language: str) -> np.ndarray:
    """(len(library), d) rows whose dot products with :func:`query_language` are the language similarities (bow:
    over the vocabulary of the library's instructions)."""
    return _library(artifact, language)[1]


def query_language(artifact: Artifact, instruction: str, language: str) -> np.ndarray:
    """(d,) the request's instruction in the same space as :func:`library_language`."""
    vocab = _library(artifact, language)[0]
    return language_vectors(vocab, language, [tokenize(instruction)], [instruction])[0]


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
    rows = artifact._row_of_id[i]
    lang = library_language(artifact, language)[rows] @ query_language(artifact, instruction, language)
    fused = fuse(s[None, :], lang[None, :], weight)[0]
    order = np.argsort(-fused, kind="stable")
    return fused[order], i[order]
