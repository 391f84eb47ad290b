"""Seed replicates of Table I: per-seed 5-fold means, mean ± std over seeds, per-seed paired differences.

pytest tests/evaluation/test_seeds.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dme.cli import main as dme_main
from dme.evaluation.run import EvaluationResult, FoldResult, MethodResult
from dme.evaluation.seeds import markdown, paired_seed_difference, seed_rows


def _run(seed: int, accs: dict[str, list[float]], content_hash: str = "h") -> EvaluationResult:
    def folds(v: list[float]) -> list[FoldResult]:
        return [FoldResult(f + 1, 10, 10.0 + a / 100, a, 0.0, [0.0], 0.0, 0.0) for f, a in enumerate(v)]

    methods = {name: MethodResult(name, folds(v)) for name, v in accs.items()}
    ds = {"name": "toy", "objects": 1, "pairs": 1, "crowd_demos": 1}
    return EvaluationResult(ds, content_hash, {"seed": seed}, methods)


def test_rows_are_fold_means_per_seed_and_their_spread() -> None:
    runs = [_run(0, {"dme": [50, 60], "dme-lmnn": [70, 70]}), _run(3, {"dme": [80, 90], "dme-lmnn": [60, 60]})]
    rows = {r.method: r for r in seed_rows(runs)}
    assert rows["dme"].seeds == [0, 3] and rows["dme"].accuracy == [55.0, 85.0]
    m, s = rows["dme"].mean_std(rows["dme"].accuracy)
    assert m == 70.0 and s == pytest.approx(np.std([55.0, 85.0], ddof=1))
    seeds, d = paired_seed_difference(rows["dme"], rows["dme-lmnn"])
    assert seeds == [0, 3] and d == [-15.0, 25.0]
    text = markdown(list(rows.values()))
    assert "| dme-lmnn | 2 | -15.0 +25.0 | +5.0 ± 28.3 | 1 / 1 |" in text


def test_the_same_seed_twice_or_other_data_is_refused() -> None:
    with pytest.raises(ValueError, match="seed 0 appears in two runs"):
        seed_rows([_run(0, {"dme": [1.0]}), _run(0, {"dme": [2.0]})])
    with pytest.raises(ValueError, match="different data"):
        seed_rows([_run(0, {"dme": [1.0]}), _run(1, {"dme": [2.0]}, content_hash="other")])
    medoid = _run(1, {"dme": [2.0]})
    medoid.protocol["target"] = "medoid"
    with pytest.raises(ValueError, match="different targets"):
        seed_rows([_run(0, {"dme": [1.0]}), medoid])
    auto = _run(1, {"dme": [2.0]})
    auto.protocol["target"] = "auto"  # "auto" is what a report without the key meant
    assert len(seed_rows([_run(0, {"dme": [1.0]}), auto])) == 1


def test_cli_writes_table_json_and_plot(tmp_path: Path) -> None:
    dirs = []
    for seed, accs in ((0, {"dme": [50.0, 60.0]}), (1, {"dme": [70.0, 80.0]})):
        d = tmp_path / f"seed{seed}"
        d.mkdir()
        (d / "report.json").write_text(json.dumps(_run(seed, accs).to_json()))
        dirs.append(str(d))
    assert dme_main(["seeds", *dirs, "--out", str(tmp_path / "out")]) == 0
    assert "65.0 ± 14.1" in (tmp_path / "out" / "seeds.md").read_text()
    assert json.loads((tmp_path / "out" / "seeds.json").read_text())[0]["accuracy"] == [55.0, 75.0]
    assert (tmp_path / "out" / "seeds.png").stat().st_size > 1000


def test_cli_says_what_is_wrong_instead_of_a_traceback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / "seed0"
    d.mkdir()
    (d / "report.json").write_text(json.dumps(_run(0, {"dme": [50.0]}).to_json()))
    assert dme_main(["seeds", str(d), str(d), "--out", str(tmp_path / "out")]) == 2
    assert "seed 0 appears in two runs" in capsys.readouterr().err
    assert dme_main(["seeds", str(tmp_path / "missing"), "--out", str(tmp_path / "out")]) == 2


def test_skip_leaves_a_replaced_row_out(tmp_path: Path) -> None:
    dirs = []
    for name, accs in (("old", {"dme": [10.0], "lang-nn": [40.0]}), ("new", {"dme": [60.0]})):
        d = tmp_path / name
        d.mkdir()
        (d / "report.json").write_text(json.dumps(_run(0, accs).to_json()))
        dirs.append(str(d))
    assert dme_main(["seeds", *dirs, "--out", str(tmp_path / "o1")]) == 2  # dme twice at seed 0
    assert dme_main(["seeds", *dirs, "--skip", f"{dirs[0]}:dme", "--out", str(tmp_path / "o2")]) == 0
    rows = {r["method"]: r for r in json.loads((tmp_path / "o2" / "seeds.json").read_text())}
    assert rows["dme"]["accuracy"] == [60.0] and rows["lang-nn"]["accuracy"] == [40.0]


def test_rows_follow_the_table_order() -> None:
    accs = {n: [50.0] for n in ("dme+mbr", "zzz", "dme", "lang-grid-nn+mbr", "dme+mbr train.t_s=5", "lang-grid-nn")}
    names = [r.method for r in seed_rows([_run(0, accs)])]
    assert names == ["lang-grid-nn", "lang-grid-nn+mbr", "dme", "dme+mbr", "dme+mbr train.t_s=5", "zzz"]
