"""The six LIBERO appliances of the scene benchmark: their parts (from the MJCF bodies and joints) and how people
ask for each part to be moved.

A part is what a joint moves (a drawer, a sliding door, a window sash, a knob, a faucet lever), labelled by its
body; a grasp feature (a handle) that the model has as its own geoms in that body is a part of its own. Each
part has the joint value at which it is closed (off) and fully open (on), both inside the joint's range, and
instruction templates for the action that makes sense in a state: open (closed -> open) or close. Motions are
those of :data:`dme.data.scene_set.MOTION_KINDS`, as seen from the front of the object (the world -y side in every
one of these MJCFs: drawers pull out towards -y, handles stick out towards -y).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dme.data.libero.mjcf import PosedGeom
from dme.data.scene_set import MOTION_KINDS

# the split of each object: val may be used for tuning, test may not
SPLITS: dict[str, str] = {
    "short_cabinet": "val",
    "yellow_stove": "val",
    "window": "val",
    "faucet": "test",
    "slide_cabinet": "test",
    "yellow_cabinet": "test",
}


@dataclass(frozen=True)
class Phrases:
    """Instruction templates for one action on one part, each with its motion kind."""

    motion: str
    texts: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.motion not in MOTION_KINDS:
            raise ValueError(f"motion {self.motion!r} is not one of {MOTION_KINDS}")
        if not self.texts:
            raise ValueError("Phrases: no texts")


@dataclass(frozen=True)
class PartSpec:
    name: str
    kind: str  # drawer | door | sash | knob | lever | handle
    body: str
    joint: str  # the joint that moves it (a handle shares its drawer's / door's joint)
    closed: float
    open: float
    to_open: Phrases
    to_close: Phrases
    # a handle: which geoms of ``body`` are it (a substring of the geom's mesh or material name); the other geoms of
    # the body are the part it belongs to
    handle_match: str | None = None

    def owns(self, g: PosedGeom) -> bool:
        if g.body != self.body:
            return False
        return self.handle_match is None or self.handle_match in g.mesh or self.handle_match in g.material


@dataclass(frozen=True)
class ObjectSpec:
    name: str
    parts: tuple[PartSpec, ...]
    glass_materials: tuple[str, ...] = ()  # geoms of these materials lose most returns
    notes: dict[str, str] = field(default_factory=dict)

    @property
    def split(self) -> str:
        return SPLITS[self.name]

    def label_of(self, g: PosedGeom) -> int:
        """1 + the index of the part ``g`` belongs to (handles first, they are the more specific match), 0 if none."""
        for i, p in enumerate(self.parts):
            if p.handle_match is not None and p.owns(g):
                return i + 1
        for i, p in enumerate(self.parts):
            if p.handle_match is None and p.owns(g):
                return i + 1
        return 0


_POS = {
    # name: (adjective, alternative adjective, "at the ..." phrase, ordinal from the top)
    "top": ("top", "upper", "at the top", "first"),
    "middle": ("middle", "centre", "in the middle", "second"),
    "bottom": ("bottom", "lower", "at the bottom", "third"),
}


def _drawer(pos: str, body: str, joint: str, closed: float, open_: float) -> PartSpec:
    a, alt, at, nth = _POS[pos]
    low = "lowest" if pos == "bottom" else ("highest" if pos == "top" else "middle")
    return PartSpec(
        name=f"{pos}_drawer",
        kind="drawer",
        body=body,
        joint=joint,
        closed=closed,
        open=open_,
        to_open=Phrases(
            "pull",
            (
                f"open the {a} drawer",
                f"pull out the {alt} drawer",
                f"could you open the drawer {at}",
                f"slide the {a} drawer out",
                f"pull the {nth} drawer from the top towards you",
                f"I need the {low} drawer open",
            ),
        ),
        to_close=Phrases(
            "push",
            (
                f"close the {a} drawer",
                f"push the {alt} drawer shut",
                f"shut the drawer {at}",
                f"push the {nth} drawer from the top back in",
                f"could you close the {low} drawer",
            ),
        ),
    )


def _handle(pos: str, body: str, joint: str, closed: float, open_: float, match: str) -> PartSpec:
    a, alt, _at, _nth = _POS[pos]
    return PartSpec(
        name=f"{pos}_drawer_handle",
        kind="handle",
        body=body,
        joint=joint,
        closed=closed,
        open=open_,
        handle_match=match,
        to_open=Phrases(
            "pull",
            (
                f"pull the {a} drawer open by its handle",
                f"grab the handle of the {alt} drawer and pull",
                f"pull on the {a} handle",
                f"take the {alt} handle and pull the drawer out",
            ),
        ),
        to_close=Phrases(
            "push",
            (
                f"push the {a} drawer closed by its handle",
                f"push on the {alt} handle until the drawer shuts",
                f"use the {a} handle to push the drawer in",
            ),
        ),
    )


def _short_cabinet() -> ObjectSpec:
    # three drawers, slide joints in the rotated base frame; +0.16 pulls a drawer 16 cm out (towards -y)
    bodies = {"top": ("drawer_top", "top_region"), "middle": ("drawer_middle", "middle_level")}
    bodies["bottom"] = ("drawer_bottom", "bottom_region")
    return ObjectSpec("short_cabinet", tuple(_drawer(p, b, j, 0.0, 0.16) for p, (b, j) in bodies.items()))


def _yellow_cabinet() -> ObjectSpec:
    # three drawers on slide joints along y, -0.16 = open; each drawer has its handle as its own mesh geom
    parts: list[PartSpec] = []
    for pos in ("top", "middle", "bottom"):
        body, joint = f"cabinet_{pos}", f"{pos}_level"
        parts.append(_drawer(pos, body, joint, 0.0, -0.16))
        parts.append(_handle(pos, body, joint, 0.0, -0.16, "handle"))
    return ObjectSpec("yellow_cabinet", tuple(parts))


def _slide_cabinet() -> ObjectSpec:
    # one sliding door on the left half; at 0.22 it covers the right half (the left compartment is open); the joint
    # range goes on to 0.44, where the door slides past the cabinet's side
    door_open = Phrases(
        "slide",
        (
            "slide the cabinet door open",
            "slide the door to the right",
            "open the sliding door",
            "push the sliding panel aside so the cabinet is open",
            "could you slide the door over to open the cupboard",
        ),
    )
    door_close = Phrases(
        "slide",
        (
            "slide the cabinet door closed",
            "slide the door back to the left",
            "close the sliding door",
            "move the sliding panel back over the opening",
        ),
    )
    handle_open = Phrases(
        "slide",
        (
            "grab the door's handle and slide it to the right",
            "pull the bar handle sideways to open the door",
            "use the handle to slide the door open",
        ),
    )
    handle_close = Phrases(
        "slide",
        (
            "slide the door shut by its handle",
            "use the handle to slide the door back to the left",
        ),
    )
    return ObjectSpec(
        "slide_cabinet",
        (
            PartSpec("sliding_door", "door", "slidelink", "slidedoor_joint", 0.0, 0.22, door_open, door_close),
            PartSpec(
                "door_handle",
                "handle",
                "slidelink",
                "slidedoor_joint",
                0.0,
                0.22,
                handle_open,
                handle_close,
                handle_match="M_slide_metal",
            ),
        ),
    )


def _window() -> ObjectSpec:
    # the left sash slides along +x over the fixed right pane; at 0.1 it lies over that pane (the window is fully
    # open), the joint range goes on to 0.2, past the frame
    sash_open = Phrases(
        "slide",
        (
            "slide the window open",
            "open the window",
            "push the left pane of the window to the right",
            "slide the sliding sash across to open it",
            "could you open the window a bit by sliding it",
        ),
    )
    sash_close = Phrases(
        "slide",
        (
            "slide the window closed",
            "close the window",
            "slide the pane back to the left",
            "shut the sliding window",
        ),
    )
    handle_open = Phrases(
        "slide",
        (
            "grab the window handle and slide it to the right",
            "pull the handle on the window sideways to open it",
            "use the little handle to slide the window open",
        ),
    )
    handle_close = Phrases(
        "slide",
        (
            "slide the window shut using its handle",
            "move the window handle back to the left",
        ),
    )
    return ObjectSpec(
        "window",
        (
            PartSpec("sash", "sash", "windowb_a", "window_slide", 0.0, 0.1, sash_open, sash_close),
            PartSpec(
                "sash_handle",
                "handle",
                "windowb_a",
                "window_slide",
                0.0,
                0.1,
                handle_open,
                handle_close,
                handle_match="window_white",
            ),
        ),
        glass_materials=("window_glass",),
    )


def _faucet() -> ObjectSpec:
    # a lever on a hinge about the vertical axis; at 0 it points to the front, positive values swing its end to the
    # right (seen from the front), counter-clockwise seen from above; we call that direction "on" (our choice)
    on = Phrases(
        "turn_ccw",
        (
            "turn on the faucet",
            "swing the faucet handle to the right",
            "turn the tap on",
            "rotate the faucet lever to open the water",
            "could you push the tap handle over to the right",
        ),
    )
    off = Phrases(
        "turn_cw",
        (
            "turn off the faucet",
            "swing the faucet handle back to the front",
            "turn the tap off",
            "rotate the lever back to close the water",
        ),
    )
    grip_on = Phrases(
        "turn_ccw",
        (
            "grab the red end of the faucet handle and swing it right",
            "hold the tip of the tap lever and turn the water on",
            "push the red grip over to the right",
        ),
    )
    grip_off = Phrases(
        "turn_cw",
        (
            "take the red grip and swing the handle back to the front",
            "hold the end of the lever and turn the water off",
        ),
    )
    return ObjectSpec(
        "faucet",
        (
            PartSpec("handle", "lever", "faucet_link2", "knob_Joint_1", 0.0, 1.2, on, off),
            # the red capsule at the lever's end is its own geom: the grip
            PartSpec(
                "handle_grip",
                "handle",
                "faucet_link2",
                "knob_Joint_1",
                0.0,
                1.2,
                grip_on,
                grip_off,
                handle_match="faucet_red",
            ),
        ),
    )


def _yellow_stove() -> ObjectSpec:
    # one knob beside a burner plate, hinge about the vertical axis; positive = counter-clockwise seen from above
    on = Phrases(
        "turn_ccw",
        (
            "turn the stove knob on",
            "turn on the burner",
            "rotate the knob next to the burner to switch it on",
            "twist the dial to light the stove",
            "could you switch the hob on with the knob",
        ),
    )
    off = Phrases(
        "turn_cw",
        (
            "turn the stove knob off",
            "switch off the burner",
            "rotate the knob back to off",
            "twist the dial to turn the stove off",
        ),
    )
    return ObjectSpec("yellow_stove", (PartSpec("knob", "knob", "button", "button", 0.0, 2.1, on, off),))


OBJECTS: dict[str, ObjectSpec] = {
    s.name: s for s in (_short_cabinet(), _yellow_stove(), _window(), _faucet(), _slide_cabinet(), _yellow_cabinet())
}
