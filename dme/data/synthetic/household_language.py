"""Instructions for the household world, worded the way different people say them.

Synonyms (tap / faucet, cupboard / cabinet, hob / stove / cooker, dial / knob, press / push), politeness and
filler ("Please", "Could you ...?", "for me"), and spatial or ordinal words where parts repeat ("the second knob
from the left", "the rightmost knob", "the top drawer", "the bottom left drawer"). Conventions the words rely on:
a stove knob or a tap turned anticlockwise turns it on; a mixer lever lifted turns the water on, to the left is
hot. Old-world parts (on the Robobarista-like appliances of the mix) keep :mod:`dme.data.synthetic.language`.

    python -c "from dme.data.synthetic.household_language import TEMPLATES; print(sorted(TEMPLATES))"
"""

from __future__ import annotations

import numpy as np

from dme.data.synthetic.language import instruction_text as old_instruction_text

DOOR_NOUNS = {
    "kitchen cabinet": ["cupboard door", "cabinet door", "door", "cupboard", "cabinet"],
    "wall cabinet": ["cupboard door", "cabinet door", "wall cupboard", "cupboard", "door"],
    "fridge": ["fridge door", "refrigerator door", "fridge", "door", "fridge door"],
    "microwave oven": ["microwave door", "door", "microwave", "microwave door"],
    "range cooker": ["oven door", "oven", "cooker door", "oven door"],
    "safe": ["safe door", "door", "safe"],
    "dishwasher": ["dishwasher door", "dishwasher", "door"],
}
KNOB_NOUNS = {
    "range cooker": ["knob", "dial", "stove knob", "cooker knob", "burner knob", "control knob"],
    "hob": ["knob", "dial", "hob knob", "stove knob", "burner knob", "control"],
}
NOUNS = {
    "drawer": ["drawer", "drawer", "drawer", "kitchen drawer"],
    "knob": ["knob", "dial", "control knob"],
    "dial": ["dial", "knob", "timer dial", "dial"],
    "tap": ["tap", "faucet", "tap handle", "handle", "tap"],
    "mixer": ["tap lever", "faucet handle", "lever", "mixer handle", "tap handle", "faucet lever"],
    "spout": ["spout", "tap spout", "faucet spout", "faucet", "tap"],
    "window": ["window", "sliding window", "window pane", "sash"],
    "sliding door": ["sliding door", "wardrobe door", "closet door", "door"],
    "button": ["button", "button", "push button", "key"],
    "lid knob": ["lid knob", "knob on the lid", "lid handle"],
    "switch": ["switch", "light switch", "switch", "rocker"],
}
SWITCH_KINDS = ("wall switches", "kettle")
RING = ["burner", "ring", "hob ring", "hotplate", "burner"]
CW = ["clockwise", "clockwise", "to the right"]
CCW = ["anticlockwise", "counterclockwise", "counter-clockwise", "to the left"]
PRESS = ["Press", "Push", "Press", "Tap", "Hit"]

