"""``decode=mbr``: minimum-Bayes-risk (consensus) decoding of a request's retrieval, as in
:mod:`dme.evaluation.decoding`: the library is searched whole, the similarities are standardised over it and
turned into weights ``softmax(z / T)`` (T = ``DME_MBR_TEMPERATURE``, default the evaluation's 0.25), and the
trajectories come back in ascending expected DTW-MT to a draw from those weights,
``risk_j = Σ_i w_i Δ(τ_i, τ_j)`` — the first is :func:`~dme.evaluation.decoding.mbr_pick`'s pick. Δ is the
artifact's library DTW-MT matrix (``dtw_mt.npy``, written by ``dme build-index`` for libraries of at most
``BuildConfig.dtw_matrix_max`` trajectories); an artifact without one answers decode=mbr with 422.

An approximate index (IVF/HNSW) may return fewer than the whole library; the weights are then over what it
returned (the others' weights are negligible at T = 0.25 unless the index missed high scorers).
"""

from __future__ import annotations

import numpy as np

from dme.evaluation.decoding import DEFAULT_MBR_TEMPERATURE, mbr_weights
from index_builder.artifact import Artifact
from index_builder.errors import ArtifactMismatchError

DECODINGS = ("argmax", "mbr")


def check_decode(artifact: Artifact, decode: str) -> None:
    if decode == "mbr" and artifact.dtw is None:
        raise ArtifactMismatchError(
            f"decode=mbr: artifact {artifact.version} has no library DTW-MT matrix (dtw_mt.npy); rebuild it with "
            "dme build-index (libraries up to BuildConfig.dtw_matrix_max trajectories) or use decode=argmax",
        )


def mbr_rank(
    artifact: Artifact, scores: np.ndarray, ids: np.ndarray, k: int, temperature: float = DEFAULT_MBR_TEMPERATURE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(scores, ids, risks) of the ``k`` trajectories of least Bayes risk among the retrieved (``ids`` ≥ 0)."""
    assert artifact.dtw is not None
    valid = ids >= 0
    s, i = np.asarray(scores, np.float64)[valid], ids[valid]
    rows = artifact._row_of_id[i]
    w = np.zeros(len(artifact.library), artifact.dtw.dtype)
    w[rows] = mbr_weights(s[None, :], temperature)[0]
    risk = (w @ artifact.dtw)[rows].astype(np.float64)  # one (n,) × (n, n) BLAS product, in the matrix's dtype
    order = np.argsort(risk, kind="stable")[:k]
    return s[order], i[order], risk[order]
