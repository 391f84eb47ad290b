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
* identical parts (another part of the same category on the object, e.g. a left and a right handle) can only be
  told apart by the paper's optional pointed 3D point: ``pointing_sigma`` simulates it for those pairs;
* manual success — the same with :func:`~.scoring.choose_parts_for_manual` over each manual's steps;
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
from pathlib import Path
from typing import Any

import numpy as np

from dme.data.dataset import Dataset
from dme.data.types import Pair, Part, Trajectory
from dme.segmentation.candidates import SegmentationConfig
from dme.segmentation.grid_features import candidate_grids
from dme.segmentation.ranking_config import RankingConfig
from dme.segmentation.scene_features import candidate_features
from dme.segmentation.scenes import SceneSegmentation, part_index, segment_scenes
from dme.segmentation.scoring import choose_parts_for_manual, score_candidates
from dme.segmentation.training_segments import build_segment_database
from dme.segmentation.tuning import tune_ranking_config

PAPER_ROBOT = {"segmentation": 83.3, "inference": 91.1, "execution": 86.4}
DTW_MT_THRESHOLD = 10.0
Predict = Callable[[Pair, Part, np.ndarray], Trajectory]  # (pair, candidate part, its point indices in the scene)


def _pct(k: int, n: int) -> float | None:
    return round(100.0 * k / n, 1) if n else None


