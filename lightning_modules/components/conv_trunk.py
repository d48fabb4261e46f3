"""Fully convolutional feature extractor in front of the spatial softmax (I-SNN, Figure 1b)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


class ConvTrunk(nn.Module):
    """``len(channels)`` conv layers with ReLU between them; the last layer is linear.

    The output maps feed a spatial softmax, whose own softmax is the non-linearity of the last
    layer. ``padding='same'``-style padding keeps the spatial size divided only by the strides.
    ``padding_mode="replicate"`` keeps the image border from looking like a feature: with zero
    padding, maps that detect nothing yet peak at the border, and their keypoints stick to the
    image corners, where the spatial softmax saturates and passes no gradient.
    """

    def __init__(
        self,
        in_channels: int = 3,
        channels: Sequence[int] = (32, 32, 32),
        kernel_sizes: Sequence[int] = (7, 5, 5),
        strides: Sequence[int] = (2, 1, 1),
        padding_mode: str = "zeros",
    ) -> None:
        super().__init__()
        if not (len(channels) == len(kernel_sizes) == len(strides)) or not channels:
            raise ValueError(
                "channels, kernel_sizes and strides must be non-empty and of equal length, got "
                f"{list(channels)}, {list(kernel_sizes)}, {list(strides)}"
            )
        layers: list[nn.Module] = []
        prev = in_channels
        for i, (c, k, s) in enumerate(zip(channels, kernel_sizes, strides)):
            layers.append(
                nn.Conv2d(
                    prev, c, kernel_size=k, stride=s, padding=k // 2, padding_mode=padding_mode
                )
            )
            if i < len(channels) - 1:
                layers.append(nn.ReLU())
            prev = c
        self.layers = nn.Sequential(*layers)
        self.out_channels = prev

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.layers(images)
