"""Refinement network of iterative amortized inference (IODINE, Greff et al. 2019; world-model
paper, appendix A tables "Refinement Network", "Convolutional Inputs", "Vector Inputs").

Per slot it reads 13 image channels -- image (3), the slot's RGB means (3), its mask (1), the
layer-normed, gradient-stopped gradients of the loss w.r.t. the means (3) and the mask (1), and
two coordinate channels -- and the vector [lambda, LN(SG(d loss / d lambda))], and outputs an
additive update delta to the posterior parameters lambda = (mean, raw variance) through an LSTM
whose state carries over the refinement steps of one frame.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from lightning_modules.components.broadcast_decoder import coordinate_grid

IMAGE_INPUT_CHANNELS = 13


def _layer_norm(x: torch.Tensor, dims: int) -> torch.Tensor:
    """Layer norm without affine parameters over the last ``dims`` dimensions."""
    return F.layer_norm(x, x.shape[-dims:])


def refinement_inputs(
    images: torch.Tensor,
    means: torch.Tensor,
    masks: torch.Tensor,
    lam: torch.Tensor,
    loss: torch.Tensor,
    mask_logprobs: torch.Tensor,
    create_graph: bool,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The refinement network's inputs for every slot.

    Args:
        images: [B, 3, H, W]; means: [B, K, 3, H, W]; masks: [B, K, 1, H, W] (probabilities);
        lam: [B, K, 2D] posterior parameters; loss: scalar of which the gradients are taken;
        mask_logprobs: [B, K, 1, H, W], the tensor ``masks`` was computed from (the gradient is
        taken w.r.t. the log-probabilities, as in the authors' code); create_graph: keep the
        graph of the gradients (training: the update's effect on later steps is differentiated
        through the refinement network, not through the gradient inputs, which are stopped).
    Returns:
        image inputs [B*K, 13, H, W] and vector inputs [B*K, 4D].
    """
    b, k, _, h, w = means.shape
    d_means, d_masks, d_lam = torch.autograd.grad(
        loss, [means, mask_logprobs, lam], create_graph=create_graph, retain_graph=True
    )
    d_means = _layer_norm(d_means, 3).detach()
    d_masks = _layer_norm(d_masks, 3).detach()
    d_mean_z, d_var_z = d_lam.chunk(2, dim=-1)
    d_lam = torch.cat([_layer_norm(d_mean_z, 1), _layer_norm(d_var_z, 1)], dim=-1).detach()
    grid = coordinate_grid(h, w, images.device, images.dtype).expand(b, k, 2, h, w)
    image_inputs = torch.cat(
        [images.unsqueeze(1).expand(b, k, 3, h, w), means, masks, d_means, d_masks, grid], dim=2
    )
    vector_inputs = torch.cat([lam, d_lam], dim=-1)
    return image_inputs.reshape(b * k, IMAGE_INPUT_CHANNELS, h, w), vector_inputs.reshape(b * k, -1)


class RefinementNetwork(nn.Module):
    """3 convolutions, 4 x 4 average pooling, MLP, concat with the vector inputs, MLP, LSTM, linear
    head to delta [N, 2D]. ``channels_last`` runs the convolutions on NHWC tensors (same values)."""

    def __init__(
        self,
        latent_dim: int,
        image_size: int,
        channels: int = 32,
        hidden: int = 128,
        kernel_size: int = 3,
        channels_last: bool = False,
    ) -> None:
        super().__init__()
        self.memory_format = torch.channels_last if channels_last else torch.contiguous_format
        if image_size % 4:
            raise ValueError(
                f"image_size must be divisible by 4 (average pooling), got {image_size}"
            )
        pad = kernel_size // 2
        self.conv = nn.Sequential(
            nn.Conv2d(IMAGE_INPUT_CHANNELS, channels, kernel_size, padding=pad),
            nn.ELU(),
            nn.Conv2d(channels, channels, kernel_size, padding=pad),
            nn.ELU(),
            nn.Conv2d(channels, channels, kernel_size, padding=pad),
            nn.ELU(),
            nn.AvgPool2d(4),
            nn.Flatten(),
            nn.Linear(channels * (image_size // 4) ** 2, hidden),
            nn.ELU(),
        )
        self.project = nn.Sequential(nn.Linear(hidden + 4 * latent_dim, hidden), nn.ELU())
        self.lstm = nn.LSTMCell(hidden, hidden)
        self.delta = nn.Linear(hidden, 2 * latent_dim)
        self.hidden = hidden
        self.to(memory_format=self.memory_format)  # the convolutions' weights in the same layout

    def initial_state(self, n: int, device=None, dtype=None) -> tuple[torch.Tensor, torch.Tensor]:
        zeros = torch.zeros(n, self.hidden, device=device, dtype=dtype)
        return zeros, zeros.clone()

    def forward(
        self,
        image_inputs: torch.Tensor,
        vector_inputs: torch.Tensor,
        state: tuple[torch.Tensor, torch.Tensor],
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        image_inputs = image_inputs.contiguous(memory_format=self.memory_format)
        x = self.project(torch.cat([self.conv(image_inputs), vector_inputs], dim=1))
        h, c = self.lstm(x, state)
        return self.delta(h), (h, c)
