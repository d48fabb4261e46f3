"""Stochastic intention attention over spatial-softmax keypoints (I-SNN paper, section 4.4).

An MLP maps the intention z in R^M to C logits w; a = softmax(w) weights each keypoint:
f'_c = a_c * (f_cx, f_cy).

``gain="keypoints"`` multiplies a by C, so that uniform attention passes the keypoints unchanged.
The model class is the same (the control MLP could absorb the constant), but with the paper's
plain softmax the control MLP starts seeing keypoints scaled by 1/C (1/32 for the reach trunk)
and needs many steps to grow weights large enough to use them.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from lightning_modules.components.mlp import mlp


class IntentionAttention(nn.Module):
    def __init__(
        self,
        intention_dim: int,
        num_keypoints: int,
        hidden: Sequence[int] = (64,),
        gain: str = "one",
    ) -> None:
        super().__init__()
        if gain not in ("one", "keypoints"):
            raise ValueError(
                f"attention gain must be 'one' (paper) or 'keypoints' (C * softmax), got {gain!r}"
            )
        self.logits = mlp(intention_dim, hidden, num_keypoints)
        self.gain = float(num_keypoints) if gain == "keypoints" else 1.0

    def forward(
        self, keypoints: torch.Tensor, z: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``keypoints [..., C, 2]`` and ``z [..., M]`` (broadcastable leading dims).

        Returns the modulated keypoints ``[..., C, 2]`` and the attention weights ``[..., C]``.
        """
        attention = torch.softmax(self.logits(z), dim=-1)
        return keypoints * (self.gain * attention).unsqueeze(-1), attention
