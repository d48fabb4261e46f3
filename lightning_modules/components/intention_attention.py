"""Stochastic intention attention over spatial-softmax keypoints (I-SNN paper, section 4.4).

An MLP maps the intention z in R^M to C logits w; a = softmax(w) weights each keypoint:
f'_c = a_c * (f_cx, f_cy).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from lightning_modules.components.mlp import mlp


class IntentionAttention(nn.Module):
    def __init__(self, intention_dim: int, num_keypoints: int, hidden: Sequence[int] = (64,)) -> None:
        super().__init__()
        self.logits = mlp(intention_dim, hidden, num_keypoints)

    def forward(self, keypoints: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``keypoints [..., C, 2]`` and ``z [..., M]`` (broadcastable leading dims).

        Returns the modulated keypoints ``[..., C, 2]`` and the attention weights ``[..., C]``.
        """
        attention = torch.softmax(self.logits(z), dim=-1)
        return keypoints * attention.unsqueeze(-1), attention
