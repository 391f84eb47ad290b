"""Table II on synthetic scenes: from a raw scene to the right part (and, with a model, to a good trajectory).

    from dme.segmentation.evaluate import segmentation_report, report_markdown
    report = segmentation_report(ds)                      # 5-fold: each fold's objects held out in turn
    report = segmentation_report(ds, held_out={"obj001"})  # one split: train on every other object
    print(report_markdown(report))

Per held-out pair (a part + instruction whose object has a labelled scene):

* segmentation success — some candidate has IoU ≥ 0.5 with the true part;
* ranking success — the top-ranked candidate for the pair's instruction has IoU ≥ 0.5 with the true part
  (reported over all pairs, and given segmentation success: the paper's robot rates are conditional, stage by
  stage — 83.3% segmentation, 91.1% inference, 86.4% execution, 39/60 end to end);
* manual success — the same with :func:`~.ranking.choose_parts_for_manual` over each manual's steps;
* trajectory accuracy (when ``predict`` is given) — the trajectory predicted for the chosen candidate (in the
  candidate's frame) is mapped into the true part's frame (``T_part⁻¹ · T_cand``) and compared with the pair's
  expert demonstration: DTW-MT < 10.

The ranking database of each split is built from its training objects only.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np

from dme.data.dataset import Dataset
from dme.data.types import Pair, Part, Trajectory
from dme.segmentation.candidates import SegmentationConfig
from dme.segmentation.ranking import (
    RankingConfig,
    build_segment_database,
    candidate_features,
    candidate_grids,
    choose_parts_for_manual,
    score_candidates,
)
from dme.segmentation.scenes import SceneSegmentation, part_index, segment_scenes

PAPER_ROBOT = {"segmentation": 83.3, "inference": 91.1, "execution": 86.4}
DTW_MT_THRESHOLD = 10.0
Predict = Callable[[Pair, Part], Trajectory]


def _pct(k: int, n: int) -> float | None:
    return round(100.0 * k / n, 1) if n else None


def _split_rows(
    ds: Dataset,
    held_out: set[str],
    segs: dict[str, SceneSegmentation],
    rank_config: RankingConfig,
    predict: Predict | None,
    progress: bool,
) -> list[dict[str, Any]]:
    train = [o for o in ds.objects if o not in held_out]
    db = build_segment_database(ds, train, rank_config, segmentations=segs, progress=progress)
    rows: list[dict[str, Any]] = []
    step_ok: dict[int, bool] = {}
    for m in ds.manuals:  # manual-level choice: one candidate per step
        if m.object_id not in held_out or m.object_id not in segs:
            continue
        ss = segs[m.object_id]
        steps = [ds.pair_by_id[s] for s in m.steps]
        chosen = choose_parts_for_manual(
            ss.scene.points, ss.candidates, [p.instruction.tokens for p in steps], db, ss.scene.sensor_origin
        )
        for p, (c, _) in zip(steps, chosen, strict=True):
            k = part_index(ss.scene, p)
            step_ok[p.pair_id] = step_ok.get(p.pair_id, True) and c >= 0 and k >= 0 and ss.iou[c, k] >= 0.5
    for oid in sorted(held_out):
        if oid not in segs:
            continue
        ss = segs[oid]
        scene = ss.scene
        grids = candidate_grids(ss.candidates) if ss.candidates else None
        feats = candidate_features(scene.points, ss.candidates, scene.sensor_origin)
        for p in ds.pairs_of_objects({oid}):
            k = part_index(scene, p)
            if k < 0:
                continue
            row: dict[str, Any] = {"pair_id": p.pair_id, "object_id": oid, "kind": scene.kind or "?"}
            row["category"] = p.part.category if p.part is not None else None
            _best_c, best_iou = ss.best_for_part(k)
            row["best_iou"] = best_iou
            row["segmentation"] = best_iou >= 0.5
            if ss.candidates:
                terms = score_candidates(
                    scene.points, ss.candidates, p.instruction.tokens, db, scene.sensor_origin, None, grids, feats
                )
                top = int(np.argmax(terms.score))
                row["chosen_iou"] = float(ss.iou[top, k])
            else:
                top, row["chosen_iou"] = -1, 0.0
            row["ranking"] = row["chosen_iou"] >= 0.5
            row["manual"] = step_ok.get(p.pair_id)
            row["trajectory"] = None
            if predict is not None and top >= 0 and p.part is not None and p.pair_id in ds.expert_of:
                from dme.dtw_mt import dtw_mt
                from dme.trajectory import invert_transform, transform

                cand = ss.candidates[top]
                part = Part(f"{p.part_name}@cand{top}", cand.part_points(), cand.frame, category=None)
                traj = predict(p, part)
                in_true = transform(traj, invert_transform(p.part.frame) @ cand.frame)
                expert = ds.demos[ds.expert_of[p.pair_id]].trajectory
                row["dtw_mt"] = float(dtw_mt(in_true, expert))
                row["trajectory"] = row["dtw_mt"] < DTW_MT_THRESHOLD
            rows.append(row)
    return rows


def _summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    seg = sum(r["segmentation"] for r in rows)
    rank = sum(r["ranking"] for r in rows)
    rank_given = sum(r["ranking"] for r in rows if r["segmentation"])
    manual = [r["manual"] for r in rows if r["manual"] is not None]
    traj = [r["trajectory"] for r in rows if r["trajectory"] is not None]
    return {
        "pairs": n,
        "segmentation": _pct(seg, n),
        "ranking": _pct(rank, n),
        "ranking_given_segmentation": _pct(rank_given, seg),
        "manual_ranking": _pct(sum(manual), len(manual)),
        "trajectory": _pct(sum(traj), len(traj)),
        "trajectory_given_ranking": _pct(
            sum(bool(r["trajectory"]) for r in rows if r["ranking"] and r["trajectory"] is not None),
            sum(1 for r in rows if r["ranking"] and r["trajectory"] is not None),
        ),
    }


def segmentation_report(
    ds: Dataset,
    held_out: Iterable[str] | None = None,
    folds: Sequence[int] | None = None,
    seg_config: SegmentationConfig | None = None,
    rank_config: RankingConfig | None = None,
    predict: Predict | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Table II on labelled scenes (see the module docstring). ``held_out``: one split; else ``folds`` (default:
    all of ``ds``'s folds), each held out in turn. ``predict(pair, candidate_part) -> Trajectory`` (candidate
    frame) enables the trajectory column."""
    rcfg = rank_config or RankingConfig()
    scfg = seg_config or SegmentationConfig()
    if held_out is not None:
        splits = [set(held_out)]
    else:
        splits = [ds.fold_objects(f) for f in (folds if folds is not None else ds.fold_numbers)]
    needed = sorted(o for o in ds.objects if o in ds.scenes)
    t0 = time.perf_counter()
    segs = segment_scenes(ds, needed, scfg, progress)
    seg_time = (time.perf_counter() - t0) / max(len(segs), 1)
    rows: list[dict[str, Any]] = []
    for split in splits:
        rows += _split_rows(ds, split, segs, rcfg, predict, progress)
    by_kind: dict[str, list[dict[str, Any]]] = defaultdict(list)
    by_category: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        by_kind[r["kind"]].append(r)
        by_category[str(r["category"])].append(r)
    return {
        "overall": _summary(rows),
        "per_kind": {k: _summary(v) for k, v in sorted(by_kind.items())},
        "per_category": {k: _summary(v) for k, v in sorted(by_category.items())},
        "candidates_per_scene": round(float(np.mean([len(s.candidates) for s in segs.values()])), 1) if segs else 0,
        "segmentation_seconds_per_scene": round(seg_time, 3),
        "splits": len(splits),
        "paper_robot": PAPER_ROBOT,
        "segmentation_config": asdict(scfg),
        "ranking_config": asdict(rcfg),
        "rows": rows,
    }


def report_markdown(report: dict[str, Any]) -> str:
    """Table II as Markdown: one row per appliance kind and the average."""
    cols = ["pairs", "segmentation", "ranking_given_segmentation", "ranking", "manual_ranking", "trajectory"]
    head = "| kind | " + " | ".join(cols) + " |"
    lines = [head, "|" + "---|" * (len(cols) + 1)]

    def fmt(v: Any) -> str:
        return "–" if v is None else str(v)

    for kind, s in report["per_kind"].items():
        lines.append(f"| {kind} | " + " | ".join(fmt(s[c]) for c in cols) + " |")
    s = report["overall"]
    lines.append("| **all** | " + " | ".join(f"**{fmt(s[c])}**" for c in cols) + " |")
    p = report["paper_robot"]
    lines.append(f"| paper (PR2, 3 objects) | 60 trials | {p['segmentation']} | {p['inference']} | – | – | – |")
    return "\n".join(lines)
