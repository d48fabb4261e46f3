"""An MLP that outputs a diagonal Gaussian (mean, std): the CVAE's recognition network q(z | x, u)
and conditional prior p(z | x) (I-SNN paper, appendix 10; Sohn et al. 2015)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F

from lightning_modules.components.mlp import mlp


class GaussianEncoder(nn.Module):
    def __init__(
        self, in_dim: int, latent_dim: int, hidden: Sequence[int] = (64, 64), min_std: float = 1e-3
    ) -> None:
        super().__init__()
        self.net = mlp(in_dim, hidden, 2 * latent_dim)
        self.min_std = min_std

    def forward(self, inputs: torch.Tensor) -> torch.distributions.Normal:
        mean, raw_std = self.net(inputs).chunk(2, dim=-1)
        return torch.distributions.Normal(mean, F.softplus(raw_std) + self.min_std)