TEMPLATES: dict[str, list[str]] = {
    "drawer_pull_open": [
        "open the {pos}{noun}",
        "pull the {pos}{noun} open",
        "pull out the {pos}{noun}",
        "pull the {pos}{noun} out by its handle",
        "slide the {pos}{noun} out",
    ],
    "drawer_push_closed": [
        "close the {pos}{noun}",
        "push the {pos}{noun} shut",
        "push the {pos}{noun} in",
        "shut the {pos}{noun}",
        "slide the {pos}{noun} closed",
    ],
    "door_pull_open": [
        "open the {pos}{noun}",
        "pull the {pos}{noun} open",
        "pull the handle to open the {pos}{noun}",
        "swing the {pos}{noun} open",
        "open up the {pos}{noun}",
    ],
    "door_push_closed": [
        "close the {pos}{noun}",
        "push the {pos}{noun} shut",
        "shut the {pos}{noun}",
        "swing the {pos}{noun} closed",
    ],
    "handle_drawer_pull_open": [
        "pull the {pos}{noun} open by its handle",
        "grab the handle of the {pos}{noun} and pull",
        "pull on the {pos}{noun} handle{post}",
        "take the {pos}handle{post} and pull the {noun} out",
    ],
    "handle_drawer_push_closed": [
        "push the {pos}{noun} closed by its handle",
        "push on the {pos}{noun} handle{post} until it shuts",
        "use the {pos}handle{post} to push the {noun} in",
    ],
    "handle_door_pull_open": [
        "pull the {pos}{noun} handle{post} to open it",
        "grab the {pos}{noun} handle{post} and pull it open",
        "pull on the handle of the {pos}{noun}",
        "use the {pos}handle{post} to open the {noun}",
    ],
    "handle_door_push_closed": [
        "push the {pos}{noun} shut by its handle",
        "push on the {pos}handle{post} to close the {noun}",
        "use the handle to push the {pos}{noun} closed",
    ],
    "stove_cw": [
        "turn the {pos}{noun} {cw}",
        "rotate the {pos}{noun} {cw}",
        "turn off the {pos}{ring}",
        "switch off the {pos}{ring} by turning the {noun} {cw}",
        "twist the {pos}{noun} {cw}",
    ],
    "stove_ccw": [
        "turn the {pos}{noun} {ccw}",
        "twist the {pos}{noun} {ccw}",
        "turn on the {pos}{ring}",
        "light the {pos}{ring}",
        "rotate the {pos}{noun} {ccw} to turn it on",
    ],
    "tap_cw": [
        "turn off the {tag}{noun}",
        "close the {tag}{noun}",
        "turn the {pos}{noun} {cw}",
        "shut off the {tag}water",
    ],
    "tap_ccw": [
        "turn on the {tag}{noun}",
        "open the {tag}{noun}",
        "turn the {pos}{noun} {ccw}",
        "run the {tag}water",
    ],
    "dial_cw": ["turn the {pos}{noun} {cw}", "rotate the {pos}{noun} {cw}", "spin the {pos}{noun} {cw}"],
    "dial_ccw": ["turn the {pos}{noun} {ccw}", "rotate the {pos}{noun} {ccw}", "spin the {pos}{noun} {ccw}"],
    "button_push": [
        "{press} the {pos}{noun}",
        "{press} the {pos}{noun} on the {kind}",
        "push the {pos}{noun} in",
        "give the {pos}{noun} a press",
    ],
    "mixer_lift": [
        "lift the {noun}",
        "raise the {noun} to turn on the water",
        "turn on the {tapn} by lifting the {noun}",
        "pull the {noun} up",
        "turn the water on",
    ],
    "mixer_push_down": [
        "push the {noun} down",
        "press the {noun} down to turn off the water",
        "turn off the {tapn}",
        "lower the {noun}",
        "shut off the water",
    ],
    "mixer_turn_left": [
        "turn the {noun} to the left",
        "swing the {noun} left for hot water",
        "move the {noun} to the left",
        "make the water hotter",
    ],
    "mixer_turn_right": [
        "turn the {noun} to the right",
        "swing the {noun} right for cold water",
        "move the {noun} to the right",
        "make the water colder",
    ],
    "spout_swing_left": [
        "swing the {noun} to the left",
        "turn the {noun} to the left",
        "move the {noun} over to the left",
        "push the {noun} left",
    ],
    "spout_swing_right": [
        "swing the {noun} to the right",
        "turn the {noun} to the right",
        "move the {noun} over to the right",
        "push the {noun} right",
    ],
    "sash_slide_left": [
        "slide the {pos}{noun} to the left",
        "slide the {pos}{noun} left",
        "push the {pos}{noun} to the left",
        "{openclose} the {pos}{noun} by sliding it left",
    ],
    "sash_slide_right": [
        "slide the {pos}{noun} to the right",
        "slide the {pos}{noun} right",
        "push the {pos}{noun} to the right",
        "{openclose} the {pos}{noun} by sliding it right",
    ],
    "sash_slide_up": [
        "slide the {noun} up",
        "lift the {noun} up",
        "raise the {noun}",
        "push the {noun} up to open it",
        "open the {noun} by sliding it up",
    ],
    "lift_kettle": [
        "pick up the kettle",
        "lift the kettle by its handle",
        "lift the kettle",
        "grab the kettle handle and lift it",
    ],
    "lift_pot": [
        "lift the pot by the {pos}handle",
        "pick up the pot by its {pos}handle",
        "lift the {pos}pot handle",
        "grab the {pos}handle and lift the pan",
    ],
    "switch_flip_up": [
        "flip the {pos}{noun} up",
        "push the {pos}{noun} up",
        "press the top of the {pos}{noun}",
        "switch the {pos}{noun} up",
    ],
    "switch_flip_down": [
        "flip the {pos}{noun} down",
        "push the {pos}{noun} down",
        "press the bottom of the {pos}{noun}",
        "switch the {pos}{noun} down",
    ],
    "switch_generic": ["flip the {pos}{noun}", "toggle the {pos}{noun}", "flick the {pos}{noun}"],
    "lift_lid": ["lift the lid", "take the lid off by its knob", "lift the {noun}", "pick up the lid"],
}
PREFIX = ["", "", "", "", "please ", "could you ", "can you ", "now ", "go ahead and ", "i need you to ", "would you "]
SUFFIX = ["", "", "", "", " please", " for me", " now", ", thanks", " gently", " all the way"]
ORDINAL = ["first", "second", "third", "fourth", "fifth", "sixth"]


