"""A trained network with everything needed to build its inputs: what training returns and checkpoints save.

from dme.model.trained import TrainedModel
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from dme.language import Vocabulary
from dme.model.config import RunConfig
from dme.model.inputs import Normalization


@dataclass
class TrainedModel:
    """A trained network with everything needed to build its inputs."""

    network: torch.nn.Module
    vocab: Vocabulary
    norm: Normalization
    config: RunConfig
    history: list[dict[str, float]] = field(default_factory=list)
    best: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0
