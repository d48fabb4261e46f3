"""How much of each driver's true style the inferred latent explains (beyond the paper: our
generator knows the styles). For each style parameter, the R^2 of a least-squares fit
``style ~ [q-mean of z, 1]`` over the held-out trajectories: 0 = no information, 1 = recovered."""

from __future__ import annotations

import torch


def style_r2(z: torch.Tensor, style: torch.Tensor) -> torch.Tensor:
    """``z [M, Z]``, ``style [M, S]`` (rows with a NaN style are dropped) -> ``[S]`` R^2 values."""
    z, style = z.double(), style.double()
    keep = torch.isfinite(style).all(-1)
    z, style = z[keep], style[keep]
    if len(z) <= z.shape[1] + 1:
        return torch.full((style.shape[1],), float("nan"))
    design = torch.cat([z, torch.ones(len(z), 1, dtype=z.dtype)], -1)
    coef = torch.linalg.lstsq(design, style).solution
    residual = (style - design @ coef).square().sum(0)
    total = (style - style.mean(0)).square().sum(0).clamp(min=1e-12)
    return (1 - residual / total).float()
