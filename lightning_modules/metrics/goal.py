"""Predict-the-Goal metrics (I-SNN paper, appendix 10), as torchmetrics metrics.

Positions are in units of the image side ((0, 0) top-left, (1, 1) bottom-right), so distances are
fractions of the image side, as in the paper's Figure 7.
"""

from __future__ import annotations

import torch
from torchmetrics import Metric


def distance_to_targets(predictions: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """``predictions [B, S, 2]``, ``targets [B, K, 2]`` -> Euclidean distances ``[B, S, K]``."""
    return torch.linalg.vector_norm(predictions.unsqueeze(2) - targets.unsqueeze(1), dim=-1)


class MinDistance(Metric):
    """Mean over predictions of the distance to the nearest target of the same image (``min_dist``)."""

    higher_is_better = False
    full_state_update = False

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.add_state(
            "total", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum"
        )
        self.add_state("count", default=torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")

    def update(self, predictions: torch.Tensor, targets: torch.Tensor) -> None:
        """``predictions [B, S, 2]`` (S predictions per image), ``targets [B, K, 2]``."""
        nearest = distance_to_targets(predictions, targets).min(dim=-1).values
        self.total += nearest.sum().double()
        self.count += nearest.numel()

    def compute(self) -> torch.Tensor:
        return (self.total / self.count.clamp(min=1)).float()


class Coverage(Metric):
    """Fraction of each image's targets hit by at least one of its S intention samples (``coverage``).

    A sample hits a target when it lies within ``radius`` of the target's centre. A deterministic
    predictor hits at most one target per image (coverage <= 1/K); a policy that learned every mode
    approaches 1.
    """

    higher_is_better = True
    full_state_update = False

    def __init__(self, radius: float, **kwargs) -> None:
        super().__init__(**kwargs)
        if radius <= 0:
            raise ValueError(f"coverage radius must be > 0, got {radius}")
        self.radius = radius
        self.add_state("hit", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", default=torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")

    def update(self, predictions: torch.Tensor, targets: torch.Tensor) -> None:
        hits = (distance_to_targets(predictions, targets) <= self.radius).any(dim=1)  # [B, K]
        self.hit += hits.float().mean(dim=1).sum().double()
        self.count += hits.shape[0]

    def compute(self) -> torch.Tensor:
        return (self.hit / self.count.clamp(min=1)).float()
