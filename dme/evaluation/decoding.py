"""Turning a method's scores over the library into one trajectory: argmax or minimum-Bayes-risk (consensus).

    from dme.evaluation.decoding import decode
    rows = decode(scores, pool_dtw, "mbr", temperature=0.25)   # indices into the pool, one per query

* ``argmax`` — the paper's inference: the library trajectory with the highest similarity.
* ``mbr`` — minimum Bayes risk under the method's own ranking: each query's scores are standardised (zero mean,
  unit std over the library) and turned into weights ``softmax(z / T)``; the pick is the library trajectory with
  the least *expected* DTW-MT to a trajectory drawn with those weights, ``argmin_j Σ_k w_k Δ(τ_k, τ_j)``. The
  crowd demonstrations are noisy, so the single best-scoring demo is often an outlier of a right neighbourhood;
  the consensus pick is the most central trajectory of that neighbourhood. T = 0.25 was chosen on the validation
  objects of the real pack (docs/model.md, "Decoding"). ``T → 0`` gives back the argmax.

Both need only the scores and the library's own DTW-MT matrix (no target), so they are legal at test time.
"""

from __future__ import annotations

import numpy as np

DECODINGS = ("argmax", "mbr")
DEFAULT_MBR_TEMPERATURE = 0.25


def standardise(scores: np.ndarray) -> np.ndarray:
    """(Q, N) float64 rows at zero mean and unit std (a constant row becomes zeros)."""
    s = np.atleast_2d(np.asarray(scores, np.float64))
    std = s.std(axis=1, keepdims=True)
    return (s - s.mean(axis=1, keepdims=True)) / np.where(std > 0, std, 1.0)


def mbr_weights(scores: np.ndarray, temperature: float) -> np.ndarray:
    """(Q, P) row-stochastic weights softmax(z / T) of row-standardised scores (a constant row: uniform)."""
    if not temperature > 0:
        raise ValueError(f"MBR temperature must be > 0, got {temperature}")
    z = standardise(scores)
    e = np.exp((z - z.max(axis=1, keepdims=True)) / temperature)
    return e / e.sum(axis=1, keepdims=True)


def mbr_pick(scores: np.ndarray, pool_dtw: np.ndarray, temperature: float = DEFAULT_MBR_TEMPERATURE) -> np.ndarray:
    """(Q,) pool indices minimising the expected DTW-MT under :func:`mbr_weights` (first on ties)."""
    scores = np.asarray(scores)
    pool_dtw = np.asarray(pool_dtw, np.float64)
    if scores.ndim != 2 or pool_dtw.shape != (scores.shape[1], scores.shape[1]):
        raise ValueError(
            f"scores {scores.shape} need a ({scores.shape[-1]}, {scores.shape[-1]}) DTW-MT matrix, got {pool_dtw.shape}"
        )
    risk = mbr_weights(scores, temperature) @ pool_dtw
    return np.argmin(risk, axis=1)


def decode(
    scores: np.ndarray, pool_dtw: np.ndarray, decoding: str, temperature: float = DEFAULT_MBR_TEMPERATURE
) -> np.ndarray:
    """(Q,) pool indices by ``decoding`` ∈ :data:`DECODINGS`."""
    if decoding == "argmax":
        return np.argmax(np.asarray(scores), axis=1)
    if decoding == "mbr":
        return mbr_pick(scores, pool_dtw, temperature)
    raise ValueError(f"unknown decoding {decoding!r}; choose one of {', '.join(DECODINGS)}")
