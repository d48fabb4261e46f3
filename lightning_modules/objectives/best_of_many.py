"""Best-of-many reduction of per-sample losses ``[batch, N]`` to one training loss.

One place for every "N samples of z, one target" objective of the project:

* ``ids``  -- intention-driven sampling (I-SNN paper, section 4.3, Algorithm 1): average the
  floor(alpha * N) lowest losses; alpha = 1/N is the argmin of Algorithm 1, alpha = 1 is plain
  Monte Carlo. Gradient flows only through the kept samples.
* ``snn``  -- generalized EM of Tang & Salakhutdinov (2013) (paper, appendix 7): importance weights
  r_bar(z_i) / N = softmax_i(-loss_i / temperature), detached (E-step), weighting the losses (M-step).
* ``mean`` -- the plain Monte Carlo average over samples.

The result also says which samples were chosen (the best one per row, and the kept set), so the
caller can feed the optimistic-sampling buffer or report min-over-K metrics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch

Reduction = Literal["ids", "snn", "mean"]


@dataclass(frozen=True)
class BestOfMany:
    loss: torch.Tensor  # scalar, averaged over the batch
    weights: torch.Tensor  # [batch, N], detached; rows sum to 1
    best_index: torch.Tensor  # [batch], argmin of the per-sample loss
    chosen: torch.Tensor  # [batch, N] bool, samples that received gradient weight


def kept_count(num_samples: int, alpha: float) -> int:
    """N_alpha = floor(alpha * N), at least 1 (the paper's empirical quantile, section 4.3)."""
    if num_samples < 1:
        raise ValueError(f"num_samples must be >= 1, got {num_samples}")
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"alpha must lie in [1/N, 1], got {alpha}")
    # the small epsilon keeps alpha = k / N exact under floating point (e.g. 0.6 * 5 = 2.9999...)
    return max(1, math.floor(alpha * num_samples + 1e-9))


def best_of_many(
    losses: torch.Tensor,
    reduction: Reduction = "ids",
    alpha: float | None = None,
    temperature: float = 1.0,
) -> BestOfMany:
    if losses.ndim != 2:
        raise ValueError(f"losses must have shape [batch, N], got {tuple(losses.shape)}")
    b, n = losses.shape
    best_index = losses.detach().argmin(dim=1)
    if reduction == "ids":
        k = kept_count(n, 1.0 / n if alpha is None else alpha)
        kept = losses.detach().topk(k, dim=1, largest=False).indices
        chosen = torch.zeros_like(losses, dtype=torch.bool).scatter_(1, kept, True)
        weights = chosen.to(losses.dtype) / k
    elif reduction == "snn":
        if temperature <= 0:
            raise ValueError(f"temperature must be > 0, got {temperature}")
        weights = torch.softmax(-losses.detach() / temperature, dim=1)
        chosen = weights > 0
    elif reduction == "mean":
        weights = torch.full_like(losses, 1.0 / n).detach()
        chosen = torch.ones_like(losses, dtype=torch.bool)
    else:
        raise ValueError(f"unknown reduction {reduction!r}; choose 'ids', 'snn' or 'mean'")
    loss = (weights * losses).sum(dim=1).mean()
    return BestOfMany(loss=loss, weights=weights, best_index=best_index, chosen=chosen)
