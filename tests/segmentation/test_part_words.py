"""The part kind an instruction names (dme.segmentation.part_words) and the ranking's kind term
(dme.segmentation.scoring.kind_preference)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from dme.language import tokenize
from dme.segmentation.part_words import face_is_level, part_kind
from dme.segmentation.scoring import kind_preference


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
        ("switch off the burner", None),  # "switch" is the verb here
        ("could you switch the hob on", None),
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
