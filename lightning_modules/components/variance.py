"""The video world models' variance parametrisation: a network's raw output is the variance
through a softplus, sigma^2 = softplus(raw) + 1e-5 (the world-model paper's posterior, priors and
dynamics, and the VRNN baseline's prior and posterior). The floor keeps sigma above 3e-3."""

from __future__ import annotations

import math

import torch
from torch.nn import functional as F


def softplus_std(raw: torch.Tensor) -> torch.Tensor:
    """sigma = sqrt(softplus(raw) + 1e-5), elementwise."""
    return torch.sqrt(F.softplus(raw) + 1e-5)


def raw_for_std(std: float) -> float:
    """The raw value that :func:`softplus_std` maps to ``std`` (its inverse); ``std`` must lie
    above the floor, sqrt(1e-5)."""
    variance = std**2 - 1e-5
    if variance <= 0:
        raise ValueError(f"a standard deviation above {1e-5**0.5:.4f} is needed, got {std}")
    return math.log(math.expm1(variance))
