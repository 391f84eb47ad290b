"""Segment ranking (docs/method.md §3 "Segment ranking"): which candidate is the part an instruction is about.

    from dme.segmentation.scoring import rank_candidates
    ranked = rank_candidates(scene.points, result.candidates, tokenize("pull the lever"), db, scene.sensor_origin)

Score of candidate c for instruction l:  ψ(c, l) = ψ_feat(c)^a · (ψ_pc(c, l) + w · ψ_lang(c, l)) · s(c, l); the paper's
form has a = w = 1 and no s (``PAPER_RANKING``); a = ``feat_power``, w = ``lang_weight``, and s, the location-word
multiplier, are ours (below).

* ψ_pc: mean over the ``k_p`` training segments most similar to c (cosine of occupancy grids) of
  ``sim_grid + β · sim_lang(best instruction of that segment, l)``; a non-manipulable segment (a candidate of a
  training scene that is no part) contributes the set value ``non_manipulable_value`` instead.
* ψ_lang: over the ``k_l`` training instructions most similar to l, the grid cosine between their
  (expert/labelled) segment and c, averaged with the language similarities as weights (our choice: an unweighted
  mean lets the k_l-th, barely related instruction count as much as an identical one).
* ψ_feat = sigmoid(wᵀφ(c)), φ = [facing the sensor (cos of the angle between the body normal and the line to the
  sensor), on the object's front (that angle < 45°), reach from an imaginary 170 cm person (distance to a
  shoulder 0.2 m below the sensor), distance from the central view ray, 1]; w is fitted by logistic regression on
  the candidates of training scenes (IoU ≥ 0.5 with a labelled part = positive).
* an optional pointed 3D point multiplies ψ by exp(−d²/(2σ²)), d = distance of the candidate to it (separates
  identical parts; a fixed kernel since training scenes have no pointing).
* s (:func:`.spatial.spatial_preference`, ours): instructions often say which of several identical parts ("the left
  handle", "the top knob": 118 of the 244 synthetic and 47 of the 246 real-pack instructions have left / right /
  top / bottom / middle); the candidates within ``spatial_ratio`` of the best ψ are ordered along the user's right
  (from the view direction) or up, and scaled by 1 − λ + λ·(position preference). Without such words, or when a
  pointed point is given (it says where more precisely; ordering the overlapping candidates of the pointed part by
  position only picks sub-segments: with simulated pointing the words lower ranking given segmentation), s = 1.
* face size (ours; ``face_size_power`` > 0, :func:`face_size_preference`): an instruction that names a face and no
  location ("open the fridge door") is taken to mean the biggest face: the face candidates' ψ is scaled by
  (area / the largest one's)^``face_size_power``; with location words ("the top drawer") or a pointed point the
  faces compete on position instead.
* size (:mod:`.size`, ours; ``size_sigma`` > 0): every grid cosine is multiplied by the size similarity of the
  candidate's principal extents to the segment's, so a housing or a door does not match a button's grid.
* shape (:mod:`.size`, ours; ``shape_sigma`` > 0): the grid cosines of the feature (non-panel) candidates are
  multiplied by the shape similarity of their extent ratios to the segment's, whatever the size: a knob (as deep as
  it is wide) then matches the training knobs rather than a thin sliver at the edge of a face, whose occupancy grid
  can look like a small knob's. Panels keep their cosines (the database holds no faces to compare them with; a
  face is chosen by its size and position).
* overlap support (ours; ``overlap_support`` = α > 0, :func:`candidate_overlaps`): last, each candidate's score is
  multiplied by 1 + α · Σ_d IoU(c, d) · score(d) / max score over the other candidates d. The segmentation finds a
  real part several times (Difference-of-Normals scales, panels, seams) and a sliver or a noise cluster once; a
  part's candidates so support each other, among the scores that already include the location words (applied
  before them, the support of a drawer's neighbours outweighed "the middle drawer" in an offline check of the val
  candidates). A surface that is no part but is found at several scales gains too; the other terms must keep it
  below the part.
* a face and what it holds (ours; ``face_cluster_gain`` = g > 0, :func:`face_holdings`): a Difference-of-Normals
  cluster that holds a panel candidate (``FACE_HOLD_SHARE`` of the panel's points, at most ``FACE_HOLD_RATIO`` times
  as many points) is that face with what stands out of it or around it — an open drawer's front with its box, a
  door with its handle — the whole part a joint moves, where the panel is only its front. For words that name a face
  the kind term scores every cluster 0; such a cluster then scores as the best face it holds times g (after every
  other term, when that is more), g > 1 preferring the whole part to its front. Chosen so, it keeps the face's
  frame (:func:`framed_as_held_face`; the callers that map a trajectory onto it apply it).
* the constants (k_p, β, a, w, λ, ratio) are not in the paper; ``build_segment_database(..., tune=tune_ranking_config)``
  chooses them by leave-objects-out on the training objects (:mod:`.tuning`); the defaults are the paper-like
  k_p = k_l = 5, β = 8, a = w = 1 with λ = 0.9, ratio = 0.3 (the value every split's tuning chose on the synthetic set).

Grids: the full 100³ grid of the paper (``dme.grids.full_grid`` of the part alone, no context cells: candidates

The grids are those of :mod:`.grid_features`, the instruction similarity that of :mod:`.instruction_features`
(``RankingConfig.language``), the features φ those of :mod:`.scene_features`; the location words of s are read from
the tokens in every mode.

Run the tests: ``pytest tests/segmentation/test_ranking.py``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy import sparse
from scipy.optimize import linear_sum_assignment

from dme.segmentation.frames import UP
from dme.segmentation.grid_features import candidate_grids
from dme.segmentation.part_words import face_is_level, part_kind
from dme.segmentation.ranking_config import RankingConfig
from dme.segmentation.scene_features import candidate_features
from dme.segmentation.segment_database import SegmentDatabase
from dme.segmentation.size import extents_of, shape_similarity, size_similarity
from dme.segmentation.spatial import location_terms, spatial_preference

_COS_45 = float(np.cos(np.radians(45.0)))
FACE_HOLD_SHARE = 0.8  # a cluster holds a face (panel candidate) when it has this share of the face's points
FACE_HOLD_RATIO = 3.0  # and at most this many times as many points as the face


@dataclass(eq=False)
class RankingTerms:
    """All terms of ψ per candidate, for inspection and for manuals."""

    score: np.ndarray  # (C,)
    psi_pc: np.ndarray
    psi_lang: np.ndarray
    psi_feat: np.ndarray
    pointing: np.ndarray
    spatial: np.ndarray | None = None  # the location-word multiplier (ones when unused)
    support: np.ndarray | None = None  # what the overlapping candidates added to the score (zeros when unused)


def score_candidates(
    scene_points: np.ndarray,
    candidates: Sequence[object],
    instruction_tokens: Sequence[str],
    db: SegmentDatabase,
    sensor_origin: np.ndarray | None = None,
    pointed: np.ndarray | None = None,
    grids: sparse.csr_matrix | None = None,
    features: np.ndarray | None = None,
    extents: np.ndarray | None = None,
    overlaps: np.ndarray | None = None,
    holdings: tuple[np.ndarray, np.ndarray] | None = None,
) -> RankingTerms:
    """ψ and its terms for every candidate (see the module docstring); ``grids``, ``features``, ``extents``,
    ``overlaps`` (:func:`candidate_overlaps`) and ``holdings`` (:func:`face_holdings`): computed here when needed
    and not given."""
    n = len(candidates)
    if n == 0:
        z = np.zeros(0)
        return RankingTerms(z, z, z, z, z, z)
    g = (
        candidate_grids(candidates, rows=_rows_to_grid(candidates, [instruction_tokens], db))
        if grids is None
        else grids
    )
    if needs_extents(db) and db.extents is not None and extents is None:
        extents = extents_of([c.points for c in candidates])  # type: ignore[attr-defined]
    sim = extent_scaled(db.grid_similarities(g), candidates, db, extents)
    psi_pc, psi_lang = db.psi_from_similarities(sim, instruction_tokens)
    cents = np.stack([np.asarray(c.points, np.float64).mean(axis=0) for c in candidates])  # type: ignore[attr-defined]
    if features is None:
        features = candidate_features(scene_points, candidates, sensor_origin)
    psi_feat = db.psi_feat(features)
    cfg = db.config
    pointing = np.ones(n)
    if pointed is not None:
        d = np.linalg.norm(cents - np.asarray(pointed, np.float64).reshape(1, 3), axis=1)
        pointing = np.exp(-(d**2) / (2 * cfg.pointed_sigma**2))
    score = psi_feat**cfg.feat_power * (psi_pc + cfg.lang_weight * psi_lang) * pointing
    if cfg.kind_weight > 0:
        score = score * kind_preference(candidates, instruction_tokens, cfg.kind_weight)
    if cfg.face_size_power > 0 and pointed is None:
        if extents is None and needs_face_size(instruction_tokens):
            extents = extents_of([c.points for c in candidates])  # type: ignore[attr-defined]
        if extents is not None:
            score = score * face_size_preference(candidates, instruction_tokens, extents, cfg.face_size_power)
    spatial = np.ones(n)
    if cfg.spatial_weight > 0 and pointed is None:  # a pointed point says where more precisely than words
        origin = np.zeros(3) if sensor_origin is None else np.asarray(sensor_origin, np.float64)
        target = np.asarray(scene_points, np.float64).mean(axis=0)
        spatial = spatial_preference(cents, score, instruction_tokens, origin, target, cfg)
        score = score * spatial
    support = np.zeros(n)
    if cfg.overlap_support > 0 and n > 1:
        support = overlap_support(score, candidate_overlaps(candidates) if overlaps is None else overlaps, cfg)
        score = score + support
    if cfg.face_cluster_gain > 0 and part_kind(instruction_tokens) == "face":
        score = held_face_scores(score, face_holdings(candidates) if holdings is None else holdings, cfg)
    return RankingTerms(score, psi_pc, psi_lang, psi_feat, pointing, spatial, support)


def _intersections(candidates: Sequence[object]) -> tuple[np.ndarray, np.ndarray]:
    """((C, C) shared input rows of every two candidates, (C,) their sizes); ``indices`` unique per candidate."""
    n = len(candidates)
    idx = [np.asarray(c.indices, np.int64) for c in candidates]  # type: ignore[attr-defined]
    sizes = np.array([i.size for i in idx], np.float64)
    if n == 0 or not sizes.any():
        return np.zeros((n, n)), sizes
    cols = np.concatenate(idx)
    rows = np.repeat(np.arange(n), sizes.astype(np.int64))
    a = sparse.csr_matrix((np.ones(cols.size, np.float32), (rows, cols)), shape=(n, int(cols.max()) + 1))
    return np.asarray((a @ a.T).todense(), np.float64), sizes


def face_holdings(candidates: Sequence[object]) -> tuple[np.ndarray, np.ndarray]:
    """(clusters, faces): index pairs of a Difference-of-Normals candidate and a panel candidate it holds — at least
    ``FACE_HOLD_SHARE`` of the panel's input rows, at most ``FACE_HOLD_RATIO`` times as many rows."""
    panel = np.array([bool(getattr(c, "panel", False)) for c in candidates], bool)
    if not panel.any() or panel.all():
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    inter, sizes = _intersections(candidates)
    held = (~panel)[:, None] & panel[None, :]
    held &= inter >= FACE_HOLD_SHARE * sizes[None, :]
    held &= sizes[:, None] <= FACE_HOLD_RATIO * sizes[None, :]
    clusters, faces = np.nonzero(held)
    return clusters.astype(np.int64), faces.astype(np.int64)


