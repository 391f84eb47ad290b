"""Language fusion: a method's scores over the library, fused with how alike the query's instruction is to each
library trajectory's own instruction.

    from dme.evaluation.fusion import fuse, language_vectors
    lib = language_vectors(vocab, "minilm", library_tokens, library_texts)      # (N, d) unit rows
    q = language_vectors(vocab, "minilm", [tokens])                             # (1, d)
    fused = fuse(scores, q @ lib.T, weight=2.0)                                  # then argmax or mbr

``fuse(s, l, γ) = z(s) + γ · z(l)``, ``z`` standardising each row over the library (zero mean, unit std), so γ
does not depend on the scale of the embedding's inner products; γ = 0 gives the scores back unchanged (the paper's
inference). The language similarity ``l`` is the cosine of :func:`language_vectors`: bags of words over the model's
vocabulary (``bow``, unknown words dropped), sentence embeddings of :mod:`dme.language_encoder` (``minilm``), or the
mean of the two cosines (``both``).

Why: DME embeds the part and the instruction jointly; on an input unlike its training world (a real sensor's
part, a real appliance) its nearest trajectories can come from demonstrations whose instruction has nothing to do
with the request. The library's own instructions say what each demonstration did, so the language similarity is a
prior that needs no training. It is not in the paper. γ is chosen on validation data: by
:class:`dme.model.method.DMEMethod` on each fold's validation objects (``train.lang_fusion=auto``), and for the
service (``DME_LANG_FUSION``) on the scene benchmark's val split (docs/results.md).

Run the tests: ``pytest tests/evaluation/test_fusion.py``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dme.evaluation.decoding import standardise
from dme.language import Vocabulary

FUSION_LANGUAGES = ("bow", "minilm", "both")
# the weights ``train.lang_fusion=auto`` chooses from on the validation objects (0 first: ties keep the paper's)
AUTO_WEIGHTS = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0)
MAX_LANG_FUSION = 16.0  # the largest weight the service takes (beyond it the language alone decides)


def fuse(scores: np.ndarray, language_sims: np.ndarray, weight: float) -> np.ndarray:
    """(Q, N) ``z(scores) + weight · z(language_sims)``; ``weight`` 0: ``scores`` as they are (float64)."""
    if not weight >= 0:
        raise ValueError(f"language fusion weight {weight} must be >= 0")
    s = np.atleast_2d(np.asarray(scores, np.float64))
    if weight == 0:
        return s
    lang = np.atleast_2d(np.asarray(language_sims, np.float64))
    if lang.shape != s.shape:
        raise ValueError(f"language fusion: scores {s.shape} but language similarities {lang.shape}")
    return standardise(s) + weight * standardise(lang)


def unit_rows(a: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length (float64; zero rows stay zero): their dot products are cosines."""
    a = np.asarray(a, np.float64)
    n = np.linalg.norm(a, axis=1, keepdims=True)
    return np.divide(a, n, out=np.zeros_like(a), where=n > 0)


def language_vectors(
    vocab: Vocabulary, language: str, token_lists: Sequence[Sequence[str]], texts: Sequence[str] | None = None
) -> np.ndarray:
    """(n, d) rows whose dot products are the ``language`` similarities of the instructions (bow: the unit bags
    of words over ``vocab``, ``<unk>`` dropped; minilm: the encoder's unit embeddings of ``texts``, default the
    token lists joined; both: the two concatenated and scaled by 1/√2, so a dot product is the mean cosine)."""
    if language not in FUSION_LANGUAGES:
        raise ValueError(f"fusion language {language!r}: choose one of {', '.join(FUSION_LANGUAGES)}")
    parts = []
    if language in ("bow", "both"):
        bow = vocab.bag_of_words_batch([list(t) for t in token_lists]).astype(np.float64)
        bow = bow.reshape(len(token_lists), len(vocab))
        bow[:, 0] = 0.0  # <unk>: unknown words never match
        parts.append(unit_rows(bow))
    if language in ("minilm", "both"):
        from dme.language_encoder import DIM, embed_texts, encoder_text
        from dme.spelling import correct_text

        if texts is None:
            texts = [encoder_text(t) for t in token_lists]
        if len(texts) != len(token_lists):
            raise ValueError(f"language_vectors: {len(texts)} texts for {len(token_lists)} token lists")
        texts = [correct_text(t, vocab) for t in texts]  # typos corrected against vocab (dme.spelling)
        emb = embed_texts(texts) if len(texts) else np.zeros((0, DIM), np.float32)
        parts.append(unit_rows(emb))
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1) / np.sqrt(2.0)
