"""The Table-I harness on a tiny hand-built dataset with a hand-made DTW-MT matrix."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dme.data.dataset import Dataset
from dme.data.types import Demonstration, Instruction, Pair, Trajectory
from dme.evaluation.baselines import ChanceMethod, NearestNeighbourMethod, OracleMethod
from dme.evaluation.protocol import ProtocolConfig, make_splits, pair_target
from dme.evaluation.report import markdown_table, write_report
from dme.evaluation.run import evaluate

MOTIONS = ("push down", "pull up")


def _traj(x: float) -> Trajectory:
    return Trajectory(np.zeros(2, np.int8), np.array([[x, 0, 0], [x, 0, 0.01]]), np.tile([0, 0, 0, 1.0], (2, 1)))


def tiny_dataset(n_objects: int = 20, demos: int = 3) -> tuple[Dataset, np.ndarray]:
    """Each object has a 'lever' pair; motion = object parity; shape (grid) encodes the motion on half the
    objects only, the words on the other half — so each single-modality NN is wrong somewhere."""
    rng = np.random.default_rng(0)
    pairs, dem, motion_of_demo = [], [], []
    folds = {f"obj{i:03d}": i % 5 + 1 for i in range(n_objects)}
    for i in range(n_objects):
        m = i % 2
        grid = np.zeros((10, 10, 10), np.float32)
        grid[5, 5, 5] = 1
        grid[m * 9, 0, 0] = 1  # the shape tells the motion
        pairs.append(Pair(i, f"obj{i:03d}", Instruction(f"{MOTIONS[m]} the lever"), grid=grid))
        for k in range(demos):
            dem.append(Demonstration(f"d{i}-{k}", i, _traj(float(rng.normal()))))
            motion_of_demo.append(m)
    ds = Dataset("tiny", folds, pairs, dem)
    mo = np.array(motion_of_demo)
    n = len(dem)
    dtw = np.where(mo[:, None] == mo[None, :], 5.0, 30.0) + rng.uniform(0, 1, (n, n))
    dtw = (dtw + dtw.T) / 2
    np.fill_diagonal(dtw, 0)
    return ds, dtw


def test_splits_are_disjoint_and_pool_is_training_only() -> None:
    ds, dtw = tiny_dataset()
    splits = make_splits(ds, ProtocolConfig(seed=1), dtw)
    assert [s.fold for s in splits] == [1, 2, 3, 4, 5]
    seen_test: set[str] = set()
    for s in splits:
        assert not (s.train_objects & s.test_objects) and not (s.val_objects & s.test_objects)
        assert not (s.train_objects & s.val_objects) and len(s.val_objects) >= 1
        assert s.train_objects | s.val_objects | s.test_objects == set(ds.folds)
        pool_objects = {ds.pair_by_id[ds.demos[r].pair_id].object_id for r in s.pool}
        assert pool_objects == set(s.train_objects)
        seen_test |= s.test_objects
    assert seen_test == set(ds.folds)
    # seeded: same seed gives the same validation objects, another seed may not
    again = make_splits(ds, ProtocolConfig(seed=1), dtw)
    assert [s.val_objects for s in again] == [s.val_objects for s in splits]


def test_medoid_target_is_least_summed_distance() -> None:
    ds, dtw = tiny_dataset()
    rows = ds.crowd_demos_of[3]
    expected = rows[int(np.argmin([sum(dtw[r, q] for q in rows) for r in rows]))]
    assert pair_target(ds, dtw, 3) == expected


def test_chance_is_pool_expectation_and_oracle_is_lower_bound() -> None:
    ds, dtw = tiny_dataset()
    res = evaluate(ds, [ChanceMethod(), OracleMethod(), NearestNeighbourMethod("lang")], ProtocolConfig(), dtw, False)
    splits = make_splits(ds, ProtocolConfig(), dtw)
    expected = np.mean([dtw[np.ix_(s.test_targets, s.pool)].mean() for s in splits])
    assert res.methods["chance"].aggregate("dtw_per_instruction")[0] == pytest.approx(expected)
    o = res.methods["oracle"].aggregate("dtw_per_instruction")[0]
    assert o <= res.methods["lang-nn"].aggregate("dtw_per_instruction")[0] + 1e-12
    for p in res.methods["oracle"].predictions:  # oracle pick = best in pool for that target
        assert p["dtw_mt"] == p["dtw_mt_of_pick"]


def test_nearest_neighbour_modalities() -> None:
    ds, dtw = tiny_dataset()
    res = evaluate(
        ds,
        [NearestNeighbourMethod("lang"), NearestNeighbourMethod("grid"), NearestNeighbourMethod("lang-grid")],
        ProtocolConfig(),
        dtw,
        False,
    )
    # words and shapes both determine the motion here: every NN transfers a same-motion demo
    for name in ("lang-nn", "grid-nn", "lang-grid-nn"):
        assert res.methods[name].aggregate("accuracy")[0] == 100.0


def test_language_nn_fails_when_words_are_ambiguous() -> None:
    ds, dtw = tiny_dataset()
    # same words for every pair: language carries no information, the grid still does
    pairs = [Pair(p.pair_id, p.object_id, Instruction("operate the lever"), grid=p.grid) for p in ds.pairs]
    ds2 = Dataset("tiny2", ds.folds, pairs, ds.demos)
    res = evaluate(ds2, [NearestNeighbourMethod("lang"), NearestNeighbourMethod("grid")], ProtocolConfig(), dtw, False)
    assert res.methods["grid-nn"].aggregate("accuracy")[0] == 100.0
    assert res.methods["lang-nn"].aggregate("accuracy")[0] < 100.0


def test_report_files(tmp_path) -> None:
    ds, dtw = tiny_dataset()
    res = evaluate(ds, [ChanceMethod(), NearestNeighbourMethod("grid")], ProtocolConfig(), dtw, False)
    paths = write_report(res, tmp_path)
    report = json.loads(paths["json"].read_text())
    preds = report["methods"]["grid-nn"]["predictions"]
    assert len(preds) == sum(f["n_test_pairs"] for f in report["methods"]["grid-nn"]["folds"])
    # anyone can re-score: the recorded DTW-MT is the matrix entry of (target, pick)
    idx = ds.demo_index
    for p in preds:
        assert p["dtw_mt"] == pytest.approx(dtw[idx[p["target_demo_id"]], idx[p["picked_demo_id"]]])
    assert paths["plot"].stat().st_size > 1000
    table = markdown_table(res)
    assert "| chance |" in table and "27.8 ± 0.6" in table


def test_reports_merge_into_one_table(tmp_path) -> None:
    from dme.evaluation.run import EvaluationResult, merge_results

    ds, dtw = tiny_dataset()
    a = evaluate(ds, [ChanceMethod()], ProtocolConfig(), dtw, False)
    b = evaluate(ds, [NearestNeighbourMethod("grid")], ProtocolConfig(), dtw, False)
    write_report(a, tmp_path / "a")
    write_report(b, tmp_path / "b")
    back = [EvaluationResult.from_json(json.loads((tmp_path / d / "report.json").read_text())) for d in "ab"]
    merged = merge_results(back)
    assert set(merged.methods) == {"chance", "grid-nn"}
    assert merged.methods["grid-nn"].aggregate("accuracy") == b.methods["grid-nn"].aggregate("accuracy")
    other = evaluate(ds, [ChanceMethod()], ProtocolConfig(seed=3), dtw, False)
    with pytest.raises(ValueError, match="different data or protocols"):
        merge_results([a, other])


def _with_experts(ds: Dataset, dtw: np.ndarray) -> tuple[Dataset, np.ndarray]:
    """The same dataset plus one expert demo per pair (a copy of its last crowd demo's row, 0.5 off it)."""
    n = len(ds.demos)
    last = [max(rows) for _, rows in sorted(ds.crowd_demos_of.items())]
    experts = [Demonstration(f"e{p}", p, ds.demos[r].trajectory, expert=True) for p, r in enumerate(last)]
    idx = np.r_[np.arange(n), last]
    full = dtw[np.ix_(idx, idx)].copy()
    full[n:, :] += 0.5
    full[:, n:] += 0.5
    np.fill_diagonal(full, 0.0)
    return Dataset(ds.name, ds.folds, ds.pairs, [*ds.demos, *experts]), full


def test_target_medoid_scores_against_the_crowd_medoid_even_where_there_are_experts() -> None:
    ds, dtw = _with_experts(*tiny_dataset())
    auto = make_splits(ds, ProtocolConfig(), dtw)
    medoid = make_splits(ds, ProtocolConfig(target="medoid"), dtw)
    for a, m in zip(auto, medoid, strict=True):
        assert a.test_pairs == m.test_pairs and a.val_pairs == m.val_pairs
        assert all(ds.demos[t].expert for t in a.test_targets)
        assert [int(t) for t in m.test_targets] == [pair_target(ds, dtw, p, target="medoid") for p in m.test_pairs]
        assert not any(ds.demos[t].expert for t in m.test_targets)
        assert m.target_rows(m.test_pairs).tolist() == m.test_targets.tolist()
    res = evaluate(ds, [OracleMethod()], ProtocolConfig(target="medoid"), dtw, False)
    assert all(p["dtw_mt"] == p["dtw_mt_of_pick"] for p in res.methods["oracle"].predictions)  # the split's targets
    assert res.protocol["target"] == "medoid" and "target = medoid crowd demo" in markdown_table(res)
    assert "target = expert demo" in markdown_table(evaluate(ds, [OracleMethod()], ProtocolConfig(), dtw, False))
    with pytest.raises(ValueError, match="unknown target"):
        ProtocolConfig(target="expert")
    with pytest.raises(ValueError, match="no target"):
        medoid[0].target_rows([medoid[0].train_pairs[0]])


def test_reports_from_before_the_target_option_merge_with_new_ones(tmp_path) -> None:
    from dme.evaluation.run import EvaluationResult, merge_results

    ds, dtw = tiny_dataset()
    old = write_report(evaluate(ds, [ChanceMethod()], ProtocolConfig(), dtw, False), tmp_path / "old")["json"]
    d = json.loads(old.read_text())
    del d["protocol"]["target"]  # the report.json of an earlier version
    new = write_report(evaluate(ds, [OracleMethod()], ProtocolConfig(), dtw, False), tmp_path / "new")["json"]
    runs = [EvaluationResult.from_json(d), EvaluationResult.from_json(json.loads(new.read_text()))]
    assert set(merge_results(runs).methods) == {"chance", "oracle"}
    med = evaluate(ds, [OracleMethod()], ProtocolConfig(target="medoid"), dtw, False)
    with pytest.raises(ValueError, match="different data or protocols"):
        merge_results([runs[0], med])