def held_face_scores(scores: np.ndarray, holdings: tuple[np.ndarray, np.ndarray], config: RankingConfig) -> np.ndarray:
    """The scores with each cluster of ``holdings`` raised to its best held face's score × ``face_cluster_gain``."""
    out = np.asarray(scores, np.float64).copy()
    clusters, faces = holdings
    if clusters.size:
        np.maximum.at(out, clusters, out[faces] * float(config.face_cluster_gain))
    return out


def framed_as_held_face(
    candidates: Sequence[object],
    probs: np.ndarray,
    chosen: Sequence[int],
    steps_tokens: Sequence[Sequence[str]],
    config: RankingConfig,
) -> list[object]:
    """Per step, the chosen candidate — or, when it is a cluster holding a face (:func:`face_holdings`) and the step's
    words name a face, a copy of it with the frame and body normal of the held face that scores best in that step
    (``probs``: :func:`step_probabilities`): the part a joint moves, with the frame of its front. A cluster's own
    frame stands on the body points around it, which for an open drawer's box are the drawer's insides; the face's
    sits on the front, where the handle is."""
    out: list[object] = [candidates[int(c)] for c in chosen]
    if config.face_cluster_gain <= 0:
        return out
    holdings: tuple[np.ndarray, np.ndarray] | None = None
    for k, (c, tokens) in enumerate(zip(chosen, steps_tokens, strict=True)):
        cand = candidates[int(c)]
        if getattr(cand, "panel", False) or part_kind(tokens) != "face":
            continue
        if holdings is None:
            holdings = face_holdings(candidates)
        faces = holdings[1][holdings[0] == int(c)]
        if faces.size:
            face = candidates[int(faces[np.argmax(probs[k, faces])])]
            out[k] = replace(cand, frame=face.frame, body_normal=face.body_normal)  # type: ignore[attr-defined]
    return out


