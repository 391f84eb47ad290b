"""Deterministic, seeded rewordings of an instruction by kind: the paraphrase robustness test set (issue 15).

    from dme.data.paraphrase import KINDS, reword
    reword("Open the top drawer.", "synonym")                  # 'pull open the top draw'
    reword("open the top drawer", "politeness", seed=3)       # 'please open the top drawer'
    reword("open the top drawer", "unseen_word", vocabulary=vocab.words)   # 'open the top tray' (not in vocab)

Kinds (:data:`KINDS`):

* ``synonym`` — every word with an entry in :data:`SYNONYMS` is replaced by one of its synonyms (faucet/tap,
  drawer/draw, knob/dial, push/press, pull/yank, turn/rotate/twist, cabinet/cupboard, window/sash, ...); the
  imperative verb (the first word after any request preamble such as "could you", or a word after "to" / "and")
  may become a two-word verb ("open" → "pull open"); "turn on" / "switch off" keep their verb;
* ``word_order`` — the same words in another order: a trailing phrase ("to open it", "until it clicks", "to the
  right") moved to the front, a particle moved across the object ("pull out the drawer" ↔ "pull the drawer out"),
  or the object phrase fronted ("the top drawer open"); the bag of words is unchanged;
* ``politeness`` — "could you please …", "… for me", "I need you to …", ...;
* ``filler`` — "um", "just", "go ahead and", ... inserted;
* ``misspelling`` — one or two character edits (keyboard-neighbour substitution, deletion, doubled letter, swap of
  two adjacent letters) in content words of four letters or more: at most 2 edits in all;
* ``unseen_word`` — one content word replaced by a synonym that is *not* in ``vocabulary`` (the training
  vocabulary of the artifact or fold), from :data:`UNSEEN`.

Spatial, ordinal and direction words (:data:`PROTECTED`: "left", "top", "second", "clockwise", "off", ...) are
never replaced or misspelt, and no rewording adds one — except that ``synonym`` may reword the verbs "open" and
"shut" ("pull open", "close"). Every kind works on the tokens of
:func:`dme.language.tokenize` (lower case, no punctuation) and returns them joined by spaces — the string the
sentence encoder and the bag of words see anyway. A rewording is a function of (text, kind, seed, vocabulary)
only: the same in every process. When a kind finds nothing to change (no word with a synonym), the text comes
back as its tokens joined; :func:`reword_all` reports how many changed. Tests: ``pytest tests/data/test_paraphrase.py``.
"""

from __future__ import annotations

import random
import zlib
from collections.abc import Collection, Sequence

from dme.language import tokenize


def _words(text: str) -> frozenset[str]:
    return frozenset(text.split())


KINDS = ("synonym", "word_order", "politeness", "filler", "misspelling", "unseen_word")

SPATIAL_WORDS = _words(
    "left right top bottom middle centre center central upper lower highest lowest uppermost lowermost first second "
    "third fourth last front rear above below under underneath beneath beside next side sideways across between "
    "near far inner outer"
)
DIRECTION_WORDS = _words(
    "up down in out on off back aside upward upwards downward downwards towards toward away forward forwards "
    "clockwise counterclockwise anticlockwise counter open shut closed"
)
# words no rewording replaces, misspells or adds
PROTECTED = SPATIAL_WORDS | DIRECTION_WORDS
STOP_WORDS = _words(
    "the a an to it its by of for and until with into from at is you your me my i this that all way few could would "
    "can please kindly need"
)
# a leading request ("could you ...", "I need you to ...") before the imperative verb
_PREAMBLES = (
    ("could", "you", "please"), ("would", "you", "kindly"), ("i", "need", "you", "to"), ("could", "you"),
    ("would", "you"), ("can", "you"), ("please",), ("i", "need"),
)  # fmt: skip

