"""Convolutional image encoder of the VRNN baseline (world-model paper, appendix A.1, table
"Component Encoder", after GENESIS): five 5 x 5 convolutions with strides 1, 2, 1, 2, 1 and
32, 32, 64, 64, 64 channels, ELU, then an MLP to 256 features."""

from __future__ import annotations

from torch import nn


class ComponentEncoder(nn.Module):
    def __init__(
        self,
        image_size: int,
        out_features: int = 256,
        widths: tuple[int, ...] = (32, 32, 64, 64, 64),
        strides: tuple[int, ...] = (1, 2, 1, 2, 1),
    ) -> None:
        super().__init__()
        if len(widths) != len(strides):
            raise ValueError("widths and strides must have the same length")
        layers: list[nn.Module] = []
        in_ch, size = 3, image_size
        for width, stride in zip(widths, strides):
            layers += [nn.Conv2d(in_ch, width, 5, stride=stride, padding=2), nn.ELU()]
            in_ch, size = width, (size + stride - 1) // stride
        layers += [nn.Flatten(), nn.Linear(in_ch * size * size, out_features), nn.ELU()]
        self.net = nn.Sequential(*layers)

    def forward(self, images):
        """[N, 3, H, W] -> [N, out_features]."""
        return self.net(images)