def _pick(rng: np.random.Generator, xs: list[str]) -> str:
    return xs[int(rng.integers(len(xs)))]


def _rank_words(rng: np.random.Generator, k: int, n: int, horizontal: bool) -> tuple[str, str]:
    """(words before the noun, words after it) naming item ``k`` of ``n`` in a row (left→right) or column
    (top→bottom)."""
    side, end = ("left", "right") if horizontal else ("top", "bottom")
    if n == 2:
        if horizontal:
            return _pick(rng, [f"{side} ", f"{side}-hand "] if k == 0 else [f"{end} ", f"{end}-hand "]), ""
        return _pick(rng, ["top ", "upper "] if k == 0 else ["bottom ", "lower "]), ""
    if k == 0:
        words = (
            ["leftmost ", "far left ", "first ", "left "]
            if horizontal
            else ["top ", "topmost ", "uppermost ", "first "]
        )
        return _pick(rng, words), ""
    if k == n - 1:
        words = ["rightmost ", "far right ", "last ", "right "] if horizontal else ["bottom ", "lowest ", "bottommost "]
        return _pick(rng, words), ""
    if n == 3 and rng.random() < 0.6:
        return _pick(rng, ["middle ", "centre ", "center "]), ""
    if rng.random() < 0.5:
        return ORDINAL[k] + " ", f" from the {side}"
    if n - 1 - k < k:
        return ORDINAL[n - 1 - k] + " ", f" from the {end}"
    return ORDINAL[k] + " ", f" from the {side}"


def household_position(rng: np.random.Generator, parts: list[tuple[str, np.ndarray]], i: int) -> tuple[str, str]:
    """Spatial / ordinal words for part ``i`` among the object's parts of its category ((category, position)),
    as (before the noun, after the noun); ('', '') when it is the only one."""
    cat = parts[i][0]
    same = [j for j, (c, _p) in enumerate(parts) if c == cat]
    if len(same) < 2:
        return "", ""
    pos = np.array([parts[j][1] for j in same])
    k = same.index(i)
    levels = np.round(pos[:, 2] / 0.04)
    rows = sorted(set(levels.tolist()), reverse=True)
    same_row = [m for m in range(len(same)) if levels[m] == levels[k]]
    order_x = sorted(same_row, key=lambda m: pos[m, 0])
    if len(rows) == 1 or np.ptp(pos[:, 2]) < 0.03:
        order = sorted(range(len(same)), key=lambda m: pos[m, 0])
        return _rank_words(rng, order.index(k), len(same), True)
    pre, post = _rank_words(rng, rows.index(levels[k]), len(rows), False)
    if len(same_row) > 1:
        h, _ = _rank_words(rng, order_x.index(k), len(same_row), True) if len(same_row) == 2 else ("", "")
        if not h:
            h = ["left ", "middle ", "right "][min(order_x.index(k), 2)] if len(same_row) == 3 else ""
        if post:
            return h, post  # "the left drawer second from the top" reads badly: keep the horizontal word
        return pre + h, post
    return pre, post