# meaning-preserving synonyms a person might use; a value may be two words
SYNONYMS: dict[str, tuple[str, ...]] = {
    "faucet": ("tap",),
    "tap": ("faucet",),
    "drawer": ("draw",),
    "knob": ("dial",),
    "dial": ("knob",),
    "push": ("press",),
    "press": ("push",),
    "pull": ("yank", "tug"),
    "turn": ("rotate", "twist"),
    "rotate": ("twist", "turn"),
    "twist": ("turn", "rotate"),
    "cabinet": ("cupboard",),
    "cupboard": ("cabinet",),
    "window": ("sash",),
    "sash": ("window",),
    "pane": ("sash",),
    "close": ("shut",),
    "shut": ("close",),
    "lift": ("raise",),
    "raise": ("lift",),
    "flip": ("toggle",),
    "toggle": ("flip",),
    "grab": ("grasp",),
    "put": ("place",),
    "place": ("put",),
    "use": ("operate",),
    "stove": ("cooker",),
    "hob": ("cooktop",),
    "burner": ("hob",),
    "mug": ("cup",),
    "cup": ("mug",),
    "spout": ("nozzle",),
    "nozzle": ("spout",),
    "lid": ("cover",),
    "gently": ("softly",),
    "slowly": ("gradually",),
    "firmly": ("hard",),
    "little": ("small",),
}
# the imperative verb only (first word, or after "to" / "and"): "open the door" → "pull open the door"
VERB_SYNONYMS: dict[str, tuple[str, ...]] = {"open": ("pull open",), "move": ("shift",), "slide": ("glide",)}

# words a training set of appliance instructions rarely has; filtered by the vocabulary given to reword()
UNSEEN: dict[str, tuple[str, ...]] = {
    "drawer": ("compartment", "tray"),
    "knob": ("rotary", "control"),
    "dial": ("rotary", "wheel"),
    "handle": ("grip", "handgrip"),
    "window": ("casement", "glazing"),
    "sash": ("casement", "glazing"),
    "pane": ("glazing", "casement"),
    "door": ("hatch", "flap"),
    "button": ("pushbutton", "key"),
    "switch": ("rocker", "flipper"),
    "toggle": ("rocker", "flipper"),
    "lever": ("crank", "arm"),
    "faucet": ("spigot", "mixer"),
    "tap": ("spigot", "mixer"),
    "stove": ("cooktop", "range"),
    "hob": ("cooktop", "range"),
    "burner": ("ring", "element"),
    "cabinet": ("cupboard", "closet"),
    "lid": ("cap", "hood"),
    "spout": ("outlet", "snout"),
    "nozzle": ("outlet", "snout"),
    "cup": ("beaker", "tumbler"),
    "mug": ("beaker", "tumbler"),
    "bowl": ("basin", "dish"),
    "bar": ("rail", "rod"),
    "paddle": ("flap", "blade"),
    "timer": ("clock", "countdown"),
    "push": ("shove", "nudge"),
    "pull": ("yank", "tug"),
    "press": ("depress", "jab"),
    "turn": ("spin", "crank"),
    "rotate": ("spin", "revolve"),
    "twist": ("spin", "wrench"),
    "slide": ("glide", "shift"),
    "move": ("shift", "nudge"),
    "lift": ("hoist", "elevate"),
    "raise": ("hoist", "elevate"),
    "flip": ("flick", "snap"),
    "grab": ("grasp", "seize"),
    "hold": ("keep", "position"),
    "put": ("set", "position"),
    "close": ("seal", "latch"),
    "shut": ("seal", "latch"),
    "water": ("h2o",),
    "gently": ("softly", "delicately"),
    "slowly": ("gradually", "leisurely"),
}

_POLITE_PREFIXES = ("could you please", "please", "I need you to", "would you kindly", "can you")
_POLITE_SUFFIXES = ("for me", "please", "for me please")
_FILLER_PREFIXES = ("um", "uh", "okay so", "so um", "go ahead and", "just", "um just", "uh go ahead and")
_FILLER_INNER = ("um", "uh", "just")
# trailing phrases word_order may move to the front
_FRONTABLE = _words("to until by using for with so")
_PARTICLES = _words("out in on off up down back open shut closed aside")
_PHRASAL = _words("turn switch")  # "turn on" / "switch off": not replaced by a synonym of turn
_DETERMINERS = _words("the a an its")
_KEYBOARD = (
    "qwertyuiop",
    "asdfghjkl",
    "zxcvbnm",
)


def _rng(text: str, kind: str, seed: int) -> random.Random:
    return random.Random(zlib.crc32(f"{int(seed)}\x00{kind}\x00{text}".encode()))


