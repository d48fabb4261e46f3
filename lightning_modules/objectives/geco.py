"""GECO (Rezende & Viola 2018, "Taming VAEs"), as the world-model paper uses it (appendix B.1).

The objective becomes KL + softplus(zeta) * (NLL - C): minimise the KL subject to the
reconstruction constraint NLL <= C (NLL in nats per frame, summed over pixels and channels;
C is negative for the project's likelihoods, which omit the 0.5 log(2 pi) constant per value as
the authors' code does, so the paper's C = -25,500 / -26,000 apply at 64 x 64).

* ``C_EMA`` tracks C - NLL with an exponential moving average (alpha = 0.99); the constraint
  term's value uses C_EMA while its gradient is that of the batch's NLL.
* After each training step ``zeta <- max(zeta - step_size * C_EMA, 0.55)``: the weight grows
  while the reconstruction is worse than C; softplus(0.55) = 1.0055 keeps it >= 1.
* For the first ``warm_start`` steps the loss is the plain NLL + KL, and at ``warm_start`` C_EMA
  is initialised to C - NLL (the authors' schedule).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

ZETA_FLOOR = 0.55  # softplus(0.55) = 1.0055


class GECO(nn.Module):
    def __init__(
        self, target: float, ema: float = 0.99, step_size: float = 1e-6, warm_start: int = 0
    ) -> None:
        super().__init__()
        if not 0.0 <= ema < 1.0:
            raise ValueError(f"GECO ema must lie in [0, 1), got {ema}")
        self.target = float(target)
        self.ema = ema
        self.step_size = step_size
        self.warm_start = warm_start
        self.register_buffer("zeta", torch.tensor(ZETA_FLOOR))
        self.register_buffer("c_ema", torch.tensor(0.0))

    @property
    def weight(self) -> torch.Tensor:
        """softplus(zeta), the reconstruction weight (>= 1)."""
        return F.softplus(self.zeta)

    def active(self, step: int) -> bool:
        return step >= self.warm_start

    def nll_weight(self, step: int) -> torch.Tensor | float:
        """The factor on the NLL's gradient at ``step``: 1 during the warm start, then
        softplus(zeta) (detached: zeta moves only by :meth:`update`)."""
        return self.weight.detach() if self.active(step) else 1.0

    def reconstruction_term(self, nll: torch.Tensor, step: int) -> torch.Tensor:
        """The term that replaces the NLL in the loss: NLL itself during the warm start, else
        softplus(zeta) * (NLL - C) shifted so that its value is -softplus(zeta) * C_EMA."""
        if not self.active(step):
            return nll
        constraint = self.target - nll
        return -self.nll_weight(step) * (constraint + (self.c_ema - constraint).detach())

    @torch.no_grad()
    def update(self, nll: torch.Tensor | float, step: int) -> None:
        """After the optimiser step: move C_EMA towards C - NLL and zeta by -step_size * C_EMA."""
        if step < self.warm_start:
            return
        gap = self.target - float(nll)
        if step == self.warm_start:
            self.c_ema.fill_(gap)
        else:
            self.c_ema.mul_(self.ema).add_((1.0 - self.ema) * gap)
        self.zeta.copy_(torch.clamp(self.zeta - self.step_size * self.c_ema, min=ZETA_FLOOR))
