"""Spatial softmax keypoints (I-SNN paper, section 4.4; Levine et al. 2016).

For each of C feature maps phi_c the layer returns the expected image coordinate under the
softmax distribution softmax(phi_c / temperature) over the pixels:

    f_cx = sum_ij softmax(phi)_cij * x_j,    f_cy = sum_ij softmax(phi)_cij * y_i

Coordinates are pixel centres normalised to [-1, 1] along each axis separately
(x along the width, y along the height), so non-square maps are handled exactly.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class SpatialSoftmax(nn.Module):
    """Map ``[B, C, H, W]`` feature maps to ``[B, C, 2]`` expected ``(x, y)`` coordinates."""

    def __init__(self, temperature: float = 1.0, learnable_temperature: bool = False) -> None:
        super().__init__()
        if temperature <= 0:
            raise ValueError(f"temperature must be > 0, got {temperature}")
        log_t = torch.tensor(math.log(temperature))
        if learnable_temperature:
            self.log_temperature = nn.Parameter(log_t)
        else:
            self.register_buffer("log_temperature", log_t)

    @property
    def temperature(self) -> torch.Tensor:
        return self.log_temperature.exp()

    @staticmethod
    def pixel_centres(size: int, device=None, dtype=None) -> torch.Tensor:
        """Centres of ``size`` pixels in [-1, 1]: ``(2 * i + 1) / size - 1``."""
        return (2 * torch.arange(size, device=device, dtype=dtype) + 1) / size - 1

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        b, c, h, w = features.shape
        logits = features.reshape(b, c, h * w) / self.temperature
        probs = torch.softmax(logits, dim=-1).reshape(b, c, h, w)
        xs = self.pixel_centres(w, features.device, features.dtype)
        ys = self.pixel_centres(h, features.device, features.dtype)
        x = (probs.sum(dim=2) * xs).sum(dim=-1)  # marginal over rows, then E[x]
        y = (probs.sum(dim=3) * ys).sum(dim=-1)
        return torch.stack([x, y], dim=-1)
