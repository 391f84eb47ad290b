"""Location terms of instructions and the ranking multiplier they give (dme/segmentation/spatial.py)."""

from __future__ import annotations

import numpy as np

from dme.language import tokenize
from dme.segmentation.ranking_config import PAPER_RANKING, RankingConfig
from dme.segmentation.spatial import (
    LocationTerm,
    location_terms,
    motion_directions,
    spatial_preference,
    spatial_words,
)

SENSOR = np.array([0.0, -1.0, 0.5])  # looking along +y: the user's right is +x, up is +z
TARGET = np.array([0.0, 0.0, 0.5])


def test_spatial_words() -> None:
    assert spatial_words(tokenize("Turn the left knob")) == [("right", -1.0)]
    assert spatial_words(tokenize("press the top right button")) == [("up", 1.0), ("right", 1.0)]
    assert spatial_words(tokenize("the middle nozzle")) == [("middle", 0.0)]
    assert spatial_words(tokenize("move it from left to right")) == []  # contradicting words cancel
    assert spatial_words(tokenize("pull the lever")) == []


def test_motion_directions_are_not_locations() -> None:
    """A direction word that says where the part moves does not pick the part; one that places it does."""
    assert spatial_words(tokenize("Rotate the top handle to the left.")) == [("up", 1.0)]
    assert spatial_words(tokenize("grab the window handle and slide it to the right")) == []
    assert spatial_words(tokenize("swing it right")) == []
    assert spatial_words(tokenize("turn the knob left please")) == []
    assert spatial_words(tokenize("move the handle all the way to the right")) == []
    assert spatial_words(tokenize("push the left pane of the window to the right")) == [("right", -1.0)]
    # places, not motions
    assert spatial_words(tokenize("press the knob to the left of the sink")) == [("right", -1.0)]
    assert spatial_words(tokenize("press the button on the left")) == [("right", -1.0)]
    assert spatial_words(tokenize("open the cabinet left door")) == [("right", -1.0)]
    assert location_terms(tokenize("Rotate the third dial from the left to the right")) == [
        LocationTerm("right", -1.0, 3)
    ]
    assert motion_directions(tokenize("turn the bottom knob to the left")) == [False] * 6 + [True]


def test_spatial_preference_orders_competitors() -> None:
    cfg = RankingConfig(spatial_weight=0.8, spatial_ratio=0.5)
    cents = np.array([[-0.2, 0, 0.5], [0.0, 0, 0.5], [0.2, 0, 0.5], [5.0, 0, 0.5]])
    scores = np.array([1.0, 1.0, 1.0, 0.1])  # the far candidate does not compete (ψ < 0.5 · max)
    left = spatial_preference(cents, scores, tokenize("the left knob"), SENSOR, TARGET, cfg)
    np.testing.assert_allclose(left[:3], [1.0, 0.6, 0.2])
    right = spatial_preference(cents, scores, tokenize("the right knob"), SENSOR, TARGET, cfg)
    np.testing.assert_allclose(right[:3], [0.2, 0.6, 1.0])
    middle = spatial_preference(cents, scores, tokenize("the middle knob"), SENSOR, TARGET, cfg)
    assert int(np.argmax(middle)) == 1
    top = spatial_preference(cents + np.array([[0, 0, 0.1]]) * np.arange(4)[:, None], scores,
                             tokenize("the top knob"), SENSOR, TARGET, cfg)  # fmt: skip
    assert int(np.argmax(top[:3])) == 2
    # without location words, with λ = 0 or with one competitor: no effect
    assert np.all(spatial_preference(cents, scores, tokenize("the knob"), SENSOR, TARGET, cfg) == 1.0)
    assert np.all(spatial_preference(cents, scores, tokenize("left"), SENSOR, TARGET, PAPER_RANKING) == 1.0)
    one = np.array([1.0, 0.1, 0.1, 0.1])
    assert np.all(spatial_preference(cents, one, tokenize("the left knob"), SENSOR, TARGET, cfg) == 1.0)


def test_ordinals_and_superlatives() -> None:
    assert location_terms(tokenize("open the second drawer from the top")) == [LocationTerm("up", 1.0, 2)]
    assert location_terms(tokenize("pull the first drawer from the bottom")) == [LocationTerm("up", -1.0, 1)]
    assert location_terms(tokenize("turn the third knob")) == [LocationTerm("auto", 1.0, 3)]
    assert location_terms(tokenize("the last knob on the right")) == [
        LocationTerm("auto", 1.0, -1),
        LocationTerm("right", 1.0),
    ]
    assert spatial_words(tokenize("I need the highest drawer open")) == [("up", 1.0)]
    assert spatial_words(tokenize("the lowest handle")) == [("up", -1.0)]
    assert spatial_words(tokenize("press the lower-left button")) == [("up", -1.0), ("right", -1.0)]


def test_ordinal_preference_counts_levels_not_candidates() -> None:
    """Three drawers stacked 15 cm apart, each seen as two overlapping candidates (front, front + handle)."""
    cfg = RankingConfig(spatial_weight=1.0, spatial_ratio=0.0)
    z = np.array([0.8, 0.8, 0.65, 0.65, 0.5, 0.5])
    cents = np.stack([np.zeros(6), np.zeros(6), z], axis=1)
    scores = np.ones(6)
    second_top = spatial_preference(cents, scores, tokenize("the second drawer from the top"), SENSOR, TARGET, cfg)
    np.testing.assert_array_equal(second_top, [0, 0, 1, 1, 0, 0])
    first_bottom = spatial_preference(cents, scores, tokenize("the first drawer from the bottom"), SENSOR, TARGET, cfg)
    np.testing.assert_array_equal(first_bottom, [0, 0, 0, 0, 1, 1])
    third = spatial_preference(cents, scores, tokenize("open the third drawer"), SENSOR, TARGET, cfg)
    np.testing.assert_array_equal(third, [0, 0, 0, 0, 1, 1])  # no end named, stacked vertically: from the top
    last = spatial_preference(cents, scores, tokenize("the last drawer from the top"), SENSOR, TARGET, cfg)
    np.testing.assert_array_equal(last, [0, 0, 0, 0, 1, 1])
    beyond = spatial_preference(cents, scores, tokenize("the fifth drawer"), SENSOR, TARGET, cfg)
    np.testing.assert_array_equal(beyond, np.ones(6))  # only three levels: no preference
    row = np.stack([np.array([-0.2, 0.0, 0.2]), np.zeros(3), np.full(3, 0.5)], axis=1)
    second = spatial_preference(row, np.ones(3), tokenize("turn the second knob"), SENSOR, TARGET, cfg)
    np.testing.assert_array_equal(second, [0, 1, 0])  # a horizontal row: counted from the left


def test_evenly_spread_candidates_do_not_chain_into_one_level() -> None:
    """A 20 cm face cut into 2, 3 and 4 equal strips: strip centroids 1.7-2.5 cm apart. Chaining consecutive gaps
    below 3 cm made all but the lowest one level, so "the second from the top" picked the bottom strip; a level
    spans at most 3 cm from its first (topmost) position."""
    cfg = RankingConfig(spatial_weight=1.0, spatial_ratio=0.0)
    z = np.array([0.075, 0.067, 0.05, 0.025, 0.0, -0.025, -0.05, -0.067, -0.075])
    cents = np.stack([np.zeros(9), np.zeros(9), z], axis=1)
    second = spatial_preference(cents, np.ones(9), tokenize("the second drawer from the top"), SENSOR, TARGET, cfg)
    np.testing.assert_array_equal(second, [0, 0, 0, 1, 1, 0, 0, 0, 0])
