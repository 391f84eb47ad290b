"""Loader for the real data pack ``robobarista-derived`` (crowd demos of Robobarista, re-labelled; see its README).

    from dme.data import load_dataset
    ds = load_dataset("robobarista-derived")                    # default location, see below
    ds = load_robobarista_derived("../shared/data/robobarista-derived", reliable_only=True)

Location: the ``path`` argument, else env ``DME_ROBOBARISTA_DERIVED``, else ``<repo root>/../shared/data/
robobarista-derived`` (found relative to this file). The pack is read in place, never copied.

What the pack gives and how it maps onto the data model:

* one :class:`Pair` per row of ``part_grids.npz`` that has demos (246 of 248; rows 96 and 97 of obj068 have
  none). ``pair_id`` is the npz row, ``grid`` the pack's 10³ grid (CJ's, not DME's), ``part=None`` (the pack
  has no point clouds), ``part_name`` the real part name or ``None`` when unknown (68 pairs);
* :class:`Instruction`: ``tokens`` are decoded from the pack's bag of words for **every** pair (word i repeated
  ``bow[i]`` times, in vocabulary-index order; ``?i`` for the 41 word indices whose word is unknown), so a
  bag of words built from ``tokens`` equals CJ's exactly; ``text`` is the pack's string where one is known
  (exact or same-words, 195 pairs) and ``None`` otherwise. The loader checks ``tokenize(text)`` against the
  npz bag of words for every pair with text and raises :class:`DataError` on a mismatch. For 7 pairs with
  exact text (7, 147, 169, 171, 178, 207, 218) some of the text's words are among the pack's unresolved
  vocabulary indices (e.g. "downward", "position"); there the check is "equal on every resolved word, and the
  same count multiset on the unresolved ones" — another reason the tokens come from the bag of words;
* :class:`Demonstration`: ``demo_id`` from the pack, trajectory from the raw ``waypoints``. ``end_action`` is
  ignored, as in the pack's DTW-MT reference (it is unknown for 76 demos). No expert demos are in the pack;
* folds from ``folds.json`` for all 116 objects (also those without a pair with demos);
* **no manuals** in the pack: ``Dataset.manuals`` is empty, so a per-manual metric falls back to per-object.

Pack metadata kept in ``Dataset.extras``: ``instruction_reliable`` (demo id → bool), ``instruction_source``
(demo id → "exact" / "same_words" / None), ``pair_assignment`` (demo id → "unique" / "resolved" / "ambiguous"),
``end_action`` (demo id → str | None), ``pack_path`` (str), ``text_words_unresolved`` (the 7 pair ids above).

``reliable_only=True`` keeps only demos with ``instruction_reliable`` (907) and the pairs that still have demos.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from dme.data.dataset import Dataset
from dme.data.types import DataError, Demonstration, Instruction, Pair, Trajectory
from dme.language import tokenize

NAME = "robobarista-derived"
ENV_VAR = "DME_ROBOBARISTA_DERIVED"
PACK_FILES = ("demos.jsonl", "part_grids.npz", "folds.json")


def default_pack_path() -> Path | None:
    """The pack's location from ``DME_ROBOBARISTA_DERIVED`` or next to the repository, or ``None``."""
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    # dme/data/robobarista_derived.py -> repo root is parents[2]; the pack sits in <repo>/../shared/data
    candidate = Path(__file__).resolve().parents[2].parent / "shared" / "data" / NAME
    return candidate if candidate.is_dir() else None


def resolve_pack_path(path: str | Path | None = None) -> Path:
    """``path``, else the default location; raises :class:`DataError` explaining how to point at the pack."""
    root = Path(path) if path is not None else default_pack_path()
    if root is None:
        raise DataError(
            f"{NAME}: data pack not found; pass path=..., set {ENV_VAR}=/path/to/{NAME}, "
            f"or place it at <repo>/../shared/data/{NAME}"
        )
    missing = [f for f in PACK_FILES if not (root / f).is_file()]
    if missing:
        raise DataError(f"{NAME}: {root} is not the data pack (missing {', '.join(missing)}); set {ENV_VAR}")
    return root


def bow_tokens(bow_row: np.ndarray, vocab: np.ndarray) -> tuple[str, ...]:
    """Tokens whose bag of words is ``bow_row``: ``vocab[i]`` (or ``?i`` when unknown) repeated ``bow_row[i]``
    times, in index order."""
    out: list[str] = []
    for i in np.nonzero(bow_row)[0]:
        word = str(vocab[i]) or f"?{int(i)}"
        out.extend([word] * int(bow_row[i]))
    return tuple(out)


