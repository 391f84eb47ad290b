"""Instruction templates: paraphrases, synonyms, positional words, appliance words and filler.

The same words deliberately cover different motions (``"Push down the lever"`` for an arc lever, a top lever
and a toaster slider; ``"Turn the knob clockwise"`` for horizontal-bar, vertical-bar and round knobs on the
front, the top or a side), and one shape takes different words (clockwise / counter-clockwise, up / down).
Where the shape decides the motion (a knob bar left at 45° turns back upright, a raised lever goes down and a
lowered one comes up, a toggle flips to its other side, a vertical door handle swings the door sideways and a
horizontal one drops it, a spout is held under), the words often leave the direction out (``GENERIC``: "Turn
the knob", "Move the lever", "Flip the switch", "Pull the handle to open the door"); where the shape does not
tell (round and upright / level bar knobs, dials, levers resting in the middle, rocker switches, lid handles
lifted or pressed, push bars pushed or pulled, round push knobs, buttons pressed or slid up / down, spouts held
under, pulled out or swung aside), only the words do.

    python -c "from dme.data.synthetic.language import TEMPLATES; print(len(TEMPLATES))"
"""

from __future__ import annotations

import numpy as np

NOUNS = {
    "knob": ["knob", "knob", "knob", "handle"],
    "dial": ["dial", "dial", "knob", "timer dial"],
    "button": ["button", "button", "button", "switch"],
    "lever": ["lever", "lever", "handle", "lever"],
    "slider": ["lever", "lever", "handle"],
    "handle": ["handle", "handle", "handle", "door handle"],
    "bar": ["bar", "bar", "push bar", "paddle", "lever", "button"],
    "nozzle": ["nozzle", "nozzle", "spout", "tap"],
    "switch": ["switch", "switch", "toggle", "switch"],
}
CW = ["clockwise", "clockwise", "to the right", "clockwise"]
CCW = ["counterclockwise", "counter-clockwise", "anticlockwise", "to the left", "counterclockwise"]
VESSEL = ["cup", "cup", "mug", "glass", "cup", "bowl"]

