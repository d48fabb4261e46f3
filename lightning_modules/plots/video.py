"""Figures and GIFs of the object-centric world model paper on video: the per-slot decomposition
of a sequence (Figures 2 and 4) and rollouts sampled from one context (Figure 5).

Frames are tensors ``[..., 3, H, W]`` (1 channel also accepted) with values in ``[0, 1]``; figures
are matplotlib figures for ``log_figure``, GIFs files for ``log_file``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch
from torchvision.utils import make_grid

PAD = 1  # pixels between frames in a figure strip


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _rgb(frames: torch.Tensor) -> torch.Tensor:
    frames = frames.detach().float().cpu().clamp(0, 1)
    return (
        frames.expand(*frames.shape[:-3], 3, *frames.shape[-2:])
        if frames.shape[-3] == 1
        else frames
    )


def _strip(frames: torch.Tensor, pad_value: float = 1.0) -> np.ndarray:
    """``[T, 3, H, W]`` -> one row image ``[H', W', 3]``."""
    grid = make_grid(_rgb(frames), nrow=frames.shape[0], padding=PAD, pad_value=pad_value)
    return grid.permute(1, 2, 0).numpy()


def _rows_figure(
    rows: list[np.ndarray],
    labels: list[str],
    title: str | None = None,
    separator: float | None = None,
):
    """One axis per row image, labelled on the left; ``separator``: x (pixels) of a vertical line."""
    plt = _plt()
    height, width = rows[0].shape[:2]
    # figure inches per pixel of the strips: frames at least 0.6 in tall
    inch = max(0.012, 0.6 / height)
    fig, axes = plt.subplots(
        len(rows),
        1,
        figsize=(max(width * inch + 1.2, 3.0), len(rows) * (height * inch + 0.1) + 0.4),
        squeeze=False,
    )
    for ax, row, label in zip(axes[:, 0], rows, labels):
        ax.imshow(row, interpolation="nearest")
        ax.set_xticks([])
        ax.set_yticks([])
        for spine in ax.spines.values():
            spine.set_visible(False)
        ax.set_ylabel(label, rotation=0, ha="right", va="center", fontsize=8)
        if separator is not None:
            ax.axvline(separator, color="red", lw=1)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def slot_decomposition_strip(
    images: torch.Tensor,
    recon: torch.Tensor,
    masks: torch.Tensor,
    slot_images: torch.Tensor,
    max_slots: int | None = None,
    title: str | None = None,
):
    """Figure 2 / 4: rows = observed frames, reconstruction, then one row per slot showing
    ``mask * slot RGB``; columns = time steps.

    ``images [T, 3, H, W]``, ``recon [T, 3, H, W]``, ``masks [T, K, 1, H, W]`` (mixing weights,
    summing to 1 over K), ``slot_images [T, K, 3, H, W]``. ``max_slots`` keeps the slots with the
    largest total mask (the most visible ones), in slot order. One axis per row.
    """
    t, k = masks.shape[:2]
    if images.shape[0] != t or recon.shape[0] != t or slot_images.shape[:2] != (t, k):
        raise ValueError(
            f"shapes do not match: images {tuple(images.shape)}, recon {tuple(recon.shape)}, "
            f"masks {tuple(masks.shape)}, slot_images {tuple(slot_images.shape)}"
        )
    slots = list(range(k))
    if max_slots is not None and max_slots < k:
        mass = masks.detach().float().sum(dim=(0, 2, 3, 4))
        slots = sorted(torch.topk(mass, max_slots).indices.tolist())
    components = masks.detach().float().cpu() * _rgb(slot_images)
    rows = [_strip(images), _strip(recon)] + [_strip(components[:, s]) for s in slots]
    labels = ["observed", "reconstruction"] + [f"slot {s}" for s in slots]
    return _rows_figure(rows, labels, title)


def rollout_strip(
    context: torch.Tensor,
    target: torch.Tensor,
    rollouts: torch.Tensor,
    max_rollouts: int = 5,
    scores: torch.Tensor | None = None,
    score_name: str = "SSIM",
    title: str | None = None,
):
    """Figure 5: first row the ground truth (context then future), then rollouts sampled from the
    same context (the context frames repeated, a red line where the prediction starts).

    ``context [T_c, 3, H, W]``, ``target [T_f, 3, H, W]``, ``rollouts [K, T_f, 3, H, W]``; at most
    ``max_rollouts`` rows of rollouts: the first ones, or with ``scores [K]`` the highest-scoring,
    best first, labelled with their score.
    """
    if rollouts.ndim != 5 or rollouts.shape[1:] != target.shape:
        raise ValueError(
            f"expected rollouts [K, T_f, 3, H, W] matching target {tuple(target.shape)}, got {tuple(rollouts.shape)}"
        )
    k = rollouts.shape[0]
    order = list(range(k))
    if scores is not None:
        order = torch.argsort(
            torch.as_tensor(scores).detach().cpu().float(), descending=True
        ).tolist()
    order = order[:max_rollouts]
    rows = [_strip(torch.cat([context, target]))]
    labels = ["ground truth"]
    for i in order:
        rows.append(_strip(torch.cat([context, rollouts[i].to(context)])))
        labels.append(
            f"rollout {i}"
            + (f"\n{score_name} {float(scores[i]):.3f}" if scores is not None else "")
        )
    width = context.shape[-1] + PAD
    separator = PAD / 2 + context.shape[0] * width - 0.5 if context.shape[0] else None
    return _rows_figure(rows, labels, title, separator)


def _upscale(frames: torch.Tensor, min_size: int) -> torch.Tensor:
    """Nearest-neighbour upscaling by the integer factor that brings the short side to ``min_size``."""
    factor = max(1, math.ceil(min_size / min(frames.shape[-2:])))
    if factor == 1:
        return frames
    return frames.repeat_interleave(factor, dim=-2).repeat_interleave(factor, dim=-1)


def write_gif(
    frames: torch.Tensor,
    path: str | Path,
    fps: float = 4.0,
    min_size: int = 128,
    nrow: int | None = None,
    padding: int = 2,
) -> Path:
    """Write an animated GIF (Pillow, looping) and return its path.

    ``frames`` is one video ``[T, 3, H, W]`` or several ``[N, T, 3, H, W]`` tiled per time step
    (``nrow`` videos per row, default all side by side). Frames whose short side is under
    ``min_size`` pixels are upscaled by an integer factor, nearest neighbour, so a 32x32 frame
    becomes 128x128. Pillow merges identical consecutive frames into one of longer duration.
    """
    from PIL import Image

    if frames.ndim == 4:
        frames = frames.unsqueeze(0)
    if frames.ndim != 5:
        raise ValueError(
            f"expected frames [T, C, H, W] or [N, T, C, H, W], got {tuple(frames.shape)}"
        )
    videos = _upscale(_rgb(frames), min_size)
    n, t = videos.shape[:2]
    images = []
    for step in range(t):
        grid = make_grid(
            videos[:, step], nrow=nrow or n, padding=padding if n > 1 else 0, pad_value=1.0
        )
        array = (grid.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        images.append(Image.fromarray(array))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(
        path,
        save_all=True,
        append_images=images[1:],
        duration=max(1, round(1000 / fps)),
        loop=0,
        optimize=False,
    )
    return path


def rollout_gif(
    context: torch.Tensor,
    target: torch.Tensor,
    rollouts: torch.Tensor,
    path: str | Path,
    fps: float = 4.0,
    max_rollouts: int = 5,
    min_size: int = 128,
) -> Path:
    """GIF of the ground truth (left) and ``max_rollouts`` rollouts side by side at every time
    step, the context frames first in each. Shapes as in ``rollout_strip``."""
    videos = [torch.cat([context, target])]
    videos += [torch.cat([context, rollout.to(context)]) for rollout in rollouts[:max_rollouts]]
    return write_gif(torch.stack(videos), path, fps=fps, min_size=min_size)
