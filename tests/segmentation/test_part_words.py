"""The part kind an instruction names (dme.segmentation.part_words) and the ranking's kind and face-size terms
(dme.segmentation.scoring.kind_preference, face_size_preference)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from dme.language import tokenize
from dme.segmentation.part_words import face_is_level, part_kind
from dme.segmentation.ranking_config import PAPER_RANKING, RankingConfig
from dme.segmentation.scoring import face_size_preference, kind_preference


@pytest.mark.parametrize(
    ("text", "kind"),
    [
        ("open the top drawer", "face"),
        ("pull out the lower draw", "face"),  # the paraphrase set's misspelling of drawer
        ("close the sliding door", "face"),
        ("slide the window closed", "face"),
        ("lift the lid of the kettle", "face"),
        ("pull the top drawer open by its handle", "feature"),  # the hand takes the handle
        ("grab the door's handle and slide it to the right", "feature"),
        ("turn the stove knob off", "feature"),
        ("twist the dial to light the stove", "feature"),
        ("press the red button", "feature"),
        ("flip the light switch", "feature"),
        ("flip the door's switch", "feature"),  # after a possessive
        ("switch off the burner", "feature"),  # "switch" is the verb here; a burner is switched by its knob
        ("could you switch the hob on", "feature"),
        ("now light the ring", "feature"),
        ("clean the hob", None),  # no verb of switching
        ("put the pot on the stove", None),
        ("can you open the fridge", "face"),  # an appliance opened or closed: its door
        ("close the microwave for me", "face"),
        ("open the cabinet by its handle", "feature"),  # the feature still wins
        ("turn on the oven", None),  # an appliance switched on: the words do not say which part
        ("toggle the power", None),
        ("turn on the faucet", None),
        ("latch the drawer", "face"),  # "latch" the verb (a rewording of "shut")
        ("lift the latch", "feature"),
        ("pull out the compartment", "face"),  # words the training worlds lack (dme.data.paraphrase.UNSEEN)
        ("spin the rotary", "feature"),
        ("open the top drawre", "face"),  # typos of the kind nouns
        ("turn the stove knbo off", "feature"),
        ("", None),
    ],
)
def test_part_kind(text: str, kind: str | None) -> None:
    assert part_kind(tokenize(text)) == kind


def test_face_is_level_only_for_lids_and_covers() -> None:
    assert face_is_level(tokenize("lift the cover"))
    assert not face_is_level(tokenize("open the top drawer"))


def _cand(panel: bool, normal: tuple[float, float, float]) -> SimpleNamespace:
    return SimpleNamespace(panel=panel, body_normal=np.array(normal))


UPRIGHT_PANEL = _cand(True, (0.0, -1.0, 0.0))  # a drawer front facing the sensor
LEVEL_PANEL = _cand(True, (0.0, 0.0, 1.0))  # the cabinet's top
FEATURE = _cand(False, (0.0, -1.0, 0.0))  # a handle on the front


def test_kind_preference_keeps_the_named_kind() -> None:
    cands = [UPRIGHT_PANEL, LEVEL_PANEL, FEATURE]
    np.testing.assert_allclose(kind_preference(cands, tokenize("open the top drawer"), 0.9), [1.0, 0.1, 0.1])
    np.testing.assert_allclose(kind_preference(cands, tokenize("lift the lid"), 0.9), [1.0, 1.0, 0.1])
    np.testing.assert_allclose(kind_preference(cands, tokenize("pull the drawer handle"), 0.9), [0.1, 0.1, 1.0])
    np.testing.assert_allclose(kind_preference(cands, tokenize("turn on the faucet"), 0.9), [1.0, 1.0, 1.0])


def test_kind_preference_is_neutral_when_no_candidate_has_the_kind() -> None:
    np.testing.assert_allclose(kind_preference([FEATURE, FEATURE], tokenize("open the drawer"), 1.0), [1.0, 1.0])
    np.testing.assert_allclose(kind_preference([LEVEL_PANEL], tokenize("open the drawer"), 1.0), [1.0])
    assert kind_preference([], tokenize("open the drawer"), 1.0).shape == (0,)


SMALL_PANEL = _cand(True, (0.0, -1.0, 0.0))  # a drawer front beside the door
# principal extents (m): a 40 × 60 cm door, a 40 × 15 cm drawer front, the 50 × 40 cm top, a 12 cm handle
EXTENTS = np.array([[0.6, 0.4, 0.02], [0.4, 0.15, 0.02], [0.5, 0.4, 0.02], [0.12, 0.03, 0.03]])


def test_face_size_prefers_the_biggest_face_without_location_words() -> None:
    cands = [UPRIGHT_PANEL, SMALL_PANEL, LEVEL_PANEL, FEATURE]
    out = face_size_preference(cands, tokenize("open the door"), EXTENTS, 2.0)
    # the upright faces by (area / largest)²; the level top and the handle are not of the kind (the kind term's)
    np.testing.assert_allclose(out, [1.0, (0.06 / 0.24) ** 2, 1.0, 1.0])
    np.testing.assert_allclose(face_size_preference(cands, tokenize("open the door"), EXTENTS, 1.0)[1], 0.25)


@pytest.mark.parametrize(
    "text",
    [
        "open the top drawer",  # location words choose among the faces
        "open the second drawer from the left",
        "pull the drawer handle",  # a feature
        "turn on the faucet",  # no kind
    ],
)
def test_face_size_is_neutral_otherwise(text: str) -> None:
    cands = [UPRIGHT_PANEL, SMALL_PANEL, LEVEL_PANEL, FEATURE]
    np.testing.assert_allclose(face_size_preference(cands, tokenize(text), EXTENTS, 2.0), np.ones(4))


def test_face_size_is_neutral_without_a_face_candidate() -> None:
    out = face_size_preference([FEATURE, FEATURE], tokenize("open the door"), EXTENTS[[3, 3]], 2.0)
    np.testing.assert_allclose(out, [1.0, 1.0])


def test_the_papers_ranking_has_no_face_size_term() -> None:
    assert PAPER_RANKING.face_size_power == 0.0
    assert RankingConfig().face_size_power == 2.0
