"""Small-gain Xavier initialisation, as the object-centric world model's reference code
initialises its decoder, refinement network and dynamics (normal Xavier with gain 0.02, zero
biases, on every convolution and linear layer; recurrent cells keep PyTorch's init).

With it the decoder starts near a constant grey image with uniform masks and the refinement
network's first updates near zero, so every slot starts from the same initial guess.
"""

from __future__ import annotations

import math

from torch import nn

from lightning_modules.components.broadcast_decoder import SpatialBroadcastDecoder


def xavier_normal_small(module: nn.Module, gain: float = 0.02) -> None:
    """Re-initialise ``module``'s Conv2d / Linear layers in place: N(0, gain^2 * 2 / (fan_in +
    fan_out)) weights, zero biases. The broadcast decoder's factorised first layer gets the
    weights of the valid convolution over [tiled z, coordinates] it stands for."""
    for layer in module.modules():
        if isinstance(layer, (nn.Conv2d, nn.Linear)):
            nn.init.xavier_normal_(layer.weight, gain=gain)
            if layer.bias is not None:
                nn.init.zeros_(layer.bias)
    for decoder in (m for m in module.modules() if isinstance(m, SpatialBroadcastDecoder)):
        if decoder.first_layer == "tiled":
            continue  # a plain convolution over [tiled z, coordinates]: done above
        conv = decoder.coordinate_part
        k2 = conv.kernel_size[0] * conv.kernel_size[1]
        latent_dim, channels = decoder.latent_part.in_features, conv.out_channels
        std = gain * math.sqrt(2.0 / ((latent_dim + 2) * k2 + channels * k2))
        nn.init.normal_(conv.weight, 0.0, std)
        # the latent's kernel summed over the k x k window: k^2 independent weights of that std
        nn.init.normal_(decoder.latent_part.weight, 0.0, std * math.sqrt(k2))