TEMPLATES: dict[str, list[str]] = {
    "knob_rotate_cw": [
        "{Turn} the {pos}{noun} {cw}{purpose}.",
        "{Turn} the {pos}{noun} {cw}.",
        "{Turn} {appl}{pos}{noun} {cw}{purpose}.",
    ],
    "knob_rotate_ccw": [
        "{Turn} the {pos}{noun} {ccw}{purpose}.",
        "{Turn} the {pos}{noun} {ccw}.",
        "{Turn} {appl}{pos}{noun} {ccw}{purpose}.",
    ],
    "dial_rotate_cw": ["{Turn} the {pos}{noun} {cw}{purpose}.", "Set the timer by turning the {pos}{noun} {cw}."],
    "dial_rotate_ccw": ["{Turn} the {pos}{noun} {ccw}{purpose}.", "{Turn} the {pos}{noun} {ccw} to reset it."],
    "button_push": [
        "{Press} the {pos}{noun}{purpose}.",
        "{Press} {appl}{pos}{noun}{purpose}.",
        "Press down on the {pos}{noun}{purpose}.",
        "Push in the {pos}{noun}{purpose}.",
    ],
    "button_slide_up": [
        "Slide the {pos}{noun} up{purpose}.",
        "Slide the {pos}{noun} up.",
        "Slide {appl}{pos}{noun} up{purpose}.",
    ],
    "button_slide_down": [
        "Slide the {pos}{noun} down{purpose}.",
        "Slide the {pos}{noun} down.",
        "Slide {appl}{pos}{noun} down{purpose}.",
    ],
    "lever_push_down": [
        "{PushDown} the {pos}{noun}{purpose}.",
        "{PushDown} on the {pos}{noun}{purpose}.",
        "Push the {pos}{noun} down{purpose}.",
    ],
    "lever_slide_down": [
        "{PushDown} the {pos}{noun}{purpose}.",
        "{PushDown} on the {pos}{noun}{purpose}.",
        "Push the {pos}{noun} down{purpose}.",
    ],
    "lever_pull_up": [
        "{PullUp} the {pos}{noun}{purpose}.",
        "Pull the {pos}{noun} up{purpose}.",
        "{PullUp} on the {pos}{noun}{purpose}.",
    ],
    "lever_lift_up": [
        "{PullUp} the {pos}{noun}{purpose}.",
        "Lift the {pos}{noun} up{purpose}.",
        "Raise the {pos}{noun}{purpose}.",
    ],
    "lever_push_left": [
        "Push the {pos}{noun} to the left{purpose}.",
        "Move the {pos}{noun} left{purpose}.",
        "Turn the {pos}{noun} to the left{purpose}.",
    ],
    "lever_push_right": [
        "Push the {pos}{noun} to the right{purpose}.",
        "Move the {pos}{noun} right{purpose}.",
        "Turn the {pos}{noun} to the right{purpose}.",
    ],
    "handle_pull_open": [
        "{Pull} the {pos}{noun} to open the door.",
        "Open the door by pulling the {pos}{noun}.",
        "{Pull} the {pos}{noun} towards you{purpose}.",
    ],
    "handle_pull_down": [
        "Pull the {pos}{noun} down and then towards you to open the door.",
        "Pull down the {pos}{noun} to open the door.",
        "Open the door by pulling the {pos}{noun}.",
    ],
    "handle_lift": [
        "{PullUp} the {pos}{noun} to open the lid.",
        "Open the lid by lifting the {pos}{noun}.",
        "{PullUp} the {pos}{noun}{purpose}.",
        "Pull the {pos}{noun} to open the lid.",
    ],
    "handle_press_down": [
        "{PushDown} on the {pos}{noun}{purpose}.",
        "{Press} down the {pos}{noun}{purpose}.",
        "Push the {pos}{noun} down{purpose}.",
    ],
    "bar_push": [
        "Push on the {pos}{noun} until the {vessel} is full.",
        "{Press} the {pos}{noun}{purpose}.",
        "Push the {pos}{noun}{purpose}.",
    ],
    "bar_pull": [
        "Pull the {pos}{noun} towards you{purpose}.",
        "{Pull} the {pos}{noun}{purpose}.",
        "Pull on the {pos}{noun}{purpose}.",
    ],
    "nozzle_hold_below": [
        "Hold the {vessel} {below} the {pos}{noun}.",
        "Hold an empty {vessel} {below} the {pos}{noun}.",
        "Place the {vessel} {below} the {pos}{noun}{purpose}.",
    ],
    "nozzle_hold_front": [
        "Hold the {vessel} in front of the {pos}{noun}.",
        "Hold your hand under the {pos}{noun}.",
        "Hold the {vessel} {below} the {pos}{noun}.",
    ],
    "nozzle_pull_down": [
        "Pull the {pos}{noun} down{purpose}.",
        "Pull out the {pos}{noun}{purpose}.",
        "Grab the {pos}{noun} and pull it down.",
    ],
    "nozzle_swing_aside": [
        "Swing the {pos}{noun} out to the side{purpose}.",
        "Swing the {pos}{noun} aside{purpose}.",
        "Swivel the {pos}{noun} out of the way{purpose}.",
    ],
    "switch_flip_up": [
        "Flip the {pos}{noun} up{purpose}.",
        "Flip the {pos}{noun} upward to turn it on.",
        "Push the {pos}{noun} up{purpose}.",
        "Toggle the {pos}{noun} up.",
    ],
    "switch_flip_down": [
        "Flip the {pos}{noun} down{purpose}.",
        "Flip the {pos}{noun} downward into the off position.",
        "Push the {pos}{noun} down{purpose}.",
        "Toggle the {pos}{noun} down.",
    ],
}
# Words that leave the direction to the part's shape: said for motions the shape decides (a 45° knob bar turns
# back to upright, a raised lever goes down and a lowered one comes up, a toggle flips to its other side, a
# vertical door handle swings the door sideways and a horizontal one drops it down, a spout is held under).
GENERIC_FAMILY = {
    "knob_rotate_cw": "turn",
    "knob_rotate_ccw": "turn",
    "lever_push_down": "lever",
    "lever_pull_up": "lever",
    "lever_lift_up": "lever",
    "lever_slide_down": "lever",
    "switch_flip_up": "switch",
    "switch_flip_down": "switch",
    "handle_pull_open": "door",
    "handle_pull_down": "door",
    "nozzle_hold_below": "hold",
    "nozzle_hold_front": "hold",
    "button_push": "press",
    "bar_push": "press",
}
GENERIC: dict[str, list[str]] = {
    "turn": [
        "{Turn} the {pos}{noun}{purpose}.",
        "{Turn} the {pos}{noun} back{purpose}.",
    ],
    "lever": [
        "Move the {pos}{noun}{purpose}.",
        "Use the {pos}{noun}{purpose}.",
    ],
    "switch": [
        "Flip the {pos}{noun}{purpose}.",
        "Toggle the {pos}{noun}{purpose}.",
    ],
    "door": [
        "{Pull} the {pos}{noun} to open the door.",
        "Open the door by pulling the {pos}{noun}.",
    ],
    "hold": [
        "Hold the {vessel} {below} the {pos}{noun}{purpose}.",
        "Hold an empty {vessel} {below} the {pos}{noun}.",
        "Place the {vessel} {below} the {pos}{noun}{purpose}.",
        "Put the {vessel} under the {pos}{noun}.",
    ],
    "press": [
        "{Press} the {pos}{noun}{purpose}.",
        "{Press} {appl}{pos}{noun}{purpose}.",
        "Push the {pos}{noun}{purpose}.",
    ],
}
GENERIC_RATE = 0.8
PURPOSE_RATE = 0.3  # share of instructions saying what for ("to brew espresso"): filler the words must see past

