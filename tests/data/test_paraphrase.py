"""dme.data.paraphrase: deterministic rewordings by kind; spatial words kept; misspellings bounded.

pytest tests/data/test_paraphrase.py
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter

import pytest

from dme.data.paraphrase import KINDS, PROTECTED, SPATIAL_WORDS, reword, reword_all
from dme.language import tokenize

INSTRUCTIONS = (
    "Open the top drawer.",
    "pull the second drawer from the top towards you",
    "Rotate the oven's top knob clockwise to turn on the burner.",
    "could you open the drawer at the bottom",
    "I need the lowest drawer open",
    "slide the pane back to the left",
    "Turn the faucet's left handle counterclockwise.",
    "push the lower-left button",
    "use the little handle to slide the window open",
    "twist the dial to turn the stove off",
    "Press the middle button.",
    "grab the window handle and slide it to the right",
)
VOCAB = ("<unk>", *sorted({w for t in INSTRUCTIONS for w in tokenize(t)}))


def osa_distance(a: str, b: str) -> int:
    """Edit distance with insertions, deletions, substitutions and adjacent swaps (optimal string alignment)."""
    d = [[0] * (len(b) + 1) for _ in range(len(a) + 1)]
    for i in range(len(a) + 1):
        d[i][0] = i
    for j in range(len(b) + 1):
        d[0][j] = j
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            cost = a[i - 1] != b[j - 1]
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                d[i][j] = min(d[i][j], d[i - 2][j - 2] + 1)
    return d[-1][-1]


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_changes_every_instruction(kind: str) -> None:
    for text in INSTRUCTIONS:
        out = reword(text, kind, seed=0, vocabulary=VOCAB)
        assert out != " ".join(tokenize(text)), (kind, text)
        assert out == " ".join(tokenize(out))  # already in tokenised form


@pytest.mark.parametrize("kind", KINDS)
def test_deterministic_per_seed_and_across_processes(kind: str) -> None:
    here = [reword(t, kind, seed=7, vocabulary=VOCAB) for t in INSTRUCTIONS]
    assert here == [reword(t, kind, seed=7, vocabulary=VOCAB) for t in INSTRUCTIONS]
    code = (
        "from dme.data.paraphrase import reword; import sys, json; a = json.loads(sys.argv[1]); "
        "print(json.dumps([reword(t, a['kind'], seed=7, vocabulary=a['vocab']) for t in a['texts']]))"
    )
    arg = json.dumps({"kind": kind, "vocab": VOCAB, "texts": INSTRUCTIONS})
    other = subprocess.run([sys.executable, "-c", code, arg], capture_output=True, text=True, check=True)
    assert json.loads(other.stdout) == here  # no per-process hash randomisation in the choice


def test_seeds_give_different_rewordings() -> None:
    for kind in ("politeness", "filler", "misspelling"):
        variants = {tuple(reword(t, kind, seed=s) for t in INSTRUCTIONS) for s in range(5)}
        assert len(variants) > 1, kind


@pytest.mark.parametrize("kind", KINDS)
def test_spatial_and_direction_words_preserved(kind: str) -> None:
    verbs = {"open", "shut"} if kind == "synonym" else set()  # synonym may say "pull open" / "close"
    for seed in range(4):
        for text in (*INSTRUCTIONS, "shut the drawer in the middle"):
            out = reword(text, kind, seed=seed, vocabulary=VOCAB)
            before = Counter(w for w in tokenize(text) if w in PROTECTED - verbs)
            assert Counter(w for w in out.split() if w in PROTECTED - verbs) == before, (kind, text, out)
            spatial = [w for w in out.split() if w in SPATIAL_WORDS]
            want = [w for w in tokenize(text) if w in SPATIAL_WORDS]
            assert (sorted(spatial) == sorted(want)) if kind == "word_order" else (spatial == want), (kind, out)


def test_word_order_is_a_permutation() -> None:
    for seed in range(4):
        for text in INSTRUCTIONS:
            assert sorted(reword(text, "word_order", seed=seed).split()) == sorted(tokenize(text))


def test_misspelling_distance_is_one_or_two_edits_in_content_words() -> None:
    for seed in range(6):
        for text in INSTRUCTIONS:
            orig = " ".join(tokenize(text))
            out = reword(text, "misspelling", seed=seed)
            assert 1 <= osa_distance(orig, out) <= 2, (text, out)
            changed = [(a, b) for a, b in zip(orig.split(), out.split(), strict=True) if a != b]
            assert 1 <= len(changed) <= 2
            assert all(a not in PROTECTED and len(a) >= 4 for a, _ in changed)


def test_unseen_word_is_outside_the_vocabulary() -> None:
    for seed in range(4):
        for text in INSTRUCTIONS:
            out = reword(text, "unseen_word", seed=seed, vocabulary=VOCAB).split()
            orig = tokenize(text)
            assert len(out) == len(orig)
            new = [b for a, b in zip(orig, out, strict=True) if a != b]
            assert len(new) == 1 and new[0] not in VOCAB


def test_synonym_examples() -> None:
    assert reword("open the top drawer", "synonym") == "pull open the top draw"
    assert reword("turn the faucet off", "synonym").split()[2] == "tap"
    assert "dial" in reword("rotate the knob", "synonym").split()
    assert reword("turn on the burner", "synonym").startswith("turn on")  # a phrasal verb, not a rotation


def test_reword_all_counts_changes() -> None:
    out, changed = reword_all(["open the drawer", "the"], "synonym")
    assert out == ["pull open the draw", "the"] and changed == 1


def test_bad_input_errors() -> None:
    with pytest.raises(ValueError, match="choose one of"):
        reword("open it", "shout")
    with pytest.raises(ValueError, match="vocabulary"):
        reword("open the drawer", "unseen_word")
    with pytest.raises(ValueError, match="no words"):
        reword("?!", "filler")
    with pytest.raises(TypeError, match="string"):
        reword(None, "filler")  # type: ignore[arg-type]