def _split_rows(
    ds: Dataset,
    held_out: set[str],
    segs: dict[str, SceneSegmentation],
    rank_config: RankingConfig,
    predict: Predict | None,
    progress: bool,
    pointing_sigma: float | None = None,
    seed: int = 0,
    tune: bool = False,
    configs_out: list[dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    train = [o for o in ds.objects if o not in held_out]
    rng = np.random.default_rng(seed)
    tuner = tune_ranking_config if tune else None
    db = build_segment_database(ds, train, rank_config, segmentations=segs, progress=progress, tune=tuner)
    if configs_out is not None:
        configs_out.append(asdict(db.config))
    rows: list[dict[str, Any]] = []
    pointed_of: dict[int, np.ndarray | None] = {}  # simulated pointing (identical parts only)
    identical: dict[int, bool] = {}
    for oid in sorted(held_out):
        if oid not in segs:
            continue
        scene = segs[oid].scene
        for p in ds.pairs_of_objects({oid}):
            k = part_index(scene, p)
            same = [
                q
                for q in ds.pairs_of_objects({oid})
                if q.part_name != p.part_name and q.part is not None and p.part is not None
                and q.part.category == p.part.category
            ]  # fmt: skip
            identical[p.pair_id] = bool(same)
            pointed_of[p.pair_id] = None
            if pointing_sigma is not None and same and k >= 0:  # the user points at the part (paper: identical parts)
                pointed_of[p.pair_id] = scene.points[scene.labels == k].mean(axis=0) + rng.normal(
                    0.0, pointing_sigma, 3
                )
    step_ok: dict[int, bool] = {}
    for m in ds.manuals:  # manual-level choice: one candidate per step
        if m.object_id not in held_out or m.object_id not in segs:
            continue
        ss = segs[m.object_id]
        steps = [ds.pair_by_id[s] for s in m.steps]
        chosen = choose_parts_for_manual(
            ss.scene.points,
            ss.candidates,
            [p.instruction.tokens for p in steps],
            db,
            ss.scene.sensor_origin,
            [pointed_of.get(p.pair_id) for p in steps],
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
            pointed = pointed_of.get(p.pair_id)
            row["identical_parts"] = identical.get(p.pair_id, False)
            if ss.candidates:
                terms = score_candidates(
                    scene.points, ss.candidates, p.instruction.tokens, db, scene.sensor_origin, pointed, grids, feats
                )
                top = int(np.argmax(terms.score))
                row["chosen_iou"] = float(ss.iou[top, k])
                for name, v in _ablation_scores(terms).items():  # each term alone, and ψ without the spatial words
                    row[f"ranking_{name}"] = bool(ss.iou[int(np.argmax(v)), k] >= 0.5)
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
                traj = predict(p, part, np.asarray(cand.indices))
                in_true = transform(traj, invert_transform(p.part.frame) @ cand.frame)
                expert = ds.demos[ds.expert_of[p.pair_id]].trajectory
                row["dtw_mt"] = float(dtw_mt(in_true, expert))
                row["trajectory"] = row["dtw_mt"] < DTW_MT_THRESHOLD
            rows.append(row)
    return rows


ABLATIONS = ("psi_pc", "psi_lang", "psi_feat", "pc_plus_lang", "no_spatial")


def _ablation_scores(terms: Any) -> dict[str, np.ndarray]:
    """Per-term ablation of ψ (rows of :class:`~.scoring.RankingTerms`): each term alone, ψ_pc + ψ_lang without
    ψ_feat, and the full ψ without the spatial-word multiplier (pointing, when simulated, stays in the last two)."""
    spatial = terms.spatial if terms.spatial is not None else np.ones_like(terms.score)
    return {
        "psi_pc": terms.psi_pc,
        "psi_lang": terms.psi_lang,
        "psi_feat": terms.psi_feat,
        "pc_plus_lang": (terms.psi_pc + terms.psi_lang) * terms.pointing,
        "no_spatial": terms.score / np.where(spatial > 0, spatial, 1.0),
    }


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
        "ablation_given_segmentation": {
            a: _pct(sum(bool(r.get(f"ranking_{a}")) for r in rows if r["segmentation"]), seg) for a in ABLATIONS
        },
        "ranking_given_segmentation_identical_parts": _pct(
            sum(r["ranking"] for r in rows if r["segmentation"] and r["identical_parts"]),
            sum(1 for r in rows if r["segmentation"] and r["identical_parts"]),
        ),
        "ranking_given_segmentation_other_parts": _pct(
            sum(r["ranking"] for r in rows if r["segmentation"] and not r["identical_parts"]),
            sum(1 for r in rows if r["segmentation"] and not r["identical_parts"]),
        ),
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
    pointing_sigma: float | None = None,
    segmentations: dict[str, SceneSegmentation] | None = None,
    tune: bool = False,
) -> dict[str, Any]:
    """Table II on labelled scenes (see the module docstring).

    ``held_out``: one split; else ``folds`` (default: all of ``ds``'s folds), each held out in turn.
    ``predict(pair, candidate_part) -> Trajectory`` (candidate frame) enables the trajectory column.
    ``pointing_sigma`` (m): for pairs whose object has another part of the same category, simulate the paper's
    pointed 3D point as the true part's centroid plus Gaussian noise. ``segmentations``: reuse
    :func:`segment_scenes` output. ``tune``: each split's ranking constants are chosen by leave-objects-out on its
    training objects (:func:`~.tuning.tune_ranking_config`); the chosen configurations are in ``split_configs``.
    """
    rcfg = rank_config or RankingConfig()
    scfg = seg_config or SegmentationConfig()
    if held_out is not None:
        splits = [set(held_out)]
    else:
        splits = [ds.fold_objects(f) for f in (folds if folds is not None else ds.fold_numbers)]
    needed = sorted(o for o in ds.objects if o in ds.scenes)
    t0 = time.perf_counter()
    segs = segmentations if segmentations is not None else segment_scenes(ds, needed, scfg, progress)
    seg_time = (time.perf_counter() - t0) / max(len(segs), 1) if segmentations is None else None
    rows: list[dict[str, Any]] = []
    split_configs: list[dict[str, Any]] = []
    for split in splits:
        rows += _split_rows(ds, split, segs, rcfg, predict, progress, pointing_sigma, tune=tune,
                            configs_out=split_configs)  # fmt: skip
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
        "segmentation_seconds_per_scene": None if seg_time is None else round(seg_time, 3),
        "splits": len(splits),
        "pointing_sigma": pointing_sigma,
        "identical_part_pairs": sum(bool(r["identical_parts"]) for r in rows),
        "paper_robot": PAPER_ROBOT,
        "segmentation_config": asdict(scfg),
        "ranking_config": asdict(rcfg),
        "tuned": tune,
        "split_configs": split_configs,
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


def ablation_markdown(report: dict[str, Any]) -> str:
    """Ranking given segmentation (%) with each term of ψ alone, per kind and overall."""
    head = "| kind | full ψ | " + " | ".join(ABLATIONS) + " |"
    lines = [head, "|" + "---|" * (len(ABLATIONS) + 2)]
    items = [*report["per_kind"].items(), ("**all**", report["overall"])]
    for kind, s in items:
        a = s["ablation_given_segmentation"]
        lines.append(
            f"| {kind} | {s['ranking_given_segmentation']} | "
            + " | ".join("–" if a[k] is None else str(a[k]) for k in ABLATIONS)
            + " |"
        )
    return "\n".join(lines)


def model_predictor(model: Any, ds: Dataset, train_objects: Iterable[str]) -> Predict:
    """``predict(pair, candidate_part)`` from a loaded DME checkpoint (``dme.model.checkpoint.LoadedModel``).

    The pool is the crowd demonstrations of the training objects' pairs, embedded once; a candidate's input is built
    as in training (``LoadedModel.pair_inputs`` with the scene's other points and the sensor in the candidate's
    frame — the candidate's own points, given by their scene indices, are left out of the context), and the pool
    trajectory with the highest similarity is returned, as a trajectory in the candidate frame.
    """
    from dme.grids import to_part_frame

    train = set(train_objects)
    pool = [i for i, d in enumerate(ds.demos) if not d.expert and ds.pair_by_id[d.pair_id].object_id in train]
    if not pool:
        raise ValueError("model_predictor: no training demonstrations")
    trajs = [ds.demos[i].trajectory for i in pool]
    emb_t = model.embed_trajectories(model.trajectory_inputs(trajs))
    use_scene = bool(getattr(model.config.train, "use_scene", False))

    def predict(pair: Pair, part: Part, indices: np.ndarray) -> Trajectory:
        scene = ds.scenes.get(pair.object_id)
        kw: dict[str, Any] = {}
        if use_scene and scene is not None:
            others = np.ones(len(scene.points), bool)
            others[indices] = False  # as in training: the context is the scene's *other* points
            kw["scene_points"] = to_part_frame(scene.points[others], part.frame)
            kw["sensor_origin"] = to_part_frame(scene.sensor_origin[None], part.frame)[0]
        pc, bow = model.pair_inputs(points=part.points, tokens=pair.instruction.tokens, **kw)
        z = model.embed_pairs(pc, bow)
        return trajs[int(np.argmax(emb_t @ z[0]))]

    return predict


def fold_predictors(ds: Dataset, folds: Sequence[int], seed: int = 0, method: str = "dme") -> Predict:
    """One DME model per fold, trained on that fold's training side (as in Table I), dispatched by object."""
    from dme.evaluation.protocol import ProtocolConfig, make_splits
    from dme.model.checkpoint import LoadedModel
    from dme.model.method import make_method

    by_object: dict[str, Predict] = {}
    for split in make_splits(ds, ProtocolConfig(seed=seed, folds=tuple(folds))):
        m = make_method(method, seed=seed)
        m.fit(split)
        t = m.trained
        assert t is not None
        loaded = LoadedModel(network=t.network, config=t.config, vocab=t.vocab, norm=t.norm, meta={}, path=Path("."))
        predict = model_predictor(loaded, ds, split.train_objects)
        by_object.update(dict.fromkeys(split.test_objects, predict))
    return lambda pair, part, indices: by_object[pair.object_id](pair, part, indices)
