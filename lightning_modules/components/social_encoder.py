"""Permutation-invariant state encoder of the latent MA-AIRL paper (section 4.3, Figure 2).

For agent i among the alive agents j (mask m^j = 1 for an agent that is not in the frame):

    h_state^j = e_s(s^j)
    h^{i->j}  = g_h(h_state^j, f(s^i, s^j))
    w^{i->j}  = softmax_j( g_w(f(s^i, s^j)) ), over the alive j != i only
    h_s^i     = sum_{j != i} w^{i->j} h^{i->j}          (social embedding)
    h_c^i     = g_c(s^i, c)                              (context embedding, c = lane markings)

with f(s^i, s^j) = (l^j - l^i, v^j - v^i) and, as the paper found useful for vehicles with extent
(section 6.2), the gaps between the two bounding boxes' edges. The output is [h_s^i, h_c^i].
Everything is batched over leading dimensions (batch, time) and over agents; the cost per step
is O(N^2) in the number of agents N.

The ego agent's own state and the others' may come from different tensors (``ego`` and
``others``): in a rollout the ego is generated and the others are held at their expert states.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from lightning_modules.components.mlp import mlp

STATE_SCALE = torch.tensor([100.0, 4.0, 10.0, 1.0])  # x, y (m), vx, vy (m/s) -> order 1


def relative_features(ego: torch.Tensor, others: torch.Tensor, ego_size: torch.Tensor,
                      others_size: torch.Tensor) -> torch.Tensor:
    """``f(s^i, s^j)`` for all pairs: ``ego [..., N, 4]``, ``others [..., N, 4]`` -> ``[..., N, N, 8]``:
    (dx, dy, dvx, dvy) and the signed gaps between the boxes' front/rear and left/right edges."""
    d = others.unsqueeze(-3) - ego.unsqueeze(-2)  # [..., i, j, 4]: s^j - s^i
    half_i = (ego_size / 2).unsqueeze(-2)  # [..., i, 1, 2]
    half_j = (others_size / 2).unsqueeze(-3)  # [..., 1, j, 2]
    gap_front = d[..., 0] - half_i[..., 0] - half_j[..., 0]  # j's rear ahead of i's front
    gap_rear = -d[..., 0] - half_i[..., 0] - half_j[..., 0]
    gap_side = d[..., 1] - half_i[..., 1] - half_j[..., 1]
    gap_other_side = -d[..., 1] - half_i[..., 1] - half_j[..., 1]
    scale = STATE_SCALE.to(d)
    return torch.cat([d / scale, torch.stack([gap_front, gap_rear, gap_side, gap_other_side], -1) / scale[:2].repeat(2)], -1)


class SocialEncoder(nn.Module):
    """``forward(ego, others, alive, ego_size, others_size, context) -> [..., N, 2 * hidden]``.

    ``ego``, ``others [..., N, 4]``; ``alive [..., N]``; sizes ``[..., N, 2]`` (length, width);
    ``context [..., L]`` with ego's leading dimensions (or 1 where it is the same for all)."""

    def __init__(self, context_dim: int, state_dim: int = 4, hidden: int = 64, layers: Sequence[int] = (64,)) -> None:
        super().__init__()
        rel_dim = 2 * state_dim
        self.embed_state = mlp(state_dim, layers, hidden)  # e_s
        self.relative = mlp(hidden + rel_dim, layers, hidden)  # g_h
        self.weight_logits = mlp(rel_dim, layers, 1)  # g_w
        self.context = mlp(state_dim + context_dim, layers, hidden)  # g_c
        self.out_dim = 2 * hidden

    def forward(self, ego: torch.Tensor, others: torch.Tensor, alive: torch.Tensor, ego_size: torch.Tensor,
                others_size: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        scale = STATE_SCALE.to(ego)
        alive_f = alive.unsqueeze(-1)
        ego_n = torch.where(alive_f, ego, torch.zeros_like(ego)) / scale  # null states never reach a layer
        others_n = torch.where(alive_f, others, torch.zeros_like(others)) / scale
        rel = relative_features(torch.where(alive_f, ego, 0.0), torch.where(alive_f, others, 0.0), ego_size, others_size)
        n = ego.shape[-2]
        h_state = self.embed_state(others_n)  # [..., N, H]
        h_pair = self.relative(torch.cat([h_state.unsqueeze(-3).expand(*rel.shape[:-1], -1), rel], -1))  # [..., i, j, H]
        logits = self.weight_logits(rel).squeeze(-1)  # [..., i, j]
        valid = alive.unsqueeze(-2) & ~torch.eye(n, dtype=torch.bool, device=ego.device)  # alive j, j != i
        logits = logits.masked_fill(~valid, float("-inf"))
        weights = torch.softmax(logits, dim=-1)
        weights = torch.nan_to_num(weights, nan=0.0)  # an agent alone in the scene: empty social sum
        social = (weights.unsqueeze(-1) * h_pair).sum(dim=-2)  # [..., i, H]
        ctx = context.unsqueeze(-2).expand(*ego_n.shape[:-1], -1)
        h_context = self.context(torch.cat([ego_n, ctx / scale[1]], -1))
        return torch.cat([social, h_context], -1)
