"""The DME network (docs/method.md §3): two branches into one 25-d space, compared by a dot product.

    point cloud p (D_p) → 250 ─→ 125 ─┐
                                      + → h2,pl (125) → h3 (25) = Φ_PL(p, l)
    language  l (|V|) → 150 ─→ 125 ─┘
    trajectory τ (150) → 100 → 100 → 25 = Φ_T(τ)           sim = Φ_PL · Φ_T

With D_p = 2000, |V| = 231, D_τ = 150 the network has 616,175 parameters (the paper's count): every layer has a
bias, including both halves of the summed h2,pl (two biases of 125). Run the tests: ``pytest tests/model``.
"""

from __future__ import annotations

import torch
from torch import nn

from dme.model.config import ModelConfig

_ACT: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh, "sigmoid": nn.Sigmoid}


def make_activation(c: ModelConfig) -> nn.Module:
    """The hidden-layer non-linearity of ``c`` (``leaky_relu``: slope ``c.leaky_slope``, so no unit dies for good)."""
    if c.activation == "leaky_relu":
        return nn.LeakyReLU(c.leaky_slope)
    return _ACT[c.activation]()


class DMENetwork(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        c = config
        self.pc1 = nn.Linear(c.pc_dim, c.h1_pc)
        self.lang1 = nn.Linear(c.lang_dim, c.h1_lang)
        self.pc2 = nn.Linear(c.h1_pc, c.h2_pl)
        self.lang2 = nn.Linear(c.h1_lang, c.h2_pl)
        self.pl3 = nn.Linear(c.h2_pl, c.embed_dim)
        self.traj1 = nn.Linear(c.traj_dim, c.h1_traj)
        self.traj2 = nn.Linear(c.h1_traj, c.h2_traj)
        self.traj3 = nn.Linear(c.h2_traj, c.embed_dim)
        self.act = make_activation(c)
        self.drop = nn.Dropout(c.dropout)

    # ---- pieces (used by the pre-training stages) -------------------------------------------------------
    def h1_pc(self, pc: torch.Tensor) -> torch.Tensor:
        return self.drop(self.act(self.pc1(pc)))

    def h1_lang(self, bow: torch.Tensor) -> torch.Tensor:
        return self.drop(self.act(self.lang1(bow)))

    def phi_p2(self, pc: torch.Tensor) -> torch.Tensor:
        """The point cloud's contribution to h2,pl (pre-activation), Φ_P of pre-training stage (2)."""
        return self.pc2(self.h1_pc(pc))

    def phi_l2(self, bow: torch.Tensor) -> torch.Tensor:
        """The language's contribution to h2,pl (pre-activation), Φ_L of pre-training stage (2)."""
        return self.lang2(self.h1_lang(bow))

    def h2_pl(self, pc: torch.Tensor, bow: torch.Tensor) -> torch.Tensor:
        return self.drop(self.act(self.phi_p2(pc) + self.phi_l2(bow)))

    def h2_traj(self, traj: torch.Tensor) -> torch.Tensor:
        h1 = self.drop(self.act(self.traj1(traj)))
        return self.drop(self.act(self.traj2(h1)))

    def _out(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(x) if self.config.embed_activation else x

    # ---- the two embeddings -------------------------------------------------------------------------------
    def embed_pl(self, pc: torch.Tensor, bow: torch.Tensor) -> torch.Tensor:
        """Φ_PL(p, l): (B, D_p), (B, |V|) → (B, 25)."""
        return self._out(self.pl3(self.h2_pl(pc, bow)))

    def embed_traj(self, traj: torch.Tensor) -> torch.Tensor:
        """Φ_T(τ): (B, 150) → (B, 25)."""
        return self._out(self.traj3(self.h2_traj(traj)))

    def forward(self, pc: torch.Tensor, bow: torch.Tensor, traj: torch.Tensor) -> torch.Tensor:
        """(B, P) similarities of every pair to every trajectory."""
        return self.embed_pl(pc, bow) @ self.embed_traj(traj).T


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
