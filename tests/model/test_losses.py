"""The most-violating search and the hinge against slow, obvious loops."""

from __future__ import annotations

import numpy as np
import torch

from dme.model.losses import margin_hinge, most_violating


def _brute_force(scores: np.ndarray, delta: np.ndarray, allowed: np.ndarray, pos: np.ndarray, alpha: float):  # type: ignore[no-untyped-def]
    idx, losses = [], []
    for b in range(scores.shape[0]):
        best, best_val = -1, -np.inf
        for j in range(scores.shape[1]):
            if allowed[b, j]:
                v = scores[b, j] + alpha * delta[b, j]
                if v > best_val:
                    best, best_val = j, v
        idx.append(best)
        losses.append(0.0 if best < 0 else max(0.0, delta[b, best] + scores[b, best] - scores[b, pos[b]]))
    return np.array(idx), float(np.mean(losses))


def test_most_violating_matches_brute_force() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        B, P = 6, 17
        scores = rng.normal(size=(B, P)).astype(np.float32)
        delta = rng.uniform(0, 40, (B, P)).astype(np.float32)
        allowed = rng.random((B, P)) < 0.4
        allowed[0] = False  # a row without candidates
        pos = rng.integers(0, P, B)
        ref_idx, ref_loss = _brute_force(scores, delta, allowed, pos, 0.2)
        idx = most_violating(torch.from_numpy(scores), torch.from_numpy(delta), torch.from_numpy(allowed), 0.2)
        np.testing.assert_array_equal(idx.numpy(), ref_idx)
        loss, _ = margin_hinge(
            torch.from_numpy(scores), torch.from_numpy(pos), torch.from_numpy(delta), torch.from_numpy(allowed), 0.2
        )
        np.testing.assert_allclose(float(loss), ref_loss, rtol=1e-5, atol=1e-6)


def test_loss_augmentation_changes_the_violator() -> None:
    scores = torch.tensor([[0.0, 1.0, 0.9]])
    delta = torch.tensor([[0.0, 1.0, 10.0]])
    allowed = torch.tensor([[False, True, True]])
    assert int(most_violating(scores, delta, allowed, 0.0)[0]) == 1
    assert int(most_violating(scores, delta, allowed, 0.2)[0]) == 2


def test_loss_is_zero_when_all_margins_hold() -> None:
    delta = torch.tensor([[0.0, 20.0, 30.0], [25.0, 0.0, 15.0]])
    allowed = delta > 10
    pos = torch.tensor([0, 1])
    scores = torch.tensor([[100.0, 50.0, 60.0], [10.0, 80.0, 40.0]])  # positives beat all by > Δ
    loss, _ = margin_hinge(scores, pos, delta, allowed, 0.2)
    assert float(loss) == 0.0
    loss_c, _ = margin_hinge(scores, pos, delta, allowed, 0.2, margin="constant")
    assert float(loss_c) == 0.0
    scores[0, 2] = 90.0  # margin 30 violated by 20
    loss, neg = margin_hinge(scores, pos, delta, allowed, 0.2)
    assert int(neg[0]) == 2 and float(loss) == (30.0 + 90.0 - 100.0) / 2
    loss_c, _ = margin_hinge(scores, pos, delta, allowed, 0.2, margin="constant")
    assert float(loss_c) == 0.0  # margin 1 still holds


def test_delta_scale_scales_search_and_margin() -> None:
    rng = np.random.default_rng(1)
    scores = torch.from_numpy(rng.normal(size=(5, 12)).astype(np.float32))
    delta = torch.from_numpy(rng.uniform(0, 40, (5, 12)).astype(np.float32))
    allowed = torch.from_numpy(rng.random((5, 12)) < 0.5)
    pos = torch.from_numpy(rng.integers(0, 12, 5))
    ref_idx, ref_loss = _brute_force(scores.numpy(), 0.05 * delta.numpy(), allowed.numpy(), pos.numpy(), 0.2)
    loss, neg = margin_hinge(scores, pos, delta, allowed, 0.2, delta_scale=0.05)
    np.testing.assert_array_equal(neg.numpy(), ref_idx)
    np.testing.assert_allclose(float(loss), ref_loss, rtol=1e-5, atol=1e-6)
    raw, _ = margin_hinge(scores, pos, delta, allowed, 0.2)
    assert float(raw) > float(loss)  # margins of 0–40 violated far more than 0–2
    # the constant margin ignores Δ altogether
    c1, _ = margin_hinge(scores, pos, delta, allowed, 0.2, margin="constant")
    c2, _ = margin_hinge(scores, pos, delta, allowed, 0.2, margin="constant", delta_scale=0.05)
    assert float(c1) == float(c2)


def test_row_weights() -> None:
    delta = torch.tensor([[0.0, 20.0], [20.0, 0.0]])
    allowed = delta > 10
    pos = torch.tensor([0, 1])
    scores = torch.tensor([[0.0, 5.0], [3.0, 0.0]])  # hinges 25 and 23
    loss, _ = margin_hinge(scores, pos, delta, allowed, 0.0)
    assert float(loss) == (25.0 + 23.0) / 2
    ones, _ = margin_hinge(scores, pos, delta, allowed, 0.0, weight=torch.ones(2))
    assert float(ones) == float(loss)
    w, _ = margin_hinge(scores, pos, delta, allowed, 0.0, weight=torch.tensor([2.0, 0.0]))
    assert float(w) == 2.0 * 25.0 / 2
