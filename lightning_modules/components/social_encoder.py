"""Permutation-invariant state encoder of the latent MA-AIRL paper (section 4.3, Figure 2).

For agent i among the alive agents j (mask m^j = 1 for an agent that is not in the frame):

    h_state^j = e_s(s^j)
    h^{i->j}  = g_h(h_state^j, f(s^i, s^j))
    w^{i->j}  = softmax_j( g_w(f(s^i, s^j)) ), over the alive j != i only
    h_s^i     = sum_{j != i} w^{i->j} h^{i->j}          (social embedding)
    h_c^i     = g_c(s^i, c)                              (context embedding, c = lane markings)

with f(s^i, s^j) = (l^j - l^i, v^j - v^i) and, as the paper found useful for vehicles with extent
(section 6.2), the gaps between the two bounding boxes' edges (``relative="vehicles"``, states
(x, y, vx, vy)); for aircraft (``relative="airport"``, states (x, y, z, vx, vy, vz) in metres of
the airport) f(s^i, s^j) = (l^j - l_airport, v^j), section 4.3's aircraft case, and the context
is the weather. The output is [h_s^i, h_c^i].
Everything is batched over leading dimensions (batch, time) and over agents.

Neighbourhood: with ``neighbours=None`` every alive j != i is attended to (the paper), O(N^2)
pair embeddings per step. With ``neighbours=k`` only the k nearest alive agents (by centre
distance, within ``radius`` metres when given) enter the sum: a softmax over k instead of N, the
pair networks run on N * k pairs, so the cost grows linearly in N (HighD records 8 neighbours
per vehicle: preceding, following and the six beside it). Distances are still computed for all
pairs, but that is one subtraction per pair, not three networks.

The ego agent's own state and the others' may come from different tensors (``ego`` and
``others``): in a rollout the ego is generated and the others are held at their expert states.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from lightning_modules.components.mlp import mlp

STATE_SCALE = torch.tensor([100.0, 4.0, 10.0, 1.0])  # x, y (m), vx, vy (m/s) -> order 1
# x, y, z (m of the airport), vx, vy, vz (m/s) -> order 1
AIRCRAFT_STATE_SCALE = torch.tensor([10_000.0, 10_000.0, 1_000.0, 100.0, 100.0, 10.0])
#: per relative-feature kind: (state scale, position components, context scale)
AGENT_KINDS = {
    "vehicles": (STATE_SCALE, 2, 4.0),  # context: lane markings (m)
    "airport": (AIRCRAFT_STATE_SCALE, 3, 10.0),  # context: wind (m/s), visibility (km)
}


def pair_features(d: torch.Tensor, half_i: torch.Tensor, half_j: torch.Tensor) -> torch.Tensor:
    """``f`` of aligned pairs: ``d = s^j - s^i [..., 4]``, half sizes ``[..., 2]`` of i and j ->
    ``[..., 8]``: (dx, dy, dvx, dvy) and the signed gaps between the boxes' front/rear and
    left/right edges, scaled to order 1."""
    gap_front = d[..., 0] - half_i[..., 0] - half_j[..., 0]  # j's rear ahead of i's front
    gap_rear = -d[..., 0] - half_i[..., 0] - half_j[..., 0]
    gap_side = d[..., 1] - half_i[..., 1] - half_j[..., 1]
    gap_other_side = -d[..., 1] - half_i[..., 1] - half_j[..., 1]
    scale = STATE_SCALE.to(d)
    return torch.cat(
        [
            d / scale,
            torch.stack([gap_front, gap_rear, gap_side, gap_other_side], -1) / scale[:2].repeat(2),
        ],
        -1,
    )


def relative_features(
    ego: torch.Tensor, others: torch.Tensor, ego_size: torch.Tensor, others_size: torch.Tensor
) -> torch.Tensor:
    """``f(s^i, s^j)`` for all pairs: ``ego [..., N, 4]``, ``others [..., N, 4]`` -> ``[..., N, N, 8]``
    (see :func:`pair_features`)."""
    d = others.unsqueeze(-3) - ego.unsqueeze(-2)  # [..., i, j, 4]: s^j - s^i
    return pair_features(d, (ego_size / 2).unsqueeze(-2), (others_size / 2).unsqueeze(-3))


class SocialEncoder(nn.Module):
    """``forward(ego, others, alive, ego_size, others_size, context) -> [..., N, 2 * hidden]``.

    ``ego``, ``others [..., N, S]``; ``alive [..., N]``; sizes ``[..., N, 2]`` (length, width;
    unused for aircraft); ``context [..., L]`` with ego's leading dimensions (or 1 where it is the
    same for all). ``relative``: ``vehicles`` (S = 4, pairwise features) or ``airport`` (S = 6,
    airport-relative features)."""

    def __init__(
        self,
        context_dim: int,
        state_dim: int | None = None,
        hidden: int = 64,
        layers: Sequence[int] = (64,),
        neighbours: int | None = None,
        radius: float | None = None,
        recompute: bool = False,
        relative: str = "vehicles",
    ) -> None:
        super().__init__()
        if relative not in AGENT_KINDS:
            raise ValueError(f"relative must be one of {', '.join(AGENT_KINDS)}, got {relative!r}")
        scale, self.position_dims, self.context_scale = AGENT_KINDS[relative]
        state_dim = state_dim or len(scale)
        if state_dim != len(scale):
            raise ValueError(f"relative={relative!r} takes {len(scale)}-D states, got {state_dim}")
        self.register_buffer("state_scale", scale.clone(), persistent=False)
        self.relative_kind = relative
        if neighbours is not None and neighbours < 1:
            raise ValueError(f"neighbours must be >= 1 (None: every agent), got {neighbours}")
        if radius is not None and radius <= 0:
            raise ValueError(f"radius must be > 0 metres (None: no limit), got {radius}")
        rel_dim = 2 * state_dim if relative == "vehicles" else state_dim
        self.embed_state = mlp(state_dim, layers, hidden)  # e_s
        self.relative = mlp(hidden + rel_dim, layers, hidden)  # g_h
        self.weight_logits = mlp(rel_dim, layers, 1)  # g_w
        self.context = mlp(state_dim + context_dim, layers, hidden)  # g_c
        self.out_dim = 2 * hidden
        self.neighbours, self.radius, self.recompute = neighbours, radius, recompute

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        """The encodings; with ``recompute`` the pair activations are not kept for backward but
        recomputed there (activation checkpointing: the same values and gradients, less memory,
        one more forward pass of the encoder in backward)."""
        if self.recompute and torch.is_grad_enabled():
            from torch.utils.checkpoint import checkpoint

            return checkpoint(self.encode, *inputs, use_reentrant=False)
        return self.encode(*inputs)

    def encode(
        self,
        ego: torch.Tensor,
        others: torch.Tensor,
        alive: torch.Tensor,
        ego_size: torch.Tensor,
        others_size: torch.Tensor,
        context: torch.Tensor,
    ) -> torch.Tensor:
        scale = self.state_scale.to(ego)
        alive_f = alive.unsqueeze(-1)
        # null states never reach a layer
        ego_n = torch.where(alive_f, ego, torch.zeros_like(ego)) / scale
        ego_z = torch.where(alive_f, ego, 0.0)
        others_z = torch.where(alive_f, others, 0.0)
        n = ego.shape[-2]
        # [..., i, j]: alive j != i
        valid = alive.unsqueeze(-2) & ~torch.eye(n, dtype=torch.bool, device=ego.device)
        if self.neighbours is None or self.neighbours >= n - 1:
            social = self._social_dense(ego_z, others_z, ego_size, others_size, valid, scale)
        else:
            social = self._social_nearest(ego_z, others_z, ego_size, others_size, valid, scale)
        ctx = context.unsqueeze(-2).expand(*ego_n.shape[:-1], -1)
        h_context = self.context(torch.cat([ego_n, ctx / self.context_scale], -1))
        return torch.cat([social, h_context], -1)

    def _attend(
        self,
        h_state: torch.Tensor,
        rel: torch.Tensor,
        valid: torch.Tensor,
        nearest: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """sum_j softmax_j(g_w(f)) g_h(h_state^j, f) over the candidates j of each i.

        ``h_state [..., N, H]`` per agent j; ``rel [..., i, J, 8]`` and ``valid [..., i, J]`` per
        candidate, J = N (dense) or the k indices ``nearest [..., i, k]``. g_h's first layer is
        applied as W [h; f] + b = W_h h + W_f f + b, with W_h h computed once per agent and then
        gathered: the same function and parameters, without an [..., i, J, H + 8] input."""
        first = self.relative[0]
        width = h_state.shape[-1]
        per_agent = h_state @ first.weight[:, :width].T  # [..., N, H']
        if nearest is None:
            from_state = per_agent.unsqueeze(-3)  # broadcast over i
        else:
            from_state = gather_candidates(per_agent, nearest)
        # [..., i, J, H]
        h_pair = self.relative[1:](from_state + rel @ first.weight[:, width:].T + first.bias)
        logits = self.weight_logits(rel).squeeze(-1).masked_fill(~valid, float("-inf"))
        # nobody else: empty social sum
        weights = torch.nan_to_num(torch.softmax(logits, dim=-1), nan=0.0)
        return (weights.unsqueeze(-1) * h_pair).sum(dim=-2)  # [..., i, H]

    def _social_dense(self, ego, others, ego_size, others_size, valid, scale) -> torch.Tensor:
        if self.relative_kind == "airport":  # f = (l^j - l_airport, v^j): the same for every i
            rel = (others / scale).unsqueeze(-3).expand(*valid.shape, others.shape[-1])
        else:
            rel = relative_features(ego, others, ego_size, others_size)  # [..., i, j, 8]
        return self._attend(self.embed_state(others / scale), rel, valid)

    def _social_nearest(self, ego, others, ego_size, others_size, valid, scale) -> torch.Tensor:
        k = self.neighbours
        # choosing the neighbours is not differentiated: no [..., N, N] graph is kept
        with torch.no_grad():
            # [..., i, j]
            p = self.position_dims
            distance = (others[..., :p].unsqueeze(-3) - ego[..., :p].unsqueeze(-2)).norm(dim=-1)
            candidates = valid if self.radius is None else valid & (distance <= self.radius)
            nearest = (
                distance.masked_fill(~candidates, float("inf"))
                .topk(k, dim=-1, largest=False)
                .indices
            )
            chosen = candidates.gather(-1, nearest)  # [..., i, k]
        if self.relative_kind == "airport":
            rel = gather_candidates(others / scale, nearest)  # [..., i, k, 6]
            return self._attend(self.embed_state(others / scale), rel, chosen, nearest)
        picked = gather_candidates(others, nearest)
        picked_size = gather_candidates(others_size.expand(*others.shape[:-1], 2), nearest)
        half_i = (ego_size.expand(*ego.shape[:-1], 2) / 2).unsqueeze(-2)
        rel = pair_features(picked - ego.unsqueeze(-2), half_i, picked_size / 2)  # [..., i, k, 8]
        return self._attend(self.embed_state(others / scale), rel, chosen, nearest)


def gather_candidates(x: torch.Tensor, nearest: torch.Tensor) -> torch.Tensor:
    """``x [..., N, F]`` per agent j, ``nearest [..., i, k]`` indices into j -> ``[..., i, k, F]``."""
    f = x.shape[-1]
    flat = nearest.reshape(*nearest.shape[:-2], -1)  # [..., i * k]
    picked = x.gather(-2, flat.unsqueeze(-1).expand(*flat.shape, f))
    return picked.reshape(*nearest.shape, f)
