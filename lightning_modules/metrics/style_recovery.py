"""How much of each driver's true style the inferred latent explains (beyond the paper: our
generator knows the styles). For each style parameter, the R^2 of a least-squares fit
``style ~ [q-mean of z, 1]`` over the held-out trajectories: 0 = no information, 1 = recovered.

Two references put that number in scale: the same fit on summaries of the agent's own recorded
trajectory (:func:`trajectory_features`: how much of the style the trajectory shows at all, the
most q(z | tau) can find in it with a linear read-out) and on its state at t = 0
(:func:`initial_features`: what the policy already sees without z). Style that z can carry and
the policy needs is the gap between the two."""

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


def trajectory_features(states: torch.Tensor, alive: torch.Tensor) -> torch.Tensor:
    """Six summaries of each agent's own recorded trajectory, the ceiling a linear read-out of
    q(z | tau) could reach: mean, change (last - first), max and min of vx, mean |vy| and the
    lateral displacement. ``states [B, T, N, 4]`` (x, y, vx, vy), ``alive [B, T, N]`` ->
    ``[B, N, 6]`` (NaN for an agent never alive)."""
    a = alive.to(states)
    count = a.sum(1)
    vx, vy, y = states[..., 2], states[..., 3], states[..., 1]
    t = torch.arange(states.shape[1], device=states.device)[None, :, None]
    first = torch.where(alive, t, states.shape[1]).amin(1, keepdim=True)
    last = torch.where(alive, t, -1).amax(1, keepdim=True)

    def at(values: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        return values.gather(1, index.clamp(0, states.shape[1] - 1)).squeeze(1)

    big = torch.finfo(states.dtype).max
    features = torch.stack(
        [
            (vx * a).sum(1) / count.clamp(min=1),
            at(vx, last) - at(vx, first),
            torch.where(alive, vx, -big).amax(1),
            torch.where(alive, vx, big).amin(1),
            (vy.abs() * a).sum(1) / count.clamp(min=1),
            at(y, last) - at(y, first),
        ],
        -1,
    )
    return torch.where((count > 0)[..., None], features, torch.nan)


def initial_features(states: torch.Tensor) -> torch.Tensor:
    """What the policy sees of the style before it acts: (vx, vy) at t = 0, ``[B, N, 2]``."""
    return states[:, 0, :, 2:4]


def linear_auc(features: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
    """How well a linear read-out of ``features [M, F]`` separates a binary ``label [M]`` (e.g.
    "this driver changes lanes"): the AUROC of least-squares fits ``label ~ [features, 1]``,
    two-fold on a fixed random split (each half scored by the fit on the other half, so a
    read-out of noise scores 0.5, not the in-sample fit's optimism). 0.5: no information, 1:
    separated; NaN when a class is absent or a half too small to fit."""
    from torchmetrics.functional.classification import binary_auroc

    label = label.long()
    design = torch.cat([features.double(), torch.ones(len(label), 1, dtype=torch.double)], -1)
    folds = torch.randperm(len(label), generator=torch.Generator().manual_seed(0)) % 2
    if label.min() == label.max() or int((folds == 1).sum()) <= design.shape[1]:
        return torch.tensor(float("nan"))
    score = torch.empty(len(label), dtype=torch.double)
    for k in (0, 1):
        fit, held = folds != k, folds == k
        coef = torch.linalg.lstsq(design[fit], label[fit].double().unsqueeze(-1)).solution
        score[held] = (design[held] @ coef).squeeze(-1)
    return binary_auroc(score.float(), label)
