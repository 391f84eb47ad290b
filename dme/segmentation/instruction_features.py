"""Instruction vectors for ranking: tf-idf bags of words and, optionally, sentence embeddings.

    from dme.segmentation.instruction_features import idf_of, tfidf_matrix
    idf = idf_of(vocab, token_lists)
    x = tfidf_matrix(vocab, idf, token_lists)             # (n, |V|) unit rows, <unk> ignored

``RankingConfig.language``: ``bow`` — tf-idf weighted bag of words over the training vocabulary (``<unk>``
ignored), L2-normalised; ``minilm`` — the cosine of the sentence embeddings of :mod:`dme.language_encoder` (the
training instructions' embeddings are stored in the database, with the encoder's id); ``both`` — the mean of the
two cosines.

Run the tests: ``pytest tests/segmentation/test_ranking_language.py``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dme.language import Vocabulary


def idf_of(vocab: Vocabulary, token_lists: Sequence[Sequence[str]]) -> np.ndarray:
    """(|V|,) smoothed inverse document frequencies log((1 + n) / (1 + df)) + 1 of the instructions."""
    docs = np.stack([vocab.bag_of_words(t) > 0 for t in token_lists]) if len(token_lists) else np.zeros((0, 1))
    df = docs.sum(axis=0) if len(token_lists) else np.zeros(len(vocab))
    return np.log((1.0 + len(token_lists)) / (1.0 + df)) + 1.0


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
