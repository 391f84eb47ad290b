"""Segment ranking, the names of its modules in one place (for callers of the older single module).

    from dme.segmentation.ranking import SegmentDatabase, build_segment_database, rank_candidates

The jobs live in their own modules; new code imports from them:

* :mod:`.ranking_config` — :class:`RankingConfig`, ``PAPER_RANKING``;
* :mod:`.grid_features` — the 50³ occupancy grids of segments (sparse, unit rows);
* :mod:`.instruction_features` — tf-idf and sentence-embedding instruction vectors;
* :mod:`.scene_features` — φ of ψ_feat and the logistic fit of its weights;
* :mod:`.segment_database` — :class:`SegmentDatabase`: the ψ_pc / ψ_lang queries and its npz storage;
* :mod:`.scoring` — ψ per candidate (the method, described there), ranking, manuals;
* :mod:`.training_segments` — the training segments of a dataset and :func:`build_segment_database`.

Run the tests: ``pytest tests/segmentation``.
"""

from __future__ import annotations

from dme.segmentation.grid_features import (
    GRID_BLOCK,
    GRID_DIM,
    GRID_SIDE,
    SPARSE_MIN,
    candidate_grids,
    segment_grid,
    sparse_grids,
)
from dme.segmentation.instruction_features import instruction_embeddings, tfidf_matrix
from dme.segmentation.ranking_config import PAPER_RANKING, RANKING_LANGUAGES, RankingConfig
from dme.segmentation.scene_features import (
    N_FEATURES,
    SHOULDER_BELOW_SENSOR_M,
    candidate_features,
    fit_feature_weights,
    scene_features,
)
from dme.segmentation.scoring import RankingTerms, choose_parts_for_manual, rank_candidates, score_candidates
from dme.segmentation.segment_database import SegmentDatabase
from dme.segmentation.training_segments import (
    TrainingSegments,
    build_segment_database,
    collect_training_segments,
    database_from_training_segments,
)

__all__ = [
    "GRID_BLOCK",
    "GRID_DIM",
    "GRID_SIDE",
    "N_FEATURES",
    "PAPER_RANKING",
    "RANKING_LANGUAGES",
    "SHOULDER_BELOW_SENSOR_M",
    "SPARSE_MIN",
    "RankingConfig",
    "RankingTerms",
    "SegmentDatabase",
    "TrainingSegments",
    "build_segment_database",
    "candidate_features",
    "candidate_grids",
    "choose_parts_for_manual",
    "collect_training_segments",
    "database_from_training_segments",
    "fit_feature_weights",
    "instruction_embeddings",
    "rank_candidates",
    "scene_features",
    "score_candidates",
    "segment_grid",
    "sparse_grids",
    "tfidf_matrix",
]
