"""Figure 6 of the I-SNN paper: Predict-the-Goal images with their targets, the training label and
the predictions of several intention samples."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def goal_prediction_grid(
    images: np.ndarray, labels: np.ndarray, predictions: np.ndarray, title: str = ""
):
    """``images [B, H, W, 3]`` in [0, 1]; ``labels [B, 2]``; ``predictions [B, S, 2]`` (units of the side)."""
    count = len(images)
    cols = math.ceil(math.sqrt(count))
    rows = math.ceil(count / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.2 * cols, 2.2 * rows + 0.4), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for i in range(count):
        ax = axes.flat[i]
        ax.imshow(images[i], extent=(0, 1, 1, 0), interpolation="nearest")
        ax.scatter(
            predictions[i, :, 0],
            predictions[i, :, 1],
            s=22,
            c="yellow",
            edgecolors="black",
            linewidths=0.5,
            label="predictions (one per z)",
        )
        ax.scatter(
            labels[i, 0],
            labels[i, 1],
            s=30,
            c="darkgreen",
            marker="o",
            edgecolors="white",
            linewidths=0.7,
            label="training label",
        )
        ax.set_xlim(0, 1)
        ax.set_ylim(1, 0)
    handles, names = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=2, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    return fig