def text_matches_bow(text: str, bow_row: np.ndarray, vocab: np.ndarray) -> tuple[bool, bool]:
    """Is ``tokenize(text)`` consistent with ``bow_row``? Returns ``(consistent, exact)``.

    ``exact``: every token is in the resolved vocabulary and the counts equal ``bow_row``. ``consistent``: the
    counts agree on every resolved word, and the words outside the resolved vocabulary have the same count
    multiset as the unresolved indices of ``bow_row`` (the pack leaves 41 indices unresolved, some of them words
    of exact strings, e.g. "downward" and "position" of pair 7).
    """
    index = {str(w): i for i, w in enumerate(vocab) if w}
    counts: dict[str, int] = {}
    for t in tokenize(text):
        counts[t] = counts.get(t, 0) + 1
    known = np.zeros(len(vocab), np.int64)
    unknown_counts: list[int] = []
    for word, c in counts.items():
        if word in index:
            known[index[word]] = c
        else:
            unknown_counts.append(c)
    bow = bow_row.astype(np.int64)
    resolved = np.array([bool(w) for w in vocab])
    if not np.array_equal(known[resolved], bow[resolved]):
        return False, False
    bow_unknown = sorted(int(c) for c in bow[~resolved] if c)
    return sorted(unknown_counts) == bow_unknown, not unknown_counts and not bow_unknown


def _read_demos(path: Path) -> list[dict[str, Any]]:
    rows = []
    with path.open(encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise DataError(f"{path}:{lineno}: invalid JSON ({exc.msg})") from None
    return rows


def load_robobarista_derived(path: str | Path | None = None, *, reliable_only: bool = False) -> Dataset:
    """Load the real pack as a :class:`Dataset` named ``robobarista-derived`` (see the module docstring)."""
    root = resolve_pack_path(path)
    try:
        z = np.load(root / "part_grids.npz", allow_pickle=False)
        arrays = {k: z[k] for k in ("grids", "bow", "vocab", "object", "part", "instruction", "n_demos")}
    except (OSError, ValueError, KeyError) as exc:
        raise DataError(f"{root / 'part_grids.npz'}: cannot read ({exc})") from None
    folds_raw = json.loads((root / "folds.json").read_text(encoding="utf-8"))
    folds = {str(o): int(f) for o, f in folds_raw.items()}
    rows = _read_demos(root / "demos.jsonl")

    demos: list[Demonstration] = []
    extras: dict[str, dict[str, Any]] = {
        "instruction_reliable": {},
        "instruction_source": {},
        "pair_assignment": {},
        "end_action": {},
    }
    n_pairs = arrays["grids"].shape[0]
    for lineno, r in enumerate(rows, 1):
        where = f"{root / 'demos.jsonl'}:{lineno}"
        try:
            demo_id, pair_id = str(r["demo_id"]), int(r["pair"])
            waypoints = r["waypoints"]
        except (KeyError, TypeError, ValueError) as exc:
            raise DataError(f"{where}: missing or invalid field ({exc})") from None
        if not 0 <= pair_id < n_pairs:
            raise DataError(f"{where}: pair {pair_id} is not a row of part_grids.npz")
        if str(r.get("object")) != str(arrays["object"][pair_id]):
            raise DataError(f"{where}: object {r.get('object')!r} but pair {pair_id} is {arrays['object'][pair_id]}")
        if reliable_only and not r.get("instruction_reliable"):
            continue
        try:
            traj = Trajectory.from_waypoints(waypoints)
        except DataError as exc:
            raise DataError(f"{where} ({demo_id}): {exc}") from None
        demos.append(Demonstration(demo_id, pair_id, traj))
        extras["instruction_reliable"][demo_id] = bool(r.get("instruction_reliable"))
        extras["instruction_source"][demo_id] = r.get("instruction_source")
        extras["pair_assignment"][demo_id] = r.get("pair_assignment")
        extras["end_action"][demo_id] = r.get("end_action")

    with_demos = sorted({d.pair_id for d in demos})
    pairs: list[Pair] = []
    vocab = arrays["vocab"]
    partial_vocab: list[int] = []  # pairs with text whose words are partly outside the resolved vocabulary
    for p in with_demos:
        bow = arrays["bow"][p]
        text = str(arrays["instruction"][p]) or None
        if text is not None:
            consistent, exact = text_matches_bow(text, bow, vocab)
            if not consistent:
                raise DataError(f"{NAME}: pair {p}: tokenize({text!r}) does not give the pack's bag of words")
            if not exact:
                partial_vocab.append(p)
        part_name = str(arrays["part"][p]) or None
        pairs.append(
            Pair(
                pair_id=p,
                object_id=str(arrays["object"][p]),
                instruction=Instruction(text, bow_tokens(bow, vocab)),
                grid=arrays["grids"][p],
                part_name=part_name,
            )
        )
    extras_out: dict[str, object] = dict(extras)
    extras_out["pack_path"] = str(root)
    extras_out["text_words_unresolved"] = partial_vocab
    description = (
        f"Robobarista crowd demos re-labelled (pack {root}); {len(demos)} demos"
        + (" with reliable instructions" if reliable_only else "")
        + "; no expert demos, no manuals, no point clouds"
    )
    return Dataset(name=NAME, folds=folds, pairs=pairs, demos=demos, description=description, extras=extras_out)
