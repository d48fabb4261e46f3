"""Optimistic sampling (I-SNN paper, section 4.3): keep the K most recent best z values seen in
training and sample test-time intentions uniformly from them, i.e. from Q_alpha(z) averaged over
the training data. The buffer is module state, so it is saved in and restored from checkpoints.
"""

from __future__ import annotations

import torch
from torch import nn


class OptimisticBuffer(nn.Module):
    def __init__(self, capacity: int, dim: int) -> None:
        super().__init__()
        if capacity < 1:
            raise ValueError(f"optimistic buffer capacity must be >= 1, got {capacity}")
        self.register_buffer("values", torch.zeros(capacity, dim))
        self.register_buffer("size", torch.zeros((), dtype=torch.long))
        self.register_buffer("next_slot", torch.zeros((), dtype=torch.long))

    @property
    def capacity(self) -> int:
        return self.values.shape[0]

    def __len__(self) -> int:
        return int(self.size)

    @torch.no_grad()
    def push(self, z: torch.Tensor) -> None:
        """Append rows of ``z [B, dim]``, overwriting the oldest entries once full."""
        z = z.detach().reshape(-1, self.values.shape[1])[-self.capacity :]
        slots = (self.next_slot + torch.arange(len(z), device=z.device)) % self.capacity
        self.values[slots] = z.to(self.values.dtype)
        self.next_slot.copy_((self.next_slot + len(z)) % self.capacity)
        self.size.copy_(torch.clamp(self.size + len(z), max=self.capacity))

    def sample(
        self, shape: tuple[int, ...], generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Uniform draws with replacement from the stored values, shape ``[*shape, dim]``."""
        if len(self) == 0:
            raise RuntimeError(
                "the optimistic buffer is empty: train the model (or load a trained checkpoint) first"
            )
        idx = torch.randint(0, len(self), shape, generator=generator, device=self.values.device)
        return self.values[idx]
