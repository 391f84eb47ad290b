"""The max-margin objective of docs/method.md §3: the most-violating search and the hinge.

For an anchor (p_i, l_i) with a relevant τ_i and candidate set T_{i,D}:
    τ'_i = argmax_{τ ∈ T_{i,D}} [ sim(anchor, τ) + α·Δ(τ_i, τ) ]                      (loss augmentation)
    L    = | Δ(τ_i, τ'_i) + sim(anchor, τ'_i) − sim(anchor, τ_i) |_+                   (unscaled Δ margin)
The LMNN-like variant uses a constant margin 1 and no augmentation (``margin="constant"``). ``delta_scale`` (config
``train.delta_scale``) multiplies Δ in both places; 1 is the paper's unscaled Δ.
"""

from __future__ import annotations

import torch


def most_violating(scores: torch.Tensor, delta: torch.Tensor, allowed: torch.Tensor, alpha: float) -> torch.Tensor:
    """Index of the most violating candidate per row: argmax over ``allowed`` of ``scores + alpha·delta``.

    ``scores``, ``delta``: (B, P); ``allowed``: (B, P) bool. Rows with no allowed candidate return -1.
    Ties go to the lowest index (``torch.argmax`` semantics on CPU).
    """
    with torch.no_grad():
        aug = scores + alpha * delta if alpha else scores.clone()
        aug = aug.masked_fill(~allowed, float("-inf"))
        idx = torch.argmax(aug, dim=1)
        return torch.where(allowed.any(dim=1), idx, torch.full_like(idx, -1))


def margin_hinge(
    scores: torch.Tensor,
    positive: torch.Tensor,
    delta: torch.Tensor,
    allowed: torch.Tensor,
    alpha: float,
    margin: str = "loss",
    delta_scale: float = 1.0,
    weight: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean hinge over the rows of ``scores`` (B, P) whose positive is column ``positive[b]``.

    ``delta[b, j]`` = Δ(τ_b, candidate j); returns (mean loss, index of the violator per row or -1).
    ``margin="loss"``: Δ-augmented search and margin Δ(τ_b, τ'); ``"constant"``: plain search and margin 1.
    ``delta_scale`` multiplies Δ in both the search and the margin (1: the paper's raw DTW-MT); ``weight`` (B,)
    weighs the rows (the sum of weighted hinges is divided by B).
    """
    constant = margin == "constant"
    if not constant and delta_scale != 1.0:
        delta = delta * delta_scale
    neg = most_violating(scores, delta, allowed, 0.0 if constant else alpha)
    valid = neg >= 0
    if not bool(valid.any()):
        return scores.sum() * 0.0, neg
    rows = torch.nonzero(valid).squeeze(1)
    s_neg = scores[rows, neg[rows]]
    s_pos = scores[rows, positive[rows]]
    m = torch.ones_like(s_neg) if constant else delta[rows, neg[rows]]
    h = torch.relu(m + s_neg - s_pos)
    if weight is not None:
        h = h * weight[rows]
    return h.sum() / scores.shape[0], neg
