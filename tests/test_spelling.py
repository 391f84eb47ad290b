"""Typo correction (dme.spelling) against a slow obvious reference, and what the encoder then sees.

pytest tests/test_spelling.py
"""

from __future__ import annotations

import random

import numpy as np
import pytest

from dme.language import Vocabulary, tokenize
from dme.spelling import correct_text, correct_tokens, encoder_dictionary, max_edits, nearest
from tests.data.test_paraphrase import osa_distance as osa  # the textbook dynamic programme

VOCAB = Vocabulary.build(
    [
        tokenize(t)
        for t in (
            "pull the handle",
            "push the handle down",
            "turn the knob",
            "hold the cup",
            "flip the switch",
            "pull the lever",
            "press the button",
            "slide the lever up",
        )
    ]
)


def reference_nearest(token: str, vocab: Vocabulary) -> str | None:
    ok = [
        (osa(token, w), i, w)
        for i, w in enumerate(vocab.words)
        if w.isalpha()
        and w != "<unk>"
        and abs(len(w) - len(token)) <= 1
        and (len(token) >= 4 or len(w) == len(token) + 1)
        and not (len(token) > len(w) and token.startswith(w) and token[len(w) :] != w[-1])  # an inflection ("levers")
    ]
    ok = [x for x in ok if x[0] <= max_edits(token)]
    return min(ok)[2] if ok else None


@pytest.mark.parametrize(
    ("typo", "word"),
    [("hadnle", "handle"), ("hendle", "handle"), ("handdle", "handle"), ("hndle", "handle"), ("pll", "pull"),
     ("swithc", "switch"), ("buton", "button"), ("levr", "lever"), ("pulll", "pull")],
)  # fmt: skip
def test_typos_come_back_as_their_word(typo: str, word: str) -> None:
    assert correct_tokens(["the", typo], VOCAB) == ["the", word]


def test_known_and_english_words_and_short_tokens_stay() -> None:
    assert "tray" in encoder_dictionary() and "tray" not in VOCAB.words
    tokens = ["pull", "the", "tray", "grip", "up", "3", "xyzzyq", "it", "levers", "pulled"]  # inflections stay too
    assert correct_tokens(tokens, VOCAB) == tokens


def test_nearest_agrees_with_the_reference_on_random_typos() -> None:
    rng = random.Random(0)
    words = [w for w in VOCAB.words if w.isalpha() and w != "<unk>"]
    letters = "abcdefghijklmnopqrstuvwxyz"
    for _ in range(400):
        w = list(rng.choice(words))
        for _ in range(rng.choice((1, 2))):
            k = rng.randrange(len(w))
            op = rng.choice(("sub", "del", "ins", "swap"))
            if op == "sub":
                w[k] = rng.choice(letters)
            elif op == "del" and len(w) > 1:
                del w[k]
            elif op == "ins":
                w.insert(k, rng.choice(letters))
            elif k + 1 < len(w):
                w[k], w[k + 1] = w[k + 1], w[k]
        token = "".join(w)
        assert nearest(token, VOCAB) == reference_nearest(token, VOCAB), token


def test_ties_go_to_the_more_frequent_word() -> None:
    vocab = Vocabulary.build([["bolt"], ["bolt"], ["boat"]])  # "bolt" twice: first in the vocabulary
    assert nearest("boxt", vocab) == "bolt"


def test_the_encoder_sees_the_corrected_text() -> None:
    from dme.model.inputs import language_inputs

    assert correct_text("pull the hadnle", VOCAB) == "pull the handle"
    assert correct_text("the to cup on pull ?39", VOCAB) == "the to cup on pull ?39"  # the real pack's placeholders
    typo = language_inputs(VOCAB, "minilm", [tokenize("pull the hadnle")])
    clean = language_inputs(VOCAB, "minilm", [tokenize("pull the handle")])
    np.testing.assert_allclose(typo, clean, atol=1e-6)
    bow = language_inputs(VOCAB, "bow", [tokenize("pull the hadnle")])  # the paper's bag of words: not corrected
    assert bow[0, VOCAB.index["handle"]] == 0 and bow[0, 0] == 1  # the typo counts as <unk>