def candidate_overlaps(candidates: Sequence[object]) -> np.ndarray:
    """(C, C) IoU of every two candidates' input rows (``indices``, unique per candidate), 0 on the diagonal."""
    n = len(candidates)
    inter, sizes = _intersections(candidates)
    if n == 0 or not sizes.any():
        return np.zeros((n, n))
    union = sizes[:, None] + sizes[None, :] - inter
    iou = np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)
    np.fill_diagonal(iou, 0.0)
    return iou


def overlap_support(scores: np.ndarray, overlaps: np.ndarray, config: RankingConfig) -> np.ndarray:
    """(C,) what each candidate's overlapping candidates add to its score: score(c) · α · Σ_d IoU(c, d) ·
    score(d) / max score (a candidate scored 0, e.g. of the kind the words exclude, gains nothing)."""
    s = np.asarray(scores, np.float64)
    top = float(s.max()) if s.size else 0.0
    if top <= 0:
        return np.zeros_like(s)
    return s * float(config.overlap_support) * (np.asarray(overlaps, np.float64) @ s) / top


def needs_extents(db: SegmentDatabase) -> bool:
    """Whether the grid cosines are scaled by the candidates' extents (the size or the shape term)."""
    return db.config.size_sigma > 0 or db.config.shape_sigma > 0


