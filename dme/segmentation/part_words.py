"""Which kind of segment an instruction is about: a flat face a joint moves (a drawer front, a door, a window
sash, a lid) or a grasp feature on a body (a handle, a knob, a button, a lever).

The two kinds come from different steps of the segmentation: grasp features are the Difference-of-Normals
candidates, faces the panel candidates (:mod:`.panels`). Their grids and sizes do not tell them apart across
appliances (a stove knob of one model is as big as the window sash of another), but the words do: people name
the grasp feature when they mean it ("pull the drawer open by its handle", "turn the stove knob") and the face
otherwise ("open the top drawer", "slide the window closed"). So:

* any feature noun → ``"feature"`` (the feature is what the hand takes, even when the face is named too);
* else any face noun → ``"face"``;
* else an appliance that opens by a door, with a verb of opening or closing ("open the fridge", "close the
  microwave") → ``"face"``: what opens is its door;
* else a heat source with a verb of switching ("turn on the burner", "light the hob ring", "switch off the stove")
  → ``"feature"``: what the hand turns is its control knob;
* else (``"turn on the faucet"``, ``"run the hot water"``) → ``None``: the words do not say.

A token within a typo of a kind noun is read as that noun (:func:`dme.spelling.correct_tokens` against the two
lists: "drawre" is a drawer, "knbo" a knob; an English word of the sentence encoder's dictionary stays itself).

Verbs that are also feature nouns ("switch the hob on", "toggle it", "press the button") are read as nouns only
after a determiner, a possessive or another noun ("the switch", "the door's switch", "light switch").

    from dme.segmentation.part_words import part_kind
    part_kind(tokenize("open the drawer by its handle"))   # 'feature'
    part_kind(tokenize("close the sliding door"))          # 'face'
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

from dme.language import Vocabulary
from dme.spelling import correct_tokens

FEATURE_NOUNS = frozenset(
    {"handle", "handles", "knob", "knobs", "dial", "dials", "button", "buttons", "lever", "levers", "grip", "grips",
     "handgrip", "latch", "latches", "tab", "tabs", "switch", "switches", "toggle", "toggles", "key", "keys", "trigger",
     "pushbutton", "joystick", "slider", "crank", "wheel", "rotary", "rocker", "flipper", "nob", "knobb", "handel",
     "buton"}
)  # fmt: skip  # the last four: common misspellings
FACE_NOUNS = frozenset(
    {"drawer", "drawers", "draw", "draws", "door", "doors", "window", "windows", "sash", "sashes", "pane", "panes",
     "lid", "lids", "cover", "flap", "flaps", "hatch", "panel", "shutter", "shutters", "gate", "tray", "compartment",
     "casement", "glazing", "drawr", "dore"}
)  # fmt: skip
# appliances whose door is what "open" / "close" moves, and the verbs that say so
ENCLOSURE_NOUNS = frozenset(
    {"fridge", "fridges", "refrigerator", "freezer", "microwave", "oven", "safe", "dishwasher", "cabinet", "cabinets",
     "cupboard", "cupboards", "wardrobe", "closet", "locker", "washer", "dryer"}
)  # fmt: skip
OPEN_VERBS = frozenset({"open", "opened", "opening", "close", "closed", "closing", "shut", "unlatch"})
# heat sources whose control is what "turn on" / "switch off" moves, and the verbs that say so
HEAT_NOUNS = frozenset({"burner", "burners", "hob", "hobs", "ring", "rings", "stove", "cooktop", "cooker", "flame"})
SWITCH_VERBS = frozenset(
    {"turn", "turning", "switch", "switching", "light", "ignite", "lower", "raise", "heat", "simmer", "start", "stop"}
)  # not "on" / "off" alone: "put the pot on the stove" is no switching
# words that are verbs as often as feature nouns: nouns only after one of these (a determiner, an adjective, a noun
# that names what kind: "the light switch") or after a possessive ("the door's switch")
_VERB_LIKE = frozenset({"switch", "toggle", "key", "crank", "trigger", "latch", "wheel"})
_DETERMINERS = frozenset({"the", "a", "an", "this", "that", "its", "your", "my", "each", "other", "power", "light",
                          "wall", "main", "red", "black", "white", "small", "little", "big", "large", "left", "right",
                          "top", "bottom", "middle", "upper", "lower", "first", "second", "third", "last"})  # fmt: skip


def _is_noun(words: Sequence[str], tokens: Sequence[str], i: int) -> bool:
    """Whether ``words[i]`` (``tokens[i]`` without a possessive 's, typos corrected) is used as a noun."""
    if words[i] not in _VERB_LIKE:
        return True
    return i > 0 and (words[i - 1] in _DETERMINERS or tokens[i - 1].endswith("'s"))


def _stem(token: str) -> str:
    return token[:-2] if token.endswith("'s") else token


@functools.cache
def _lexicon() -> Vocabulary:
    return Vocabulary.build([sorted(FEATURE_NOUNS | FACE_NOUNS)])


def part_kind(tokens: Sequence[str]) -> str | None:
    """``"feature"``, ``"face"`` or ``None`` for lower-case tokens (see the module docstring)."""
    words = correct_tokens([_stem(t) for t in tokens], _lexicon())
    if any(w in FEATURE_NOUNS and _is_noun(words, tokens, i) for i, w in enumerate(words)):
        return "feature"
    if any(w in FACE_NOUNS for w in words):
        return "face"
    present = set(words)
    if present & ENCLOSURE_NOUNS and present & OPEN_VERBS:
        return "face"
    if present & HEAT_NOUNS and present & SWITCH_VERBS:
        return "feature"
    return None


_LEVEL_FACES = frozenset({"lid", "lids", "cover", "hatch", "tray", "trays"})


def face_is_level(tokens: Sequence[str]) -> bool:
    """True when the instruction's face may lie level (a lid, a cover, a hatch, a tray); drawer fronts, doors and
    windows stand upright."""
    return bool({_stem(t) for t in tokens} & _LEVEL_FACES)
