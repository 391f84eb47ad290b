"""Choose the ranking constants on training objects only: leave-objects-out within the training split.

    from dme.segmentation.tuning import tune_ranking_config
    cfg, info = tune_ranking_config(ds, train_objects, segmentations)   # segmentations: segment_scenes(...)
    db = build_segment_database(ds, train_objects, cfg, segmentations=segmentations)
    # or in one go: build_segment_database(..., tune=tune_ranking_config)

The paper does not give k_p, k_l, β or the feature weighting. Here they are chosen where the database is built,
from its own training objects: the objects are split into groups (the dataset's folds restricted to them when that
gives ≥ 2 groups, else dealt round-robin into ``n_groups``); each group in turn is ranked against a database of the
other groups, and a pair counts as a success when its top candidate has IoU ≥ 0.5 with its part.

* stage 1: every combination of ``k_p`` × ``beta`` × ``feat_power`` × ``lang_weight`` of the :class:`TuningGrid`
  (ψ_pc is linear in β, so each k_p needs one nearest-segment pass per pair);
* stage 2: ``spatial_weight`` × ``spatial_ratio`` (the location words) for the stage-1 winner.

Both stages score with the base configuration's overlap support (``overlap_support``, applied last).

Ties keep the earlier grid entry; the grids list the base configuration's values first. The result is a copy of
the base :class:`~.ranking_config.RankingConfig` with the chosen values and ``info`` (successes per entry, groups,
pairs).

Run the tests: ``pytest tests/segmentation/test_tuning.py``.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from tqdm import tqdm

from dme.data.dataset import Dataset
from dme.segmentation.grid_features import candidate_grids, segment_grid, sparse_grids
from dme.segmentation.ranking_config import RankingConfig
from dme.segmentation.scenes import SceneSegmentation, part_index
from dme.segmentation.scoring import candidate_overlaps, extent_scaled, needs_extents, overlap_support
from dme.segmentation.size import extents_of
from dme.segmentation.spatial import spatial_preference
from dme.segmentation.training_segments import (
    TrainingSegments,
    collect_training_segments,
    database_from_training_segments,
)


@dataclass(frozen=True)
class TuningGrid:
    k_p: tuple[int, ...] = (5, 12)
    beta: tuple[float, ...] = (8.0, 4.0, 16.0)
    feat_power: tuple[float, ...] = (1.0, 0.5, 0.0)
    lang_weight: tuple[float, ...] = (1.0, 2.0, 4.0, 0.5)
    spatial_weight: tuple[float, ...] = (0.0, 0.5, 0.75, 0.9, 1.0)
    spatial_ratio: tuple[float, ...] = (0.3, 0.2, 0.5)
    min_pairs: int = 20  # fewer held-out pairs than this over all groups: keep the base configuration


def _groups(ds: Dataset, objects: list[str], n_groups: int) -> list[set[str]]:
    by_fold: dict[int, set[str]] = {}
    for o in objects:
        if o in ds.folds:
            by_fold.setdefault(ds.folds[o], set()).add(o)
    if len(by_fold) >= 2:
        return [by_fold[f] for f in sorted(by_fold)]
    return [set(objects[i::n_groups]) for i in range(n_groups) if objects[i::n_groups]]


@dataclass(eq=False)
class _PairTerms:
    parts: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]  # k_p → (A, B, C) of ψ_pc
    psi_lang: np.ndarray
    log_feat: np.ndarray
    ok: np.ndarray  # (C,) bool: IoU ≥ 0.5 with the pair's part
    centroids: np.ndarray
    origin: np.ndarray
    target: np.ndarray
    tokens: tuple[str, ...]
    overlaps: np.ndarray  # (C, C) candidate IoUs (:func:`.scoring.candidate_overlaps`)

    def score(self, k_p: int, beta: float, nm: float, feat_power: float, lang_weight: float) -> np.ndarray:
        a, b, c = self.parts[k_p]
        return np.exp(feat_power * self.log_feat) * (a + beta * b + nm * c + lang_weight * self.psi_lang)

    def supported(self, s: np.ndarray, c: RankingConfig) -> np.ndarray:
        """``s`` with the overlap support of ``c`` (applied last, as in :func:`.scoring.score_candidates`)."""
        return s + overlap_support(s, self.overlaps, c) if c.overlap_support > 0 and len(s) > 1 else s


def _successes(terms: list[_PairTerms], c: RankingConfig) -> int:
    """Pairs whose top candidate under ``c`` (without the location words) is right."""
    args = (c.k_p, c.beta, c.non_manipulable_value, c.feat_power, c.lang_weight)
    return sum(bool(t.ok[int(np.argmax(t.supported(t.score(*args), c)))]) for t in terms)


def tune_ranking_config(
    ds: Dataset,
    objects: Iterable[str],
    segmentations: dict[str, SceneSegmentation],
    base: RankingConfig | None = None,
    grid: TuningGrid | None = None,
    n_groups: int = 4,
    training_segments: TrainingSegments | None = None,
    progress: bool = True,
) -> tuple[RankingConfig, dict[str, Any]]:
    """The ranking configuration with the most leave-group-out successes on ``objects`` (see the module docstring)."""
    cfg0 = base or RankingConfig()
    gr = grid or TuningGrid()
    objs = sorted(set(objects))
    segs = segmentations
    ts = training_segments or collect_training_segments(ds, objs, cfg0, segs, progress=progress)
    all_grids = sparse_grids([segment_grid(p) for p in ts.points])
    feats_of = dict(zip(ts.feature_objects, ts.feats, strict=True))
    groups = _groups(ds, objs, n_groups)
    cand_grids = {o: candidate_grids(segs[o].candidates) for o in objs if o in segs and segs[o].candidates}
    terms: list[_PairTerms] = []
    for held in tqdm(groups, desc="tuning ranking", disable=not progress, leave=False):
        train = [o for o in objs if o not in held]
        db = database_from_training_segments(ts, cfg0, train, all_grids)
        if len(db) == 0 or db.instruction_segment.size == 0:
            continue
        for oid in sorted(held):
            if oid not in cand_grids:
                continue
            ss = segs[oid]
            ext = extents_of([c.points for c in ss.candidates]) if needs_extents(db) else None
            g = extent_scaled(db.grid_similarities(cand_grids[oid]), ss.candidates, db, ext)
            log_feat = np.log(np.maximum(db.psi_feat(feats_of[oid]), 1e-300))
            cents = np.stack([np.asarray(c.points, np.float64).mean(axis=0) for c in ss.candidates])
            origin = np.asarray(ss.scene.sensor_origin, np.float64)
            target = np.asarray(ss.scene.points, np.float64).mean(axis=0)
            overlaps = candidate_overlaps(ss.candidates) if cfg0.overlap_support > 0 else np.zeros((0, 0))
            for p in ds.pairs_of_objects({oid}):
                k = part_index(ss.scene, p)
                if k < 0:
                    continue
                lsim = db.language_similarities(p.instruction.tokens)
                seg_l = db.segment_language(lsim)
                parts = {kp: db.psi_pc_parts(g, seg_l, kp) for kp in gr.k_p}
                terms.append(
                    _PairTerms(
                        parts, db.psi_lang_from(g, lsim, cfg0.k_l), log_feat, ss.iou[:, k] >= 0.5, cents, origin,
                        target, tuple(p.instruction.tokens), overlaps,
                    )
                )  # fmt: skip
    info: dict[str, Any] = {"groups": len(groups), "pairs": len(terms)}
    if len(terms) < gr.min_pairs:
        info["kept_base"] = True
        return cfg0, info
    stage1 = list(itertools.product(gr.k_p, gr.beta, gr.feat_power, gr.lang_weight))
    wins1 = np.zeros(len(stage1), np.int64)
    for i, (kp, beta, fp, lw) in enumerate(stage1):
        wins1[i] = sum(
            bool(t.ok[int(np.argmax(t.supported(t.score(kp, beta, cfg0.non_manipulable_value, fp, lw), cfg0)))])
            for t in terms
        )
    kp, beta, fp, lw = stage1[int(np.argmax(wins1))]
    cfg1 = replace(cfg0, k_p=kp, beta=beta, feat_power=fp, lang_weight=lw)
    stage2 = [(0.0, cfg0.spatial_ratio)] + [
        (w, r) for w, r in itertools.product(gr.spatial_weight, gr.spatial_ratio) if w > 0
    ]
    scores = [t.score(kp, beta, cfg0.non_manipulable_value, fp, lw) for t in terms]
    wins2 = np.zeros(len(stage2), np.int64)
    for j, (w, r) in enumerate(stage2):
        c = replace(cfg1, spatial_weight=w, spatial_ratio=r)
        for t, s in zip(terms, scores, strict=True):
            m = spatial_preference(t.centroids, s, t.tokens, t.origin, t.target, c) if w > 0 else 1.0
            wins2[j] += bool(t.ok[int(np.argmax(t.supported(s * m, c)))])
    w, r = stage2[int(np.argmax(wins2))]
    out = replace(cfg1, spatial_weight=w, spatial_ratio=r)
    info.update(
        stage1={str(k): int(v) for k, v in zip(stage1, wins1, strict=True)},
        stage2={str(k): int(v) for k, v in zip(stage2, wins2, strict=True)},
        base_successes=_successes(terms, cfg0) if cfg0.k_p in gr.k_p else None,
        chosen_successes=int(wins2.max()),
        chosen={"k_p": kp, "beta": beta, "feat_power": fp, "lang_weight": lw, "spatial_weight": w, "spatial_ratio": r},
    )
    return out, info