def extent_scaled(
    sim: np.ndarray, candidates: Sequence[object], db: SegmentDatabase, extents: np.ndarray | None
) -> np.ndarray:
    """The grid cosines (C, S) of ``candidates`` to the database's segments times the size similarity
    (``size_sigma``) and, for the feature (non-panel) candidates, the shape similarity (``shape_sigma``) of their
    principal ``extents`` (C, 3) to the segments'; unchanged when both are off or either side has no extents."""
    if not needs_extents(db) or db.extents is None or extents is None:
        return sim
    if db.config.size_sigma > 0:
        sim = sim * size_similarity(extents, db.extents, db.config.size_sigma)
    if db.config.shape_sigma > 0:
        shape = shape_similarity(extents, db.extents, db.config.shape_sigma)
        shape[np.array([bool(getattr(c, "panel", False)) for c in candidates], bool)] = 1.0
        sim = sim * shape
    return sim


def kind_mask(candidates: Sequence[object], instruction_tokens: Sequence[str]) -> np.ndarray | None:
    """(C,) bool: the candidates of the kind the instruction names (:func:`.part_words.part_kind`); None when the
    words name no kind or no candidate is of that kind. A ``feature`` is a Difference-of-Normals candidate; a
    ``face`` a panel candidate, upright (plane normal within 45° of level) unless the noun names a level face (a
    lid: :func:`.part_words.face_is_level`) — "the top drawer" is not the cabinet's top."""
    kind = part_kind(instruction_tokens)
    if kind is None or not candidates:
        return None
    panel = np.array([bool(getattr(c, "panel", False)) for c in candidates])
    if kind == "feature":
        right = ~panel
    else:
        right = panel
        if not face_is_level(instruction_tokens):
            n = np.stack([np.asarray(c.body_normal, np.float64) for c in candidates])  # type: ignore[attr-defined]
            right = right & (np.abs(n @ UP) < _COS_45)
    return right if right.any() else None


def kind_preference(candidates: Sequence[object], instruction_tokens: Sequence[str], weight: float) -> np.ndarray:
    """(C,) 1 for the candidates of :func:`kind_mask`, 1 − ``weight`` for the others (all ones without a mask)."""
    out = np.ones(len(candidates))
    right = kind_mask(candidates, instruction_tokens)
    if right is not None:
        out[~right] = 1.0 - weight
    return out


def needs_face_size(instruction_tokens: Sequence[str]) -> bool:
    """Whether :func:`face_size_preference` can act: the words name a face and no location."""
    return part_kind(instruction_tokens) == "face" and not location_terms(instruction_tokens)


def face_size_preference(
    candidates: Sequence[object], instruction_tokens: Sequence[str], extents: np.ndarray, power: float
) -> np.ndarray:
    """(C,) for an instruction that names a face and no location ("open the door"): each candidate of the face kind
    (:func:`kind_mask`) scaled by (area / the largest such area)^``power``, area = the product of its two largest
    principal extents (``extents``, (C, 3)), so the biggest face wins unless the other terms say otherwise; ones
    otherwise (a feature, no kind noun, location words — they choose among faces —, no face candidate)."""
    out = np.ones(len(candidates))
    if not needs_face_size(instruction_tokens):
        return out
    right = kind_mask(candidates, instruction_tokens)
    if right is None:
        return out
    area = np.asarray(extents, np.float64)[:, 0] * np.asarray(extents, np.float64)[:, 1]
    top = float(area[right].max())
    if top > 0:
        out[right] = np.clip(area[right] / top, 1e-3, 1.0) ** power
    return out


