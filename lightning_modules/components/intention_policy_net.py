"""The I-SNN network (paper, Figure 1b): conv trunk -> spatial softmax -> intention attention ->
control MLP. Without an intention module it is the deterministic NN baseline of section 5.

The trunk depends only on the images, so it runs once per batch; only the z-dependent head runs
for the N intention samples, batched over a leading sample dimension.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from lightning_modules.components.conv_trunk import ConvTrunk
from lightning_modules.components.intention_attention import IntentionAttention
from lightning_modules.components.mlp import mlp
from lightning_modules.components.spatial_softmax import SpatialSoftmax


class IntentionPolicyNet(nn.Module):
    """The network; its trunk has no defaults here: the sizes are the LightningModule's arguments
    (:class:`~lightning_modules.intention_policy.IntentionPolicy`), stated in one place."""

    def __init__(
        self,
        action_dim: int,
        trunk_channels: Sequence[int],
        trunk_kernel_sizes: Sequence[int],
        trunk_strides: Sequence[int],
        intention_dim: int | None = 5,
        pose_dim: int = 0,
        in_channels: int = 3,
        trunk_padding_mode: str = "zeros",
        attention_hidden: Sequence[int] = (64,),
        attention_gain: str = "one",
        control_hidden: Sequence[int] = (64, 64),
        learnable_temperature: bool = True,
    ) -> None:
        super().__init__()
        self.trunk = ConvTrunk(
            in_channels, trunk_channels, trunk_kernel_sizes, trunk_strides, trunk_padding_mode
        )
        self.keypoints = SpatialSoftmax(learnable_temperature=learnable_temperature)
        self.num_keypoints = self.trunk.out_channels
        self.pose_dim = pose_dim
        self.attention = (
            IntentionAttention(intention_dim, self.num_keypoints, attention_hidden, attention_gain)
            if intention_dim
            else None
        )
        self.control = mlp(2 * self.num_keypoints + pose_dim, control_hidden, action_dim)

    @property
    def stochastic(self) -> bool:
        return self.attention is not None

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """``images [B, T, 3, H, W]`` -> keypoints ``[B, T, C, 2]`` (one trunk pass for all B*T frames)."""
        b, t = images.shape[:2]
        features = self.trunk(images.flatten(0, 1))
        return self.keypoints(features).unflatten(0, (b, t))

    def head(
        self, keypoints: torch.Tensor, z: torch.Tensor | None, pose: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Actions for every intention sample.

        ``keypoints [B, T, C, 2]``, ``z [B, N, M]`` (one z per trajectory window), ``pose [B, T, d]``.
        Returns ``actions [B, N, T, action_dim]`` and ``attention [B, N, C]`` (None without intention).
        For the deterministic network ``z`` is ignored and N = 1.
        """
        b, t = keypoints.shape[:2]
        if self.attention is None:
            feats, attention = keypoints.unsqueeze(1), None  # [B, 1, T, C, 2]
        else:
            feats, attention = self.attention(keypoints.unsqueeze(1), z[:, :, None, :])
            attention = attention[:, :, 0]  # the same for every step of the window
        n = feats.shape[1]
        inputs = feats.flatten(-2)  # [B, N, T, 2C]
        if self.pose_dim:
            if pose is None:
                raise ValueError(
                    f"this network was built with pose_dim={self.pose_dim} but no pose was given"
                )
            inputs = torch.cat([inputs, pose.unsqueeze(1).expand(b, n, t, self.pose_dim)], dim=-1)
        return self.control(inputs), attention