def _preamble(tokens: Sequence[str]) -> int:
    """How many leading tokens are a request preamble ("could you", "I need you to", ...)."""
    for p in _PREAMBLES:
        if tuple(tokens[: len(p)]) == p and len(tokens) > len(p):
            return len(p)
    return 0


def _verb_positions(tokens: Sequence[str]) -> list[int]:
    first = _preamble(tokens)
    return [i for i, t in enumerate(tokens) if i == first or (i > first and tokens[i - 1] in ("to", "and"))]


def _synonym(tokens: list[str], rng: random.Random) -> list[str]:
    verbs = set(_verb_positions(tokens))
    out: list[str] = []
    for i, t in enumerate(tokens):
        if i + 1 < len(tokens) and t in _PHRASAL and tokens[i + 1] in ("on", "off"):  # "turn on" is no rotation
            options = None
        elif i in verbs and (t in VERB_SYNONYMS or t in SYNONYMS):  # the verb: "open" / "shut" are no directions here
            options = VERB_SYNONYMS.get(t) or SYNONYMS[t]
        else:
            options = SYNONYMS.get(t) if t not in PROTECTED else None
        out.extend(rng.choice(options).split() if options else [t])
    return out


def _object_end(tokens: Sequence[str], start: int) -> int:
    """End (exclusive) of the noun phrase starting at ``start`` (a determiner, then words until a particle that
    starts no prepositional phrase, a frontable word or the end)."""
    j = start + 1
    while j < len(tokens) and tokens[j] not in _FRONTABLE:
        pp = j + 1 < len(tokens) and tokens[j + 1] in _DETERMINERS  # "in the middle": part of the phrase
        if tokens[j] in _PARTICLES and not pp:
            break
        j += 1
    return j


def _word_order(tokens: list[str], rng: random.Random) -> list[str]:
    n = len(tokens)
    p = _preamble(tokens)  # "could you" stays in front of the verb
    options: list[list[str]] = []
    # a trailing phrase to the front: "rotate the knob to the right" → "to the right rotate the knob"
    for i in range(p + 2, n - 1):
        if tokens[i] in _FRONTABLE:
            options.append([*tokens[i:], *tokens[:i]])
            break
    # particle before the object → after it: "pull out the lower drawer" → "pull the lower drawer out"
    if n - p >= 4 and tokens[p + 1] in _PARTICLES and tokens[p + 2] in _DETERMINERS:
        end = _object_end(tokens, p + 2)
        options.append([*tokens[: p + 1], *tokens[p + 2 : end], tokens[p + 1], *tokens[end:]])
    # particle after the object → before it: "slide the top drawer out" → "slide out the top drawer"
    if n - p >= 4 and tokens[p + 1] in _DETERMINERS:
        end = _object_end(tokens, p + 1)
        if end < n and tokens[end] in _PARTICLES and (end == n - 1 or tokens[end + 1] in _FRONTABLE):
            options.append([*tokens[: p + 1], tokens[end], *tokens[p + 1 : end], *tokens[end + 1 :]])
    if not options and n >= 3:
        # the object phrase first: "open the top drawer" → "the top drawer open"
        start = p + 1
        while start < n and tokens[start] not in _DETERMINERS:
            start += 1
        if start < n:
            end = _object_end(tokens, start)
            options.append([*tokens[start:end], *tokens[:start], *tokens[end:]])
        else:  # no determiner: the first word last
            options.append([*tokens[1:], tokens[0]])
    options = [o for o in options if o != tokens]
    return rng.choice(options) if options else tokens


def _politeness(tokens: list[str], rng: random.Random) -> list[str]:
    if _preamble(tokens):
        return [*tokens, *rng.choice(_POLITE_SUFFIXES).split()]
    forms = [(p, "") for p in _POLITE_PREFIXES] + [("", s) for s in _POLITE_SUFFIXES]
    prefix, suffix = rng.choice(forms)
    return [*tokenize(prefix), *tokens, *suffix.split()]


def _filler(tokens: list[str], rng: random.Random) -> list[str]:
    out = [*rng.choice(_FILLER_PREFIXES).split(), *tokens]
    if len(tokens) >= 3 and rng.random() < 0.5:  # and one more inside, after the verb: "open um the drawer"
        k = len(out) - len(tokens) + _preamble(tokens) + 1
        out = [*out[:k], rng.choice(_FILLER_INNER), *out[k:]]
    return out


