"""Tests of the real-pack loader: ``pytest tests/data/test_robobarista_derived.py``.

The pack is read by path (``DME_ROBOBARISTA_DERIVED`` or ``<repo>/../shared/data/robobarista-derived``). Without
it the pack tests skip with a reason; ``DME_REQUIRE_PACK=1`` (set in CI) turns that skip into a failure.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from dme.data import DataError, load_dataset
from dme.data.robobarista_derived import (
    bow_tokens,
    default_pack_path,
    load_robobarista_derived,
    resolve_pack_path,
    text_matches_bow,
)
from dme.data.types import Gripper
from dme.language import Vocabulary

# README "Counts" table: fold -> (objects, demos, pairs with demos, reliable demos)
FOLD_TABLE = {1: (23, 168, 34, 156), 2: (23, 264, 52, 186), 3: (23, 262, 52, 187), 4: (24, 233, 48, 176),
              5: (23, 295, 60, 202)}  # fmt: skip


def _pack() -> Path:
    try:
        return resolve_pack_path()
    except DataError as exc:
        if os.environ.get("DME_REQUIRE_PACK") == "1":
            pytest.fail(f"DME_REQUIRE_PACK=1 but the data pack is missing: {exc}")
        pytest.skip(f"data pack not available: {exc}")


@pytest.fixture(scope="module")
def pack() -> Path:
    return _pack()


@pytest.fixture(scope="module")
def ds(pack: Path):
    return load_robobarista_derived(pack)


@pytest.fixture(scope="module")
def npz(pack: Path) -> dict[str, np.ndarray]:
    z = np.load(pack / "part_grids.npz", allow_pickle=False)
    return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def rows(pack: Path) -> list[dict]:
    return [json.loads(line) for line in (pack / "demos.jsonl").read_text().splitlines()]


# ---- no pack needed -------------------------------------------------------------------------------------


def test_bow_tokens_decodes_counts_and_unknown_words() -> None:
    vocab = np.array(["", "the", "", "cup"])
    assert bow_tokens(np.array([0, 2, 1, 1], np.uint8), vocab) == ("the", "the", "?2", "cup")


def test_text_matches_bow_exact_partial_and_wrong() -> None:
    vocab = np.array(["", "the", "cup", "", ""])
    assert text_matches_bow("The cup, the", np.array([0, 2, 1, 0, 0]), vocab) == (True, True)
    assert text_matches_bow("the cup is full", np.array([0, 1, 1, 1, 1]), vocab) == (True, False)
    assert text_matches_bow("the cup is is", np.array([0, 1, 1, 1, 1]), vocab)[0] is False  # count multiset
    assert text_matches_bow("the the cup", np.array([0, 1, 1, 0, 0]), vocab)[0] is False


def test_missing_pack_names_how_to_point_at_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(DataError, match=r"missing demos\.jsonl.*DME_ROBOBARISTA_DERIVED"):
        load_robobarista_derived(tmp_path)
    monkeypatch.setenv("DME_ROBOBARISTA_DERIVED", str(tmp_path / "nope"))
    assert default_pack_path() == tmp_path / "nope"
    with pytest.raises(DataError, match="DME_ROBOBARISTA_DERIVED"):
        load_robobarista_derived()


def test_malformed_demo_line_names_file_and_line(tmp_path: Path, pack: Path) -> None:
    for f in ("part_grids.npz", "folds.json"):
        (tmp_path / f).symlink_to(pack / f)
    lines = (pack / "demos.jsonl").read_text().splitlines()[:3]
    bad = json.loads(lines[1])
    bad["waypoints"][0]["gripper"] = "grab"
    (tmp_path / "demos.jsonl").write_text("\n".join([lines[0], json.dumps(bad), lines[2]]) + "\n")
    with pytest.raises(DataError, match=r"demos\.jsonl:2 .*unknown gripper state 'grab'"):
        load_robobarista_derived(tmp_path)
    (tmp_path / "demos.jsonl").write_text(lines[0] + "\n{not json\n")
    with pytest.raises(DataError, match=r"demos\.jsonl:2: invalid JSON"):
        load_robobarista_derived(tmp_path)


# ---- the pack -------------------------------------------------------------------------------------------


def test_counts(ds) -> None:
    assert ds.name == "robobarista-derived"
    assert ds.summary() == {"name": "robobarista-derived", "objects": 116, "pairs": 246, "crowd_demos": 1222,
                            "expert_demos": 0, "manuals": 0, "scenes": 0}  # fmt: skip
    assert ds.manuals == [] and ds.expert_of == {}
    assert sum(ds.extras["instruction_reliable"].values()) == 907
    assert {96, 97}.isdisjoint(ds.pair_by_id)


def test_fold_table_of_the_readme(ds) -> None:
    pair_fold = {p.pair_id: ds.folds[p.object_id] for p in ds.pairs}
    reliable = ds.extras["instruction_reliable"]
    for fold, (n_obj, n_demo, n_pair, n_rel) in FOLD_TABLE.items():
        fold_demos = [d for d in ds.demos if pair_fold[d.pair_id] == fold]
        assert len(ds.fold_objects(fold)) == n_obj
        assert len(fold_demos) == n_demo
        assert sum(f == fold for f in pair_fold.values()) == n_pair
        assert sum(reliable[d.demo_id] for d in fold_demos) == n_rel


def test_pairs_folds_objects_consistent(ds, npz, rows) -> None:
    assert [p.pair_id for p in ds.pairs] == sorted(p.pair_id for p in ds.pairs)
    n_demos = Counter(d.pair_id for d in ds.demos)
    for p in ds.pairs:
        assert p.object_id == npz["object"][p.pair_id]
        assert ds.folds[p.object_id] == npz["fold"][p.pair_id]
        assert n_demos[p.pair_id] == npz["n_demos"][p.pair_id] >= 2
        assert p.part is None and p.grid is not None
        np.testing.assert_array_equal(p.grid, npz["grids"][p.pair_id])
        assert p.part_name == (str(npz["part"][p.pair_id]) or None)
    assert sum(p.part_name is not None for p in ds.pairs) == 180
    by_id = {r["demo_id"]: r for r in rows}
    for d in ds.demos:
        r = by_id[d.demo_id]
        assert d.pair_id == r["pair"] and ds.folds[r["object"]] == r["fold"]


def test_bag_of_words_equals_npz_for_every_pair(ds, npz) -> None:
    vocab = Vocabulary(tuple(str(w) or f"?{i}" for i, w in enumerate(npz["vocab"])))  # index 0 is never used
    for p in ds.pairs:
        bow = vocab.bag_of_words(p.instruction.tokens)
        np.testing.assert_array_equal(bow, npz["bow"][p.pair_id].astype(np.float32), err_msg=f"pair {p.pair_id}")
        assert bow[0] == 0
    with_text = [p for p in ds.pairs if p.instruction.text is not None]
    assert len(with_text) == 195
    assert ds.extras["text_words_unresolved"] == [7, 147, 169, 171, 178, 207, 218]


def test_every_demo_loads_with_its_raw_waypoints(ds, rows) -> None:
    assert len(ds.demos) == len(rows) == 1222
    by_id = {r["demo_id"]: r for r in rows}
    lengths = []
    for d in ds.demos:
        wps = by_id[d.demo_id]["waypoints"]
        lengths.append(len(wps))
        assert [Gripper.parse(w["gripper"]) for w in wps] == list(d.trajectory.gripper)
        np.testing.assert_allclose(d.trajectory.positions, [w["position"] for w in wps], rtol=0, atol=0)
        np.testing.assert_allclose(d.trajectory.orientations, [w["orientation"] for w in wps], atol=2e-7)
    assert (min(lengths), int(np.median(lengths)), max(lengths)) == (2, 7, 26)  # README: 2–26, median 7


def test_reliable_only(pack: Path) -> None:
    r = load_robobarista_derived(pack, reliable_only=True)
    assert len(r.demos) == 907 and all(r.extras["instruction_reliable"].values())
    assert {d.pair_id for d in r.demos} == set(r.pair_by_id) and len(r.folds) == 116


def test_load_dataset_by_name(pack: Path) -> None:
    ds = load_dataset("robobarista-derived", str(pack))
    assert len(ds.demos) == 1222 and ds.content_hash == load_robobarista_derived(pack).content_hash
