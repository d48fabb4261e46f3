"""Predict-the-Goal images (I-SNN paper, appendix 10, Figure 6).

Each image shows ``num_targets`` discs of distinct colours at random, non-overlapping positions;
its label is the centre of one of them, chosen uniformly at random. Positions are in units of the
image side: (0, 0) is the top-left corner, (1, 1) the bottom-right, pixel (row i, column j) has
its centre at ((j + 0.5) / W, (i + 0.5) / H).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from tqdm.auto import tqdm

# Distinct, saturated colours (RGB, 0-255); target k is drawn in PALETTE[k].
PALETTE = np.array(
    [
        [230, 25, 25],  # red
        [25, 200, 25],  # green
        [40, 80, 255],  # blue
        [240, 220, 30],  # yellow
        [230, 40, 230],  # magenta
        [30, 220, 230],  # cyan
        [255, 140, 0],  # orange
        [255, 255, 255],  # white
    ],
    dtype=np.uint8,
)


@dataclass(frozen=True)
class GoalImageSettings:
    num_targets: int = 5
    image_size: int = 32
    target_radius: float = 0.07  # disc radius, in units of the image side
    min_separation: float = 0.2  # minimal distance between two target centres
    background_noise: float = 0.02  # std of Gaussian pixel noise, in [0, 1] intensity units

    def validate(self) -> None:
        if not 1 <= self.num_targets <= len(PALETTE):
            raise ValueError(f"num_targets must be in [1, {len(PALETTE)}], got {self.num_targets}")
        if self.image_size < 8:
            raise ValueError(f"image_size must be >= 8 pixels, got {self.image_size}")
        if not 0 < self.target_radius < 0.25:
            raise ValueError(
                f"target_radius must be in (0, 0.25) of the image side, got {self.target_radius}"
            )
        if self.min_separation < 2 * self.target_radius:
            raise ValueError(
                f"min_separation ({self.min_separation}) must be >= 2 * target_radius ({2 * self.target_radius}) "
                "so that targets never overlap"
            )

    def to_dict(self) -> dict:
        return asdict(self)


def sample_positions(
    rng: np.random.Generator, settings: GoalImageSettings, count: int
) -> np.ndarray:
    """``[count, K, 2]`` target centres inside the image and at least ``min_separation`` apart
    (rejection sampling, vectorised over candidate images)."""
    k, r = settings.num_targets, settings.target_radius
    accepted: list[np.ndarray] = []
    have, rounds = 0, 0
    while have < count:
        rounds += 1
        if rounds > 1000:
            raise ValueError(
                f"could not place {k} targets {settings.min_separation} apart; lower min_separation or num_targets"
            )
        pts = rng.uniform(r, 1 - r, size=(max(4 * (count - have), 256), k, 2))
        d = np.linalg.norm(pts[:, :, None] - pts[:, None], axis=-1) + np.eye(k) * 9
        ok = pts[d.min(axis=(1, 2)) >= settings.min_separation]
        accepted.append(ok[: count - have])
        have += len(accepted[-1])
    return np.concatenate(accepted)


def render(
    positions: np.ndarray, settings: GoalImageSettings, rng: np.random.Generator
) -> np.ndarray:
    """Draw discs at ``positions [S, K, 2]`` -> uint8 images ``[S, H, W, 3]``."""
    size = settings.image_size
    centres = (np.arange(size) + 0.5) / size
    dx = centres[None, None, None, :] - positions[:, :, 0, None, None]  # [S, K, 1, W]
    dy = centres[None, None, :, None] - positions[:, :, 1, None, None]  # [S, K, H, 1]
    inside = dx**2 + dy**2 <= settings.target_radius**2  # [S, K, H, W]
    colours = PALETTE[: settings.num_targets].astype(np.float32) / 255.0  # [K, 3]
    image = np.einsum("skhw,kc->shwc", inside.astype(np.float32), colours)
    image += rng.normal(0.0, settings.background_noise, size=image.shape).astype(np.float32)
    return (np.clip(image, 0.0, 1.0) * 255).round().astype(np.uint8)


def generate(
    settings: GoalImageSettings, count: int, seed: int, chunk: int = 2048, desc: str = ""
) -> dict[str, np.ndarray]:
    """A split of ``count`` examples: ``images`` uint8 [S,H,W,3], ``targets`` float32 [S,K,2],
    ``label_index`` int64 [S] and ``labels`` float32 [S,2] (= targets[s, label_index[s]])."""
    settings.validate()
    rng = np.random.default_rng(seed)
    positions = sample_positions(rng, settings, count)
    label_index = rng.integers(0, settings.num_targets, size=count)
    images = np.empty((count, settings.image_size, settings.image_size, 3), dtype=np.uint8)
    for start in tqdm(
        range(0, count, chunk),
        desc=desc or "rendering goal images",
        leave=False,
        disable=count <= chunk,
    ):
        images[start : start + chunk] = render(positions[start : start + chunk], settings, rng)
    targets = positions.astype(np.float32)
    return {
        "images": images,
        "targets": targets,
        "label_index": label_index.astype(np.int64),
        "labels": targets[np.arange(count), label_index],
    }
