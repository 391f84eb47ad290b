"""Language fusion (dme.evaluation.fusion) against its formula, and DME's per-fold choice of the weight.

pytest tests/evaluation/test_fusion.py
"""

from __future__ import annotations

import numpy as np
import pytest

from dme.evaluation.decoding import standardise
from dme.evaluation.fusion import fuse, language_vectors
from dme.language import Vocabulary, tokenize


def test_zero_weight_gives_the_scores_back() -> None:
    s = np.random.default_rng(0).normal(size=(3, 7))
    np.testing.assert_array_equal(fuse(s, np.ones_like(s), 0.0), s)


def test_fuse_is_the_sum_of_standardised_rows() -> None:
    rng = np.random.default_rng(1)
    s, lang = rng.normal(size=(4, 9)), rng.uniform(size=(4, 9))
    want = (s - s.mean(1, keepdims=True)) / s.std(1, keepdims=True)
    want += 2.0 * (lang - lang.mean(1, keepdims=True)) / lang.std(1, keepdims=True)
    np.testing.assert_allclose(fuse(s, lang, 2.0), want, atol=1e-12)
    # the scale and offset of the embedding's inner products do not matter
    np.testing.assert_allclose(fuse(5.0 * s + 3.0, lang, 2.0), want, atol=1e-12)
    np.testing.assert_array_equal(standardise(np.ones((2, 3))), np.zeros((2, 3)))  # a constant row: zeros


def test_the_language_can_overturn_a_close_similarity() -> None:
    s = np.array([[1.0, 0.99, 0.0, 0.0]])  # the embedding barely prefers trajectory 0
    lang = np.array([[0.0, 1.0, 0.0, 0.0]])  # the instruction matches trajectory 1's
    assert int(np.argmax(fuse(s, lang, 0.0))) == 0
    assert int(np.argmax(fuse(s, lang, 0.25))) == 1


def test_bow_vectors_are_cosines_of_known_words() -> None:
    token_lists = [tokenize("pull the handle"), tokenize("push the button")]
    vocab = Vocabulary.build(token_lists)
    lib = language_vectors(vocab, "bow", token_lists)
    q = language_vectors(vocab, "bow", [tokenize("pull the red handle")])  # "red": unknown, dropped
    a, b = np.array([1, 1, 1, 0, 0.0]), np.array([0, 1, 0, 1, 1.0])  # pull the handle / push the button
    np.testing.assert_allclose((q @ lib.T)[0], [1.0, a @ b / 3.0], atol=1e-12)
    assert np.all(language_vectors(vocab, "bow", [tokenize("open the drawer")]) @ lib.T < 1.0)


def test_bad_settings_are_refused() -> None:
    vocab = Vocabulary.build([["pull"]])
    with pytest.raises(ValueError, match="fusion language"):
        language_vectors(vocab, "words", [["pull"]])
    with pytest.raises(ValueError, match=">= 0"):
        fuse(np.zeros((1, 2)), np.zeros((1, 2)), -1.0)
    with pytest.raises(ValueError, match="language similarities"):
        fuse(np.zeros((1, 2)), np.zeros((1, 3)), 1.0)
