"""An artifact's library instructions as language vectors, made once per artifact and language: what language
fusion (:mod:`index_builder.language_fusion`) and the motion-intent term (:mod:`index_builder.motion_intent`) compare
a request's instruction with.

    from index_builder.library_language import library_language, query_language
    sims = library_language(artifact, "minilm") @ query_language(artifact, "open the top drawer", "minilm")

Unique texts only; the bags of words are over the library's own vocabulary (which may have words the model's
lacks); the encoder sees each instruction's tokens joined (:func:`dme.evaluation.fusion.language_vectors`).

Run the tests: ``pytest tests/index_builder/test_language_fusion.py``.
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass

import numpy as np

from dme.evaluation.fusion import language_vectors
from dme.language import Vocabulary, tokenize
from index_builder.artifact import Artifact

_LOCK = threading.Lock()
_TABLES: weakref.WeakKeyDictionary[Artifact, dict[str, _Table]] = weakref.WeakKeyDictionary()


@dataclass(frozen=True)
class _Table:
    vocab: Vocabulary  # the library's own words
    vectors: np.ndarray  # (U, d): one row per distinct library instruction
    of_row: np.ndarray  # (n,) int: each library row's instruction in ``vectors``, −1 for none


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