def _content_positions(tokens: Sequence[str], min_len: int = 1) -> list[int]:
    return [
        i
        for i, t in enumerate(tokens)
        if t not in PROTECTED and t not in STOP_WORDS and t.isalpha() and len(t) >= min_len
    ]


def _neighbours(c: str) -> str:
    for row in _KEYBOARD:
        k = row.find(c)
        if k >= 0:
            return row[max(0, k - 1) : k] + row[k + 1 : k + 2]
    return "e"


def _one_edit(word: str, rng: random.Random) -> str:
    """One character edit of ``word`` (never its first letter), a different word."""
    for _ in range(20):
        kind = rng.choice(("substitute", "delete", "double", "swap"))
        i = rng.randrange(1, len(word))
        if kind == "substitute":
            new = word[:i] + rng.choice(_neighbours(word[i])) + word[i + 1 :]
        elif kind == "delete":
            new = word[:i] + word[i + 1 :]
        elif kind == "double":
            new = word[: i + 1] + word[i] + word[i + 1 :]
        else:
            if i + 1 >= len(word):
                continue
            new = word[:i] + word[i + 1] + word[i] + word[i + 2 :]
        if new != word and new not in PROTECTED:
            return new
    return word[:1] + word[2:] if len(word) > 2 else word + word[-1]


def _misspelling(tokens: list[str], rng: random.Random) -> list[str]:
    pos = _content_positions(tokens, min_len=4)
    if not pos:
        return tokens
    n_edits = rng.choice((1, 2))
    chosen = rng.sample(pos, min(n_edits, len(pos)))
    out = list(tokens)
    for i in chosen:
        out[i] = _one_edit(out[i], rng)
    if n_edits == 2 and len(chosen) == 1:  # one content word only: both edits in it (still 2 edits in all)
        out[chosen[0]] = _one_edit(out[chosen[0]], rng)
    return out


def _unseen_word(tokens: list[str], rng: random.Random, vocabulary: Collection[str]) -> list[str]:
    known = {w.lower() for w in vocabulary}
    options = [
        (i, [u for u in UNSEEN.get(t, ()) if u not in known])
        for i, t in enumerate(tokens)
        if t not in PROTECTED and t in UNSEEN
    ]
    options = [(i, us) for i, us in options if us]
    if not options:
        return tokens
    nouns = [(i, us) for i, us in options if i not in _verb_positions(tokens)]  # prefer the object's name
    i, us = rng.choice(nouns or options)
    return [*tokens[:i], rng.choice(us), *tokens[i + 1 :]]


def reword(text: str, kind: str, seed: int = 0, vocabulary: Collection[str] | None = None) -> str:
    """``text`` reworded by ``kind`` (one of :data:`KINDS`), deterministically for ``seed``: lower-case tokens
    joined by spaces. ``vocabulary`` (the training words) is required for ``unseen_word``."""
    if kind not in KINDS:
        raise ValueError(f"paraphrase kind {kind!r}: choose one of {', '.join(KINDS)}")
    if not isinstance(text, str):
        raise TypeError(f"reword: expected an instruction string, got {type(text).__name__}")
    tokens = tokenize(text)
    if not tokens:
        raise ValueError(f"reword: instruction {text!r} has no words")
    rng = _rng(" ".join(tokens), kind, seed)
    if kind == "synonym":
        out = _synonym(tokens, rng)
    elif kind == "word_order":
        out = _word_order(tokens, rng)
    elif kind == "politeness":
        out = _politeness(tokens, rng)
    elif kind == "filler":
        out = _filler(tokens, rng)
    elif kind == "misspelling":
        out = _misspelling(tokens, rng)
    else:
        if vocabulary is None:
            raise ValueError("reword: kind unseen_word needs the training vocabulary (vocabulary=...)")
        out = _unseen_word(tokens, rng, vocabulary)
    return " ".join(out)


def reword_all(
    texts: Sequence[str], kind: str, seed: int = 0, vocabulary: Collection[str] | None = None
) -> tuple[list[str], int]:
    """Every text reworded by ``kind``, and how many of them changed (tokens joined, compared)."""
    out = [reword(t, kind, seed, vocabulary) for t in texts]
    changed = sum(o != " ".join(tokenize(t)) for o, t in zip(out, texts, strict=True))
    return out, changed
