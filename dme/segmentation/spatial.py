"""Location words of an instruction and the ranking multiplier they give ("the left knob", "the second drawer
from the top", "the lowest handle", "the top right button").

Two kinds of terms are read from the tokens:

* a direction word — left / right / top / bottom / middle and their variants and superlatives (leftmost, upper,
  highest, lowest, centre, ...) — says which end of an axis: the user's right (horizontal part of view × up), the
  scene's up, or for "middle" the axis along which the competitors spread most;
* an ordinal — first … fifth, 1st … 5th, last — counts alike parts from one end: "from the top / bottom / left /
  right" names the end (that direction word is used by the ordinal only); without it the count runs from the top
  along up, or from the left along the user's right, whichever the competitors spread more along.

:func:`spatial_preference` turns them into a multiplier in [1 − λ, 1] per candidate (see its docstring).

    from dme.segmentation.spatial import location_terms
    location_terms(tokenize("open the second drawer from the top"))   # [LocationTerm('up', 1.0, 2)]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from dme.segmentation.frames import UP

SPATIAL_WORDS: dict[str, tuple[str, float]] = {
    "left": ("right", -1.0),
    "leftmost": ("right", -1.0),
    "right": ("right", 1.0),
    "rightmost": ("right", 1.0),
    "top": ("up", 1.0),
    "upper": ("up", 1.0),
    "topmost": ("up", 1.0),
    "uppermost": ("up", 1.0),
    "highest": ("up", 1.0),
    "bottom": ("up", -1.0),
    "lower": ("up", -1.0),
    "bottommost": ("up", -1.0),
    "lowest": ("up", -1.0),
    "lowermost": ("up", -1.0),
    "middle": ("middle", 0.0),
    "center": ("middle", 0.0),
    "centre": ("middle", 0.0),
    "central": ("middle", 0.0),
}
ORDINALS: dict[str, int] = {
    "first": 1,
    "1st": 1,
    "second": 2,
    "2nd": 2,
    "third": 3,
    "3rd": 3,
    "fourth": 4,
    "4th": 4,
    "fifth": 5,
    "5th": 5,
    "last": -1,
}
_FROM_WINDOW = 5  # "the second drawer from the top": the direction word within this many tokens after "from"
# a direction word that says where the part MOVES, not where it is: "slide it to the right", "turn the knob left",
# "swing it right", "move it from left to right" (see :func:`motion_directions`)
_TOWARDS = frozenset({"to", "towards", "toward", "into"})
_SKIP = frozenset({"the", "your", "its", "far", "very", "all", "way", "back"})  # between "to" and the word
_PRONOUNS = frozenset({"it", "them", "this", "that", "one"})
_NOT_A_NOUN = frozenset(
    {"the", "a", "an", "your", "my", "its", "this", "that", "on", "at", "in", "of", "from", "near", "by", "and", "or",
     "far", "very", "most", "hand"}
)  # fmt: skip  # besides the spatial words and ordinals themselves
_CLAUSE_END = frozenset(
    {"all", "and", "until", "please", "thanks", "then", "so", "fully", "completely", "slightly", "again", "twice",
     "once", "as", "a", "by", "to", "till", "gently", "slowly", "now"}
)  # fmt: skip


@dataclass(frozen=True)
class LocationTerm:
    """One location term: ``axis`` is ``right``, ``up``, ``middle`` or ``auto`` (an ordinal without its end);
    ``sign`` +1 names the right / top end, −1 the left / bottom end; ``rank`` counts from that end (1 = the end
    itself, −1 = the far end), None for a plain direction word."""

    axis: str
    sign: float
    rank: int | None = None


class SpatialSettings(Protocol):
    spatial_weight: float  # λ
    spatial_ratio: float  # candidates with ψ ≥ ratio · max ψ compete on position


def motion_directions(tokens: Sequence[str]) -> list[bool]:
    """Per token: True where a direction word says which way the part moves rather than which part it is.

    A direction word is a motion direction after "to" / "towards" / "into" ("to the right", "all the way to the
    left"; not "to the left of the sink", which places it), right after an object pronoun ("swing it right"), or
    right after the verb's object at the end of a clause ("turn the knob left please"; a word before a noun, "the
    cabinet left door", stays a location). Once a motion direction is found, "from the left" in the same
    instruction is the motion's start ("move it from left to right"). Words before the part's noun ("the top
    handle") and after "on" / "at" / "in" ("the knob on the left") are locations.
    """
    toks = list(tokens)
    out = [False] * len(toks)
    for i, t in enumerate(toks):
        if t not in SPATIAL_WORDS:
            continue
        nxt = toks[i + 1] if i + 1 < len(toks) else None
        j = i - 1
        while j >= 0 and toks[j] in _SKIP:
            j -= 1
        prev = toks[i - 1] if i > 0 else None
        if (j >= 0 and toks[j] in _TOWARDS and nxt != "of") or prev in _PRONOUNS:
            out[i] = True
        elif prev is not None and prev not in _NOT_A_NOUN and prev not in SPATIAL_WORDS and prev not in ORDINALS:
            out[i] = nxt is None or nxt in _CLAUSE_END
    if any(out):
        for i, t in enumerate(toks):
            if (
                t in SPATIAL_WORDS
                and i >= 1
                and (toks[i - 1] == "from" or (i >= 2 and toks[i - 2 : i] == ["from", "the"]))
            ):
                out[i] = out[i] or not any(o in ORDINALS for o in toks[max(0, i - 2 - _FROM_WINDOW) : i])
    return out


def location_terms(tokens: Sequence[str]) -> list[LocationTerm]:
    """The location terms of ``tokens``; contradicting direction words on one axis cancel; direction words that say
    where the part moves (:func:`motion_directions`) are not location terms."""
    toks = list(tokens)
    used = motion_directions(toks)
    terms: list[LocationTerm] = []
    for i, t in enumerate(toks):
        if t not in ORDINALS:
            continue
        rank = ORDINALS[t]
        axis, sign = "auto", 1.0
        for j in range(i + 1, min(len(toks), i + 1 + _FROM_WINDOW)):
            if toks[j] == "from":
                for k in range(j + 1, min(len(toks), j + 4)):
                    if toks[k] in SPATIAL_WORDS and SPATIAL_WORDS[toks[k]][0] != "middle":
                        axis, sign = SPATIAL_WORDS[toks[k]]
                        used[k] = True
                        break
                break
        used[i] = True
        terms.append(LocationTerm(axis, sign, rank))
    found: dict[str, set[float]] = {}
    for i, t in enumerate(toks):
        if not used[i] and t in SPATIAL_WORDS:
            axis, sign = SPATIAL_WORDS[t]
            found.setdefault(axis, set()).add(sign)
    terms += [LocationTerm(a, next(iter(v))) for a, v in found.items() if len(v) == 1]
    return terms


def spatial_words(tokens: Sequence[str]) -> list[tuple[str, float]]:
    """The plain direction words of an instruction as (axis, sign) (see :func:`location_terms`)."""
    return [(t.axis, t.sign) for t in location_terms(tokens) if t.rank is None]


def _levels(x: np.ndarray, gap: float) -> np.ndarray:
    """Level index of each value: in sorted order, a value more than ``gap`` beyond the first value of the current
    level starts the next one (a level spans at most ``gap``: evenly spread positions, such as the strips of a
    face cut several ways, do not chain into one level)."""
    order = np.argsort(x, kind="stable")
    out = np.empty(len(x), np.int64)
    level, start = 0, None
    for i in order:
        if start is None:
            start = x[i]
        elif x[i] - start > gap:
            level, start = level + 1, x[i]
        out[i] = level
    return out


def spatial_preference(
    centroids: np.ndarray,
    scores: np.ndarray,
    tokens: Sequence[str],
    sensor_origin: np.ndarray,
    view_target: np.ndarray,
    config: SpatialSettings,
    up: np.ndarray = UP,
    min_spread_m: float = 0.02,
    level_gap_m: float = 0.03,
) -> np.ndarray:
    """(C,) multiplier in [1 − λ, 1] from the instruction's location terms.

    The competitors are the candidates with ψ ≥ ``spatial_ratio`` · max ψ. For each term their centroids are placed
    on the term's axis and scaled to u ∈ [0, 1] over the competitors. A direction word prefers u ("right", "top"),
    1 − u ("left", "bottom") or 1 − 2|u − ½| ("middle"). An ordinal groups the competitors into levels along the
    axis (positions more than ``level_gap_m`` apart; overlapping candidates of one part share a level), counts the
    levels from the named end and prefers the counted level (1) over the others (0); a rank beyond the number of
    levels gives no preference. Preferences are averaged over the terms and the multiplier is
    1 − λ + λ · preference. Without terms, with fewer than two competitors or when they lie within
    ``min_spread_m`` of each other on an axis, the multiplier is 1 (for that term). Our addition: the paper
    separates identical parts by a pointed point only.
    """
    n = len(scores)
    lam = float(config.spatial_weight)
    terms = location_terms(tokens) if lam > 0 else []
    if not terms or n < 2:
        return np.ones(n)
    best = float(np.max(scores))
    comp = np.flatnonzero(scores >= config.spatial_ratio * best) if best > 0 else np.arange(n)
    if comp.size < 2:
        return np.ones(n)
    c = np.asarray(centroids, np.float64)
    upv = np.asarray(up, np.float64) / np.linalg.norm(up)
    fwd = np.asarray(view_target, np.float64) - np.asarray(sensor_origin, np.float64)
    right = np.cross(fwd, upv)
    right = right - (right @ upv) * upv
    right = right / max(float(np.linalg.norm(right)), 1e-12)
    spreads = {"right": float(np.ptp(c[comp] @ right)), "up": float(np.ptp(c[comp] @ upv))}
    pref, used = np.zeros(n), 0
    for term in terms:
        axis, sign = term.axis, term.sign
        if axis in ("middle", "auto"):
            axis = max(spreads, key=lambda k: spreads[k])
            if term.axis == "auto":
                sign = 1.0 if axis == "up" else -1.0  # count from the top, or from the left
        a = right if axis == "right" else upv
        x = c @ a
        lo, hi = float(x[comp].min()), float(x[comp].max())
        if hi - lo < min_spread_m:
            continue
        if term.rank is None:
            u = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
            pref += (1.0 - 2.0 * np.abs(u - 0.5)) if term.axis == "middle" else (u if sign > 0 else 1.0 - u)
        else:
            from_end = -sign * x  # smaller = nearer the named end
            lv = _levels(from_end[comp], level_gap_m)
            n_levels = int(lv.max()) + 1
            want = n_levels - 1 if term.rank < 0 else term.rank - 1
            if want >= n_levels:
                continue
            level = np.full(n, -1)
            level[comp] = lv
            # non-competitors take the level of the nearest competitor position
            others = np.setdiff1d(np.arange(n), comp)
            if others.size:
                nearest = np.abs(from_end[others, None] - from_end[None, comp]).argmin(axis=1)
                level[others] = lv[nearest]
            pref += (level == want).astype(np.float64)
        used += 1
    if not used:
        return np.ones(n)
    return 1.0 - lam + lam * pref / used
