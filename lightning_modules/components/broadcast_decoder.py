"""Spatial broadcast decoder (Watters et al. 2019; world-model paper, appendix A table "Spatial
Broadcast Decoder"): a slot latent is tiled over a grid with two coordinate channels and decoded by
5 x 5 convolutions into RGB means and one mask logit per pixel.

As in the authors' code the grid is broadcast a few pixels larger than the image, so no zero
padding reaches the image border (border artefacts would otherwise be a free feature). The first
layer is a valid convolution over [tiled z, coordinates]; ``first_layer`` chooses how:

* ``tiled`` (the authors' parametrisation): one convolution over the D + 2 channels.
* ``factorised``: since the latent is constant over the grid, the same function is
  ``Linear(z) + conv(coordinates)``; the coordinate part is the same for every slot, so the layer
  costs one matrix product per slot instead of a (D + 2)-channel convolution. It is the same
  function but not the same under Adam: the Linear holds the k x k taps' sum as one weight, which
  takes one Adam step where the tiled kernel's k^2 taps take k^2 (the z map moves about k^2 times
  faster there). Decoding a square from a given z, the tiled 5 x 5 layer learnt to use z sooner;
  inside the object-centric SSM's discovery at 32 x 32 from the small-gain initialisation the
  tiled layer (3 x 3 and 5 x 5) ignored z and the factorised one did not
  (``docs/results/ocssm_video.md``).

Later layers use padding 1 (each k x k layer trims k - 3 pixels). ``channels_last`` keeps the
convolutions' weights and activations in NHWC layout (the same values; on this project's 2-core
CPU the object-centric SSM's step is about 1.3x faster at 3 x 3 kernels, 1.1x at 5 x 5; see
``benchmarks/world_model_step.py``).
"""

from __future__ import annotations

import torch
from torch import nn


def coordinate_grid(height: int, width: int, device=None, dtype=None) -> torch.Tensor:
    """[2, H, W]: x then y, each in [-1, 1]."""
    y = torch.linspace(-1.0, 1.0, height, device=device, dtype=dtype)
    x = torch.linspace(-1.0, 1.0, width, device=device, dtype=dtype)
    yy, xx = torch.meshgrid(y, x, indexing="ij")
    return torch.stack([xx, yy])


def broadcast_grid_size(image_size: int, kernel_size: int, layers: int) -> int:
    """The side of the grid z is broadcast over: the first layer is valid (trims k - 1), the
    others use padding 1 (trim k - 3 each), so the last layer's output is the image."""
    return image_size + (kernel_size - 1) + (layers - 1) * (kernel_size - 3)


class SpatialBroadcastDecoder(nn.Module):
    """``[N, latent_dim] -> (rgb [N, 3, H, W] in (0, 1), mask_logits [N, 1, H, W])``."""

    def __init__(
        self,
        latent_dim: int,
        image_size: int,
        channels: int = 32,
        layers: int = 4,
        kernel_size: int = 5,
        out_channels: int = 4,
        first_layer: str = "factorised",
        channels_last: bool = False,
    ) -> None:
        super().__init__()
        if kernel_size % 2 == 0 or kernel_size < 3:
            raise ValueError(f"kernel_size must be odd and >= 3, got {kernel_size}")
        if first_layer not in ("factorised", "tiled"):
            raise ValueError(f"first_layer must be 'factorised' or 'tiled', got {first_layer!r}")
        if layers < 1:
            raise ValueError(f"layers must be >= 1, got {layers}")
        self.image_size = image_size
        self.kernel_size = kernel_size
        self.layers = layers
        self.grid_size = broadcast_grid_size(image_size, kernel_size, layers)
        self.first_layer = first_layer
        self.memory_format = torch.channels_last if channels_last else torch.contiguous_format
        if first_layer == "tiled":
            self.first = nn.Conv2d(latent_dim + 2, channels, kernel_size)
        else:
            # the latent's kernel summed over space, and the coordinates' kernel
            self.latent_part = nn.Linear(latent_dim, channels, bias=False)
            self.coordinate_part = nn.Conv2d(2, channels, kernel_size)
        convs: list[nn.Module] = [nn.ELU()]
        for _ in range(layers - 1):
            convs += [nn.Conv2d(channels, channels, kernel_size, padding=1), nn.ELU()]
        convs.append(nn.Conv2d(channels, out_channels, 1))
        self.net = nn.Sequential(*convs)
        self.to(memory_format=self.memory_format)  # the convolutions' weights in the same layout

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        size = self.grid_size
        grid = coordinate_grid(size, size, z.device, z.dtype).unsqueeze(0)
        if self.first_layer == "tiled":
            n, d = z.shape
            tiled = z[:, :, None, None].expand(n, d, size, size)
            inputs = torch.cat([tiled, grid.expand(n, 2, size, size)], dim=1)
            first = self.first(inputs.contiguous(memory_format=self.memory_format))
        else:
            first = self.coordinate_part(grid) + self.latent_part(z)[:, :, None, None]
        out = self.net(first.contiguous(memory_format=self.memory_format))
        return torch.sigmoid(out[:, :-1]), out[:, -1:]


def widened_state(
    state: dict[str, torch.Tensor], kernel_size: int, decoder: SpatialBroadcastDecoder
):
    """The weights of a ``kernel_size`` decoder carried into ``decoder``, a wider-kernel one of the
    same channels, layers and first layer: each convolution's kernel zero-padded around its
    centre, the coordinates' taps scaled to the wider decoder's finer grid.

    The wider decoder broadcasts z over a larger grid (``grid_size``) spanning the same [-1, 1],
    so a pixel's coordinates shrink by ``(k_grid - 1) / (K_grid - 1)``; the first layer is linear
    in them, and scaling its coordinate taps by the inverse gives every image pixel the first
    activations it had. Later layers then equal the narrow decoder's wherever their receptive
    field stays inside the image: within ``layers - 1`` pixels of the border the narrow decoder's
    zero padding is replaced by the activations the wider grid computes there, so the border
    ring differs (``tests/test_world_model_components.py`` checks the interior exactly).

    Args:
        state: ``state_dict()`` of a ``SpatialBroadcastDecoder`` with ``kernel_size``.
        kernel_size: that decoder's kernel, odd and smaller than ``decoder``'s.
        decoder: the wider decoder the returned state loads into.
    """
    wide = decoder.kernel_size
    if kernel_size % 2 == 0 or kernel_size >= wide:
        raise ValueError(f"kernel_size {kernel_size}: odd and narrower than the decoder's {wide}")
    narrow_grid = broadcast_grid_size(decoder.image_size, kernel_size, decoder.layers)
    scale = (decoder.grid_size - 1) / (narrow_grid - 1)
    pad = (wide - kernel_size) // 2
    out = {}
    for name, tensor in state.items():
        if tensor.dim() == 4 and tensor.shape[-1] == kernel_size:
            tensor = torch.nn.functional.pad(tensor, (pad, pad, pad, pad))
            if name == "coordinate_part.weight":
                tensor = tensor * scale
            elif name == "first.weight":
                tensor = torch.cat([tensor[:, :-2], tensor[:, -2:] * scale], dim=1)
        out[name] = tensor.clone()
    return out
