"""Figures of the I-SNN paper's reach task: trials reaching each object (Figure 3), snapshots of a
trial with the most-attended keypoint (Figure 5) and the recorded trials as an animated GIF.

Recordings are :class:`~lightning_modules.reach_evaluation.TrialRecording` (frames ``[H, W, 3]``
uint8 per step, keypoints in ``[-1, 1]``, attention over keypoints)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from lightning_modules.metrics.reach import outcome_histogram
from lightning_modules.plots.video import write_gif


def histogram_figure(outcomes: np.ndarray, title: str):
    """Figure 3: trials reaching each object, and failures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from datamodules.sims.reach_scene import OBJECT_NAMES

    fig, ax = plt.subplots(figsize=(4.5, 3))
    # two lines: no overlap
    labels = [name.replace("_", "\n") for name in OBJECT_NAMES] + ["failure"]
    ax.bar(labels, outcome_histogram(outcomes), color=["#e6d37a", "#2f4fd8", "#d8321f", "grey"])
    ax.tick_params(axis="x", labelsize=8)
    ax.set_ylabel("trials")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def attention_strip(recording, snapshots: int = 5):
    """Figure 5: snapshots of a rollout with every keypoint (small, green) and the most-attended one (large, red)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    count = len(recording.frames)
    picks = np.linspace(0, count - 1, min(snapshots, count)).round().astype(int)
    fig, axes = plt.subplots(1, len(picks), figsize=(2.2 * len(picks), 2.4), squeeze=False)
    size = recording.frames[0].shape[0]
    for ax, t in zip(axes[0], picks):
        ax.imshow(recording.frames[t])
        pts = (recording.keypoints[t] + 1) / 2 * size - 0.5
        ax.scatter(pts[:, 0], pts[:, 1], s=8, c="lime")
        if recording.attention is not None:
            top = int(recording.attention.argmax())
            ax.scatter(
                pts[top, 0], pts[top, 1], s=80, facecolors="none", edgecolors="red", linewidths=1.5
            )
        ax.set_title(f"step {t}", fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    return fig


def rollouts_gif(recordings: list, path: str | Path, scale: int = 3, fps: float = 12.5) -> Path:
    """The recorded trials side by side as a looping GIF (:func:`write_gif`); a trial that ended
    early holds its last frame. ``scale``: integer upscaling of the frames."""
    length = max(len(r.frames) for r in recordings)
    videos = [
        np.stack([r.frames[min(t, len(r.frames) - 1)] for t in range(length)]) for r in recordings
    ]
    frames = torch.from_numpy(np.stack(videos)).permute(0, 1, 4, 2, 3).float() / 255.0
    size = int(frames.shape[-1])
    return write_gif(frames, path, fps=fps, min_size=size * scale)
