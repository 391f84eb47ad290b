"""The ranking constants (:class:`RankingConfig`) and the paper's form of ψ (``PAPER_RANKING``).

    from dme.segmentation.ranking_config import RankingConfig
    cfg = RankingConfig(size_sigma=0.5, language="both")

What each constant does is described in :mod:`dme.segmentation.scoring`; the defaults are the paper-like
k_p = k_l = 5, β = 8, a = w = 1 with λ = 0.9, ratio = 0.3; :mod:`.tuning` chooses them on training objects.

Run the tests: ``pytest tests/segmentation/test_ranking.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

RANKING_LANGUAGES = ("bow", "minilm", "both")


@dataclass(frozen=True)
class RankingConfig:
    k_p: int = 5
    k_l: int = 5
    beta: float = 8.0  # weight of the language term in ψ_pc (not given in the paper; swept 0.5–20 on synthetic folds)
    non_manipulable_value: float = 0.0
    pointed_sigma: float = 0.05  # m
    negative_iou: float = 0.2  # training candidates with IoU below this with every part are non-manipulable
    positive_iou: float = 0.5
    # ψ = ψ_feat^feat_power · (ψ_pc + lang_weight · ψ_lang) · spatial; feat_power = lang_weight = 1 and
    # spatial_weight = 0 is the paper's form
    feat_power: float = 1.0
    lang_weight: float = 1.0
    spatial_weight: float = 0.9  # λ of the spatial-word term (left/right/top/bottom/middle; see spatial_preference)
    spatial_ratio: float = 0.3  # candidates with ψ ≥ ratio · max ψ compete on position
    # σ (log units) of the size similarity multiplying every grid cosine (:mod:`.size`); 0 = off (the paper)
    size_sigma: float = 0.0
    # σ (log units) of the shape similarity (the extent ratios, any size: :func:`dme.segmentation.size.
    # shape_similarity`) multiplying the grid cosines of the feature candidates (not the panels: a face is
    # compared by its size and position); 0 = off (the paper)
    shape_sigma: float = 0.75
    # the part's kind named by the instruction (:mod:`.part_words`: a face — drawer, door, sash — or a grasp feature —
    # handle, knob, button): candidates of the other kind (panel vs Difference-of-Normals cluster) are scaled by
    # 1 − kind_weight when the named kind has any candidate; 0 = off (the paper); it only acts where the segmentation
    # makes panels (SegmentationConfig.panels)
    kind_weight: float = 1.0
    # a face named without location words ("open the door", "close the drawer") is taken to be the biggest of its
    # kind: the face candidates' ψ is scaled by (area / the largest face candidate's area)^face_size_power (area =
    # the product of the two largest principal extents); 0 = off (the paper). Location words ("the top drawer"), or
    # a pointed point, choose among faces instead (:func:`dme.segmentation.scoring.face_size_preference`)
    face_size_power: float = 2.0
    # support from overlapping candidates (the multiple segmentations of one part): after every other term, each
    # candidate's score is multiplied by 1 + overlap_support · Σ_d IoU(c, d) · score(d) / max score over the other
    # candidates d, so a part that several scales and steps found outranks an isolated sliver; 0 = off (the paper,
    # and the default: on the clean synthetic scenes a box's faces are found at several scales and a small part
    # once, and it lowers Table II, docs/results.md; the default artifact, for real sensor views, sets 1)
    overlap_support: float = 0.0
    # a Difference-of-Normals cluster holding a face (an open drawer's front with its box, a door with its handle:
    # :func:`dme.segmentation.scoring.face_holdings`) scores, for words that name a face, as that face times
    # face_cluster_gain when that is more (> 1 prefers the whole part to its front); 0 = off (the paper); like
    # kind_weight it only acts where the segmentation makes panels
    face_cluster_gain: float = 1.05
    language: str = "bow"  # the instruction similarity: bow (tf-idf) | minilm (sentence encoder) | both (mean)

    def __post_init__(self) -> None:
        if self.language not in RANKING_LANGUAGES:
            raise ValueError(f"ranking language {self.language!r}: choose one of {', '.join(RANKING_LANGUAGES)}")


# the paper's ψ (no location, kind, face-size, shape, overlap or held-face term)
PAPER_RANKING = RankingConfig(
    spatial_weight=0.0, kind_weight=0.0, face_size_power=0.0, shape_sigma=0.0, overlap_support=0.0,
    face_cluster_gain=0.0,
)  # fmt: skip
