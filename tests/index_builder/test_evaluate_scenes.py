"""The scene-path evaluation: metrics on hand-computed cases, and one run over a tiny labelled scene set built
from the synthetic generator's scenes with a tiny artifact.

pytest tests/index_builder/test_evaluate_scenes.py
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dme.data.scene_set import MOTION_KINDS, LabelledScene, SceneInstruction, ScenePart, save_scene_set
from dme.data.synthetic import SyntheticConfig, generate
from dme.motion import SYNTHETIC_KINDS
from index_builder import evaluate_scenes as ev
from index_builder.testing import LINEAR_LOADER, build_tiny_artifact

REPO = Path(__file__).resolve().parents[2]


def test_iou_hand_computed() -> None:
    mask = np.zeros(10, bool)
    mask[[2, 3, 4, 5]] = True
    assert ev.iou(np.array([4, 5, 6]), mask) == pytest.approx(2 / 5)
    assert ev.iou(np.array([2, 3, 4, 5]), mask) == 1.0
    assert ev.iou(np.array([0, 1]), mask) == 0.0
    assert ev.iou(np.array([5, 5, 4]), mask) == pytest.approx(2 / 4)  # duplicates count once
    with pytest.raises(ValueError, match="outside"):
        ev.iou(np.array([10]), mask)


def test_reach_distance_of_a_polyline() -> None:
    # an L-shaped polyline (0,0,0) → (1,0,0) → (1,1,0); a point 2 cm above the middle of the first leg, another
    # 5 cm off the second leg's side, a third past the end
    poly = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0]])
    assert ev.reach_distance(poly, np.array([[0.5, 0, 0.02]])) == pytest.approx(0.02, abs=1e-3)
    assert ev.reach_distance(poly, np.array([[1.05, 0.5, 0]])) == pytest.approx(0.05, abs=1e-3)
    assert ev.reach_distance(poly, np.array([[1.0, 1.1, 0]])) == pytest.approx(0.1, abs=1e-6)
    # the closest of several points; a single waypoint is a point
    pts = np.array([[0.5, 0, 0.3], [0.25, 0, 0.01]])
    assert ev.reach_distance(poly, pts) == pytest.approx(0.01, abs=1e-3)
    assert ev.reach_distance(poly[:1], np.array([[0.0, 0.03, 0.04]])) == pytest.approx(0.05)
    assert ev.reach_distance(poly, np.zeros((0, 3))) == math.inf
    samples = ev.polyline_samples(poly)
    assert np.max(np.linalg.norm(np.diff(samples, axis=0), axis=1)) <= ev.SAMPLE_STEP_M + 1e-12


def test_instruction_metrics_thresholds() -> None:
    step = {"best_iou": 0.5, "chosen_iou": 0.49, "reach_m": 0.03, "motion_predicted": "pull", "motion_expected": "pull"}
    assert ev.instruction_metrics(step) == {
        "candidate_recall": True,
        "ranking_accuracy": False,
        "reach": True,
        "motion_fit": True,
    }
    step.update(reach_m=None, motion_predicted=None)  # no candidate: nothing reached, no motion
    out = ev.instruction_metrics(step)
    assert not out["reach"] and not out["motion_fit"]


# ---- end to end ------------------------------------------------------------------------------------------


def tiny_scene_set(directory: Path, n_objects: int = 3) -> list[LabelledScene]:
    """The synthetic generator's first objects as a labelled scene set (labels shifted: 0 = body/background,
    k = part k-1 of the scene), one instruction per pair whose motion has a kind, splits alternating."""
    ds = generate(SyntheticConfig(n_objects=n_objects, points_per_scene=6000))
    scenes = []
    for i, (oid, sc) in enumerate(sorted(ds.scenes.items())):
        labels = np.where(sc.labels >= 0, sc.labels + 1, 0).astype(np.int16)
        parts = [
            ScenePart(k + 1, name, "synthetic", int(np.count_nonzero(labels == k + 1)))
            for k, name in enumerate(sc.part_names)
        ]
        instr = [
            SceneInstruction(p.instruction.text, sc.part_names.index(p.part_name) + 1, SYNTHETIC_KINDS[p.motion][0])
            for p in ds.pairs
            if p.object_id == oid and p.part_name in sc.part_names and SYNTHETIC_KINDS[p.motion]
        ]
        if instr:
            split = "val" if i % 2 == 0 else "test"
            scenes.append(LabelledScene(oid, sc.kind or oid, split, sc.points, labels, sc.sensor_origin, parts, instr))
    save_scene_set(directory, scenes, seed=0, source="synthetic (tests)")
    return scenes


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("evaluate-scenes")
    scenes = tiny_scene_set(root / "scenes")
    assert len(scenes) >= 2
    build_tiny_artifact(root / "artifact")
    out = root / "out"
    argv = ["--artifact", str(root / "artifact"), "--scenes", str(root / "scenes"), "--out", str(out)]
    rc = ev.main([*argv, "--model-loader", LINEAR_LOADER])
    assert rc == 0
    return {"root": root, "out": out}


def test_report_structure_and_consistency(run_dir: dict[str, Path]) -> None:
    out = run_dir["out"]
    report = json.loads((out / "report.json").read_text())
    records = report["scenes"]
    steps = [s for r in records for s in r["instructions"]]
    assert steps
    for r in records:
        assert (out / f"{r['scene']}.png").stat().st_size > 1000
        assert set(r["timings"]) == set(ev.TIMINGS)
        assert r["timings"]["total_ms"] >= r["timings"]["segmentation_ms"] + r["timings"]["ranking_ms"]
    for s in steps:
        assert s["motion_expected"] in MOTION_KINDS
        assert 0.0 <= s["chosen_iou"] <= s["best_iou"] <= 1.0  # the best candidate is at least the chosen one
        if s["ranking_accuracy"]:
            assert s["candidate_recall"]
        if s["chosen_candidate"] is not None:
            assert s["motion_predicted"] in MOTION_KINDS
            assert len(s["trajectory_scene"]) == 15
            assert s["retrieved"]["demo_id"] and s["reach_m"] >= 0
    overall = report["summary"]["overall"]
    assert overall["instructions"] == len(steps) and overall["scenes"] == len(records)
    for m in ev.METRICS:
        assert overall[m] == pytest.approx(np.mean([s[m] for s in steps]), abs=1e-4)
    assert overall["ranking_accuracy"] <= overall["candidate_recall"]
    per_object = report["summary"]["per_object"]
    assert sum(a["instructions"] for a in per_object.values()) == len(steps)
    assert set(report["summary"]["per_split"]) <= {"val", "test"}
    table = (out / "table.md").read_text()
    assert "**overall**" in table and all(o in table for o in per_object)


def test_split_and_limit(run_dir: dict[str, Path]) -> None:
    root = run_dir["root"]
    out = root / "val-only"
    argv = ["--artifact", str(root / "artifact"), "--scenes", str(root / "scenes"), "--out", str(out)]
    assert ev.main([*argv, "--split", "val", "--limit", "1", "--no-png", "--model-loader", LINEAR_LOADER]) == 0
    report = json.loads((out / "report.json").read_text())
    assert len(report["scenes"]) == 1 and report["scenes"][0]["split"] == "val"
    assert not list(out.glob("*.png"))
    one = json.loads((run_dir["out"] / "report.json").read_text())["scenes"][0]["object"]
    assert ev.main([*argv, "--objects", one, "--no-png", "--model-loader", LINEAR_LOADER]) == 0
    assert {r["object"] for r in json.loads((out / "report.json").read_text())["scenes"]} == {one}


def test_the_motion_intent_weight_reaches_the_report(run_dir: dict[str, Path]) -> None:
    root = run_dir["root"]
    out = root / "intent"
    argv = ["--artifact", str(root / "artifact"), "--scenes", str(root / "scenes"), "--out", str(out), "--no-png"]
    assert ev.main([*argv, "--motion-intent", "4", "--model-loader", LINEAR_LOADER]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["retrieval"]["motion_intent"] == 4.0
    plain = json.loads((run_dir["out"] / "report.json").read_text())
    assert plain["retrieval"]["motion_intent"] == 0.0
    with pytest.raises(SystemExit, match="--motion-intent"):
        ev.main([*argv, "--motion-intent", "-1"])


def test_fit_grasp_scores_the_fitted_trajectory(run_dir: dict[str, Path]) -> None:
    """--fit-grasp: every step says what the fit changed; a step it left alone keeps the plain run's trajectory; the
    flag reaches the report, and a merge refuses to mix it with a run without it."""
    root = run_dir["root"]
    out = root / "fit"
    argv = ["--artifact", str(root / "artifact"), "--scenes", str(root / "scenes"), "--no-png"]
    assert ev.main([*argv, "--out", str(out), "--fit-grasp", "--model-loader", LINEAR_LOADER]) == 0
    fit, plain = (json.loads((d / "report.json").read_text()) for d in (out, run_dir["out"]))
    assert fit["retrieval"]["fit_grasp"] is True and plain["retrieval"]["fit_grasp"] is False
    pairs = [
        (a, b)
        for ra, rb in zip(fit["scenes"], plain["scenes"], strict=True)
        for a, b in zip(ra["instructions"], rb["instructions"], strict=True)
        if a["chosen_candidate"] is not None
    ]
    assert pairs
    for a, b in pairs:
        assert b["grasp_fit"] is None and set(a["grasp_fit"]) == {"turn_aligned", "twist_deg", "lowered_m"}
        assert a["retrieved"] == b["retrieved"]  # the same answer, only fitted
        same = [w["position"] for w in a["trajectory_scene"]] == [w["position"] for w in b["trajectory_scene"]]
        assert same == (not a["grasp_fit"]["turn_aligned"] and a["grasp_fit"]["lowered_m"] == 0)
    with pytest.raises(SystemExit, match="different retrieval settings"):
        ev.main(["--merge", str(out), str(run_dir["out"]), "--out", str(root / "mixed")])


def test_bad_input_is_refused(run_dir: dict[str, Path], tmp_path: Path) -> None:
    root = run_dir["root"]
    with pytest.raises(FileNotFoundError, match="not a scene set"):
        ev.main(["--scenes", str(tmp_path), "--artifact", str(root / "artifact"), "--out", str(tmp_path / "o")])
    with pytest.raises(SystemExit, match="no scenes of"):
        ev.main(["--scenes", str(root / "scenes"), "--objects", "nothing", "--artifact", str(root / "artifact")])
    with pytest.raises(SystemExit, match="--limit"):
        ev.main(["--scenes", str(root / "scenes"), "--limit", "0", "--out", str(tmp_path / "o")])


def test_dme_command_runs_it_in_its_own_process(run_dir: dict[str, Path]) -> None:
    root = run_dir["root"]
    out = root / "via-dme"
    argv = ["--artifact", str(root / "artifact"), "--scenes", str(root / "scenes"), "--out", str(out)]
    cmd = [sys.executable, "-m", "dme.cli", "evaluate-scenes", *argv, "--limit", "1", "--no-png"]
    proc = subprocess.run(
        [*cmd, "--model-loader", LINEAR_LOADER], capture_output=True, text=True, timeout=300, cwd=REPO
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "[1/1]" in proc.stdout and "**overall**" in proc.stdout
    assert len(json.loads((out / "report.json").read_text())["scenes"]) == 1


def test_merge_of_split_runs_equals_the_whole(run_dir: dict[str, Path]) -> None:
    root = run_dir["root"]
    base = ["--artifact", str(root / "artifact"), "--scenes", str(root / "scenes"), "--model-loader", LINEAR_LOADER]
    for split in ("val", "test"):
        assert ev.main([*base, "--split", split, "--no-png", "--out", str(root / f"split-{split}")]) == 0
    merged = root / "merged"
    assert ev.main(["--merge", str(root / "split-val"), str(root / "split-test"), "--out", str(merged)]) == 0
    whole = json.loads((run_dir["out"] / "report.json").read_text())["summary"]
    got = json.loads((merged / "report.json").read_text())["summary"]
    for key in ("per_object", "per_split"):
        assert set(got[key]) == set(whole[key])
    for m in (*ev.METRICS, "instructions", "scenes", "candidates_per_scene"):
        assert got["overall"][m] == whole["overall"][m]
    assert got["motion_confusion"] == whole["motion_confusion"]
    with pytest.raises(SystemExit, match="more than one report"):
        ev.main(["--merge", str(root / "split-val"), str(root / "split-val"), "--out", str(root / "dup")])