def _key(motion: str, category: str, kind: str) -> str:
    if category == "handle":
        return "handle_" + motion
    if category == "knob" and motion.startswith("knob_rotate"):
        return "stove_" + motion.split("_")[-1]
    if category == "tap":
        return "tap_" + motion.split("_")[-1]
    if category in ("dial", "knob") and "rotate" in motion:
        return "dial_" + motion.split("_")[-1]
    if motion == "handle_lift_object":
        return "lift_lid" if category == "lid knob" else ("lift_kettle" if kind == "kettle" else "lift_pot")
    return motion


def household_instruction(
    rng: np.random.Generator,
    motion: str,
    category: str,
    kind: str,
    pos: tuple[str, str],
    tag: str = "",
    variant: str = "",
    opens: bool | None = None,
) -> str:
    """One instruction for a part of a household object (old-world categories fall back to the old templates)."""
    if category == "switch" and kind not in SWITCH_KINDS:
        text = old_instruction_text(rng, motion, category, kind, pos[0], tag, variant)
        return _polite(rng, text[0].lower() + text[1:].rstrip("."))
    key = _key(motion, category, kind)
    if category == "switch" and variant.startswith("toggle") and rng.random() < 0.4:
        key = "switch_generic"  # a toggle shows which way it goes
    tpl = _pick(rng, TEMPLATES[key])
    if category == "door" or (category == "handle" and motion.startswith("door")):
        nouns = DOOR_NOUNS.get(kind, ["door"])
    elif category == "handle":
        nouns = NOUNS["drawer"]
    elif category == "knob":
        nouns = KNOB_NOUNS.get(kind, NOUNS["knob"])
    elif category == "carry handle":
        nouns = ["handle"]
    else:
        nouns = NOUNS.get(category, [category])
    tag_words = f"{tag} " if tag and rng.random() < 0.7 else ""
    pre, post = pos
    if tag_words and "{tag}" not in tpl and rng.random() < 0.6:
        pre = tag_words + pre
    words = {
        "noun": _pick(rng, nouns) + ("" if "{ring}" in tpl or "{post}" in tpl else post),  # the tail goes once
        "post": post,
        "pos": pre,
        "tag": tag_words or pre,
        "cw": _pick(rng, CW),
        "ccw": _pick(rng, CCW),
        "ring": _pick(rng, RING) + post,
        "press": _pick(rng, PRESS).lower(),
        "kind": kind,
        "tapn": _pick(rng, ["tap", "faucet", "water"]),
        "openclose": "open" if opens else "close",
    }
    if "{openclose}" in tpl and opens is None:
        tpl = TEMPLATES[key][0]
    return _polite(rng, tpl.format(**words))


def _polite(rng: np.random.Generator, text: str) -> str:
    """Politeness and filler around a lower-case command; questions end with '?'."""
    pre, suf = _pick(rng, PREFIX), _pick(rng, SUFFIX)
    if pre == "please " and suf == " please":
        suf = ""
    text = " ".join((pre + text + suf).split())
    question = pre.startswith(("could", "can", "would"))
    return text[0].upper() + text[1:] + ("?" if question else ".")


__all__ = ["TEMPLATES", "household_instruction", "household_position"]