VERBS = {
    "Turn": ["Turn", "Rotate", "Twist", "Turn", "Rotate"],
    "Press": ["Press", "Push", "Press", "Push"],
    "PushDown": ["Push down", "Press down", "Push down", "Pull down"],
    "PullUp": ["Pull up", "Lift up", "Lift", "Raise", "Pull up"],
    "Pull": ["Pull", "Pull open", "Pull"],
}
PURPOSE = {
    "toaster": ["to start toasting", "to toast the bread", "to set the browning level", "to cancel"],
    "espresso machine": ["to brew espresso", "to steam the milk", "to start the machine", "to select the size"],
    "soda fountain": ["to dispense {tag}", "to fill the cup", "to get {tag}"],
    "coffee maker": ["to brew coffee", "to dispense coffee", "to open the lid", "to turn it on"],
    "microwave": ["to start the microwave", "to set the time", "to open the door", "to add 30 seconds"],
    "water dispenser": ["to dispense {tag}", "to fill the cup", "to get {tag}"],
    "blender": ["to start blending", "to select the speed", "to pulse", "to turn it on"],
    "kettle": ["to boil water", "to turn it on", "to open the lid"],
    "rice cooker": ["to start cooking", "to open the lid", "to keep warm"],
    "lamp": ["to turn the lamp on", "to turn the lamp on or off", "to dim the light"],
    "faucet": ["to start {tag} water", "to mix {tag} water", "to turn on the water", "to adjust the temperature"],
    "soap dispenser": ["to dispense the soap", "to get soap"],
    "paper towel dispenser": ["to get a paper towel", "to dispense a towel"],
    "light switch": ["to turn the light on", "to turn off the lights", "to dim the lights"],
    "oven": ["to set the temperature", "to turn on the burner", "to open the oven", "to start the timer"],
    "cereal dispenser": ["to dispense {tag}", "to fill the bowl", "to get cereal"],
    "door": ["to open the door", "to unlock the door"],
}
APPLIANCE = "the {kind}'s "
EXTRA = ["gently ", "firmly ", "slowly ", "carefully "]
SUFFIX = [" until it clicks", " all the way", " until the cup is full", " for a few seconds"]


def position_words(parts: list[tuple[str, str, np.ndarray]], i: int) -> str:
    """'left ' / 'right ' / 'top ' / 'middle ' ... when part ``i`` has same-category siblings, else ''.

    ``parts``: (category, mount, world position) of every part of the object.
    """
    cat = parts[i][0]
    same = [j for j, (c, _m, _p) in enumerate(parts) if c == cat]
    if len(same) < 2:
        return ""
    xs = np.array([parts[j][2][0] for j in same])
    zs = np.array([parts[j][2][2] for j in same])
    k = same.index(i)
    if np.ptp(xs) >= np.ptp(zs):
        order = np.argsort(xs)
        names = ["left", "right"] if len(same) == 2 else ["left", "middle", "right"] + ["far right"] * 2
    else:
        order = np.argsort(-zs)
        names = ["top", "bottom"] if len(same) == 2 else ["top", "middle", "bottom"] + ["lowest"] * 2
    return names[int(np.nonzero(order == k)[0][0])] + " "


def instruction_text(
    rng: np.random.Generator, motion: str, category: str, kind: str, pos: str, tag: str, variant: str = ""
) -> str:
    """One instruction for a part. Rocker switches are often worded like buttons ("Press the switch to turn it
    on"), so "press" + "switch"/"button" can mean a plain press or pressing one half of a rocker."""
    key = motion
    if variant.startswith("rocker") and rng.random() < 0.5:
        key = "button_push"
    family = GENERIC_FAMILY.get(key)
    if variant in ("bar_h", "bar_v", "round", "out_mid") or variant.startswith("rocker"):  # the shape does not tell
        family = None
    table = GENERIC[family] if family and rng.random() < GENERIC_RATE else TEMPLATES[key]
    tpl = table[int(rng.integers(len(table)))]
    pick = lambda xs: xs[int(rng.integers(len(xs)))]  # noqa: E731
    if tag and rng.random() < 0.5 and category in ("nozzle", "lever", "button", "knob"):
        pos = pos + tag + " "
    purposes = PURPOSE.get(kind, ["to use it"])
    purpose = ""
    if rng.random() < PURPOSE_RATE:
        purpose = " " + pick(purposes).replace("{tag}", tag or "water")
    elif rng.random() < 0.15:
        purpose = pick(SUFFIX)
    words = {
        "noun": pick(NOUNS[category]),
        "pos": pos,
        "cw": pick(CW),
        "ccw": pick(CCW),
        "vessel": pick(VESSEL),
        "below": pick(["below", "under", "underneath", "below"]),
        "purpose": purpose,
        "appl": APPLIANCE.format(kind=kind),
        **{k: pick(v) for k, v in VERBS.items()},
    }
    text = tpl.format(**words)
    if rng.random() < 0.08:
        text = pick(EXTRA).capitalize() + text[0].lower() + text[1:]
    if rng.random() < 0.05:
        text = text.lower()
    return text
