"""Priors P(z) over the intention (I-SNN paper, section 5.1 and appendix 10)."""

from __future__ import annotations

from typing import Literal

import torch

PriorKind = Literal["multinomial", "normal"]


class IntentionPrior:
    """``multinomial``: M independent uniform categoricals over {0, ..., num_values - 1} (section 5.1);
    ``normal``: standard normal N(0, I_M) (appendix, used for the CVAE comparison)."""

    def __init__(self, kind: PriorKind, dim: int, num_values: int = 5) -> None:
        if kind not in ("multinomial", "normal"):
            raise ValueError(f"intention prior must be 'multinomial' or 'normal', got {kind!r}")
        self.kind, self.dim, self.num_values = kind, dim, num_values

    def sample(
        self, shape: tuple[int, ...], device=None, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Samples of shape ``[*shape, dim]``."""
        full = (*shape, self.dim)
        if self.kind == "normal":
            return torch.randn(full, device=device, generator=generator)
        return torch.randint(0, self.num_values, full, device=device, generator=generator).float()
