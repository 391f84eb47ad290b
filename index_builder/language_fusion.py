"""Language fusion of a retrieval (:mod:`dme.evaluation.fusion`) with an artifact's library instructions.

    from index_builder.language_fusion import fuse_retrieved, fusion_k
    scores, ids = artifact.search(q, fusion_k(artifact))
    scores, ids = fuse_retrieved(artifact, scores[0], ids[0], "open the top drawer", weight=2.0, language="minilm")

The retrieved trajectories are re-scored with ``z(similarity) + weight · z(language similarity of the request's
instruction to the trajectory's library instruction)`` over what the index returned and sorted by that score
(best first); a trajectory without an instruction (a user library may have none) has language similarity 0. What
is re-scored is the whole library up to :data:`FUSION_POOL` trajectories, else the index's top that many
(:func:`fusion_k`: a library of 10⁶ is not standardised whole on every request). The
library's instruction vectors are those of :mod:`index_builder.library_language` (made once per artifact and
language). The service
(``DME_LANG_FUSION``, a request's ``lang_fusion``), ``dme evaluate-scenes --lang-fusion`` and ``dme sim-eval
--lang-fusion`` all call :func:`fuse_retrieved`.

Run the tests: ``pytest tests/index_builder/test_language_fusion.py``.
"""

from __future__ import annotations

import numpy as np

from dme.evaluation.decoding import standardise
from dme.evaluation.fusion import FUSION_LANGUAGES, fuse
from index_builder.artifact import Artifact
from index_builder.library_language import library_language, prepare, query_language
from index_builder.motion_intent import intent_log_probs

__all__ = ["FUSION_POOL", "fuse_retrieved", "fusion_k", "library_language", "prepare", "query_language"]

FUSION_POOL = 4096  # trajectories re-scored: the whole library up to this size, else the index's top this many


def fusion_k(artifact: Artifact) -> int:
    """How many trajectories a fused request retrieves and re-scores (:data:`FUSION_POOL` at most)."""
    return min(len(artifact.library), FUSION_POOL)


def fuse_retrieved(
    artifact: Artifact,
    scores: np.ndarray,
    ids: np.ndarray,
    instruction: str,
    weight: float,
    language: str,
    motion_intent: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(fused scores, ids) of the retrieved trajectories (``ids`` ≥ 0), best first; ``weight`` and ``motion_intent``
    0: unchanged. ``motion_intent`` > 0 adds that weight times the log-probability of each trajectory's motion
    kind given the instruction (:mod:`index_builder.motion_intent`) to the fused score (to ``z(similarity)`` when
    ``weight`` is 0)."""
    if language not in FUSION_LANGUAGES:
        raise ValueError(f"fusion language {language!r}: choose one of {', '.join(FUSION_LANGUAGES)}")
    if not (weight >= 0 and motion_intent >= 0):
        raise ValueError(f"language fusion {weight} and motion intent {motion_intent} must be weights >= 0")
    if weight == 0 and motion_intent == 0:
        return scores, ids
    valid = np.asarray(ids) >= 0
    s, i = np.asarray(scores, np.float64)[valid], np.asarray(ids)[valid]
    rows = artifact._row_of_id[i]
    if weight > 0:
        table = prepare(artifact, language)
        of = table.of_row[rows]
        q = query_language(artifact, instruction, language)
        per_text = table.vectors @ q if len(table.vectors) else np.zeros(1)
        lang = np.where(of >= 0, per_text[np.maximum(of, 0)], 0.0)
        fused = fuse(s[None, :], lang[None, :], weight)[0]
    else:
        fused = standardise(s[None, :])[0]
    if motion_intent > 0:
        fused = fused + motion_intent * intent_log_probs(artifact, instruction, rows)
    order = np.argsort(-fused, kind="stable")
    return fused[order], i[order]