def _rows_to_grid(
    candidates: Sequence[object], steps_tokens: Sequence[Sequence[str]], db: SegmentDatabase
) -> np.ndarray | None:
    """The candidates whose grids can change a score: with ``kind_weight`` 1 a candidate of the other kind scores 0
    in a step whatever its grid, so only the union over the steps of their kind masks (None: all)."""
    if db.config.kind_weight < 1.0:
        return None
    need = np.zeros(len(candidates), bool)
    for tokens in steps_tokens:
        mask = kind_mask(candidates, tokens)
        if mask is None:
            return None
        need |= mask
    return np.flatnonzero(need)


def rank_candidates(
    scene_points: np.ndarray,
    candidates: Sequence[object],
    instruction_tokens: Sequence[str],
    db: SegmentDatabase,
    sensor_origin: np.ndarray | None = None,
    pointed: np.ndarray | None = None,
) -> list[tuple[int, float]]:
    """Candidates sorted by ψ, best first: ``[(candidate_index, score), ...]``."""
    terms = score_candidates(scene_points, candidates, instruction_tokens, db, sensor_origin, pointed)
    order = np.argsort(-terms.score, kind="stable")
    return [(int(i), float(terms.score[i])) for i in order]


def step_probabilities(
    scene_points: np.ndarray,
    candidates: Sequence[object],
    steps_tokens: Sequence[Sequence[str]],
    db: SegmentDatabase,
    sensor_origin: np.ndarray | None = None,
    pointed: Sequence[np.ndarray | None] | None = None,
    threads: int = 1,
) -> np.ndarray:
    """(steps, C): per manual step the candidates' ψ clipped at 0 and renormalised over the candidates (ψ⁺ / Σψ⁺;
    uniform when every ψ is 0) — what :func:`choose_parts_for_manual` picks from, for callers that also want the
    runners-up; ``threads``: for the candidates' grids (:func:`.grid_features.candidate_grids`)."""
    grids = candidate_grids(candidates, threads, _rows_to_grid(candidates, steps_tokens, db))
    origin = np.zeros(3) if sensor_origin is None else np.asarray(sensor_origin, np.float64)
    feats = candidate_features(scene_points, candidates, origin)
    sized = needs_extents(db) and db.extents is not None
    faces = db.config.face_size_power > 0 and any(needs_face_size(t) for t in steps_tokens)
    ext = extents_of([c.points for c in candidates]) if sized or faces else None  # type: ignore[attr-defined]
    overlaps = candidate_overlaps(candidates) if db.config.overlap_support > 0 else None
    named_face = db.config.face_cluster_gain > 0 and any(part_kind(t) == "face" for t in steps_tokens)
    holdings = face_holdings(candidates) if named_face else None
    probs = []
    for k, tokens in enumerate(steps_tokens):
        pt = None if pointed is None else pointed[k]
        s = score_candidates(
            scene_points, candidates, tokens, db, origin, pt, grids, feats, ext, overlaps, holdings
        ).score
        s = np.maximum(s, 0.0)
        total = float(s.sum())
        probs.append(s / total if total > 0 else np.full(len(s), 1.0 / len(s)))
    return np.stack(probs)


def choose_parts_for_manual(
    scene_points: np.ndarray,
    candidates: Sequence[object],
    steps_tokens: Sequence[Sequence[str]],
    db: SegmentDatabase,
    sensor_origin: np.ndarray | None = None,
    pointed: Sequence[np.ndarray | None] | None = None,
    distinct: bool = False,
    threads: int = 1,
) -> list[tuple[int, float]]:
    """One candidate per manual step: ``[(candidate_index, renormalised score), ...]`` in step order.

    Scores are renormalised over the candidates within each step (ψ / Σψ), so steps are comparable; each step
    then takes its best candidate. ``distinct=True`` instead solves the assignment that maximises the summed
    log-probabilities with every candidate used at most once (when there are at least as many candidates as
    steps) — for manuals whose steps are known to touch different parts.
    """
    if not steps_tokens:
        return []
    if not candidates:
        return [(-1, 0.0) for _ in steps_tokens]
    p = step_probabilities(scene_points, candidates, steps_tokens, db, sensor_origin, pointed, threads)
    if distinct and p.shape[1] >= p.shape[0]:
        rows, cols = linear_sum_assignment(-np.log(p + 1e-12))
        choice = dict(zip(rows.tolist(), cols.tolist(), strict=True))
        return [(int(choice[k]), float(p[k, choice[k]])) for k in range(p.shape[0])]
    best = p.argmax(axis=1)
    return [(int(b), float(p[k, b])) for k, b in enumerate(best)]
