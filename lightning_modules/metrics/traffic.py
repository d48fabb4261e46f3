"""Emergent traffic statistics of the latent MA-AIRL paper's Table 1, computed from scene tensors
(expert data or policy rollouts alike), vectorised over agents: the preceding vehicle is the
nearest alive vehicle ahead whose centre is in the same lane (lanes from the lane markings).

Shapes: ``state [..., N, 4]`` (x, y, vx, vy in the shared frame, driving towards +x),
``alive [..., N]``, ``length [..., N]``, ``markings [L]`` (y of the lane markings, ascending).
"""

from __future__ import annotations

import torch


def lane_index(y: torch.Tensor, markings: torch.Tensor) -> torch.Tensor:
    """Lane of each y: 0 between markings 0 and 1, ...; -1 left of the road, L-1 right of it."""
    return torch.bucketize(y.contiguous(), markings.to(y), right=True) - 1


def headways(
    state: torch.Tensor, alive: torch.Tensor, length: torch.Tensor, markings: torch.Tensor
):
    """Distance headway (bumper-to-bumper gap to the preceding vehicle, m) and time-to-collision
    (gap / closing speed, s). Returns ``dhw, ttc, preceding`` with NaN (``-1`` for the index) where
    undefined: no preceding vehicle, or (for TTC) not closing in."""
    x, y, vx = state[..., 0], state[..., 1], state[..., 2]
    lane = lane_index(y, markings)
    dx = x.unsqueeze(-2) - x.unsqueeze(-1)  # [..., i, j]: x_j - x_i
    candidate = (
        alive.unsqueeze(-1)
        & alive.unsqueeze(-2)
        & (lane.unsqueeze(-1) == lane.unsqueeze(-2))
        & (dx > 0)
    )
    distance = torch.where(candidate, dx, torch.full_like(dx, float("inf")))
    nearest, preceding = distance.min(dim=-1)
    has = torch.isfinite(nearest)
    length_front = torch.gather(length, -1, preceding)
    vx_front = torch.gather(vx, -1, preceding)
    nan = torch.full_like(nearest, float("nan"))
    dhw = torch.where(has, nearest - (length + length_front) / 2, nan)
    closing = vx - vx_front
    ttc = torch.where(has & (closing > 0), dhw / closing.clamp(min=1e-9), nan)
    return dhw, ttc, torch.where(has, preceding, torch.full_like(preceding, -1))


def off_road(state: torch.Tensor, markings: torch.Tensor, margin: float = 0.0) -> torch.Tensor:
    """True where an agent's centre is outside the outer lane markings (by more than ``margin``)."""
    y = state[..., 1]
    return (y < markings[0] - margin) | (y > markings[-1] + margin)


def collisions(state: torch.Tensor, alive: torch.Tensor, size: torch.Tensor) -> torch.Tensor:
    """True where an agent's bounding box (axis-aligned; ``size [..., N, 2]`` = length, width)
    overlaps another alive agent's."""
    x, y = state[..., 0], state[..., 1]
    half_l, half_w = size[..., 0] / 2, size[..., 1] / 2
    overlap_x = (x.unsqueeze(-1) - x.unsqueeze(-2)).abs() < half_l.unsqueeze(-1) + half_l.unsqueeze(
        -2
    )
    overlap_y = (y.unsqueeze(-1) - y.unsqueeze(-2)).abs() < half_w.unsqueeze(-1) + half_w.unsqueeze(
        -2
    )
    n = x.shape[-1]
    pair = (
        overlap_x
        & overlap_y
        & alive.unsqueeze(-1)
        & alive.unsqueeze(-2)
        & ~torch.eye(n, dtype=torch.bool, device=x.device)
    )
    return pair.any(dim=-1)
