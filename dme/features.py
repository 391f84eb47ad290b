"""Per-pair inputs shared by the baselines and the model: the bag of words and the coarse 10³ grid.

The vocabulary is always built from the training side of a split (never from test pairs).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from dme.data.dataset import Dataset
from dme.data.types import Pair
from dme.language import Vocabulary


def training_vocabulary(ds: Dataset, pair_ids: Iterable[int]) -> Vocabulary:
    """Vocabulary over the instructions of the given (training) pairs."""
    return Vocabulary.build(ds.pair_by_id[p].instruction.tokens for p in pair_ids)


def bag_of_words(ds: Dataset, vocab: Vocabulary, pair_ids: Sequence[int]) -> np.ndarray:
    """(len(pair_ids), |V|) word counts; unknown words land in the ``<unk>`` column."""
    return vocab.bag_of_words_batch([ds.pair_by_id[p].instruction.tokens for p in pair_ids])


def coarse_grid(pair: Pair) -> np.ndarray:
    """The pair's 10³ occupancy grid (2.5 cm cells): shipped by the dataset, else computed from the part."""
    if pair.grid is not None:
        return pair.grid
    from dme.grids import coarse_grid as grid_of_points

    assert pair.part is not None  # Pair validation guarantees a part or a grid
    return grid_of_points(pair.part.points)


def coarse_grids(ds: Dataset, pair_ids: Sequence[int]) -> np.ndarray:
    """(len(pair_ids), 1000) flattened coarse grids."""
    return np.stack([coarse_grid(ds.pair_by_id[p]).reshape(-1) for p in pair_ids]).astype(np.float32)
