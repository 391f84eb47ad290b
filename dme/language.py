"""Bag-of-words language representation (docs/method.md §3 "Language").

Tokenisation follows the Keras ``Tokenizer`` the real pack was built with: lower-case, the characters
``!"#$%&()*+,-./:;<=>?@[\\]^_`{|}~``, tab and newline become spaces, apostrophes are kept, split on spaces.
The vocabulary is built from training folds only; unknown words are counted in a dedicated ``<unk>`` slot.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

_FILTERS = '!"#$%&()*+,-./:;<=>?@[\\]^_`{|}~\t\n'
_TABLE = str.maketrans(dict.fromkeys(_FILTERS, " "))
UNKNOWN = "<unk>"


def tokenize(text: str) -> list[str]:
    """Lower-case word tokens of ``text`` (Keras Tokenizer semantics)."""
    return [t for t in text.lower().translate(_TABLE).split(" ") if t]


@dataclass(frozen=True)
class Vocabulary:
    """Word → column index; column 0 is ``<unk>``. Order: by training count, then first appearance."""

    words: tuple[str, ...]

    @classmethod
    def build(cls, token_lists: Iterable[Sequence[str]], max_size: int | None = None) -> Vocabulary:
        counts: Counter[str] = Counter()
        first: dict[str, int] = {}
        for tokens in token_lists:
            for t in tokens:
                counts[t] += 1
                first.setdefault(t, len(first))
        ordered = sorted(counts, key=lambda w: (-counts[w], first[w]))
        if max_size is not None:
            ordered = ordered[: max(0, max_size - 1)]
        return cls((UNKNOWN, *ordered))

    def __len__(self) -> int:
        return len(self.words)

    @property
    def index(self) -> dict[str, int]:
        return {w: i for i, w in enumerate(self.words)}

    def bag_of_words(self, tokens: Sequence[str]) -> np.ndarray:
        """Counts per vocabulary word (float32); words not in the vocabulary are counted in ``<unk>``."""
        idx = self.index
        v = np.zeros(len(self.words), np.float32)
        for t in tokens:
            v[idx.get(t, 0)] += 1.0
        return v

    def bag_of_words_batch(self, token_lists: Sequence[Sequence[str]]) -> np.ndarray:
        return np.stack([self.bag_of_words(t) for t in token_lists]) if token_lists else np.zeros((0, len(self)))

    def to_json(self) -> str:
        return json.dumps({"words": list(self.words)})

    @classmethod
    def from_json(cls, text: str) -> Vocabulary:
        words = json.loads(text)["words"]
        if not words or words[0] != UNKNOWN or not all(isinstance(w, str) for w in words):
            raise ValueError("vocabulary JSON: 'words' must be a list of strings starting with '<unk>'")
        return cls(tuple(words))
