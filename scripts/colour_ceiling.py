"""How far a segmentation that follows the pixels' colours can agree with the ground-truth masks.

MuJoCo's segmentation labels a pixel by the geom at its centre; its colour, with multisampling,
is the mean over the geoms it straddles. At 16 x 16 an object of 9-16 pixels is mostly edge, so
many of its pixels show mostly table while their label says object. A slot model explains colours;
where colour and label disagree, no decomposition of the colours can score the labels.

For each test frame of a generated ``video.h5`` (with ``masks``) this estimates each segment's
own colour (the median of its interior pixels, those whose 4 neighbours share its label, or its
pixel farthest from the table's colour when it has none) and reports:

* the share of each kind's pixels (objects, pusher) lying less than halfway, and less than three
  quarters of the way, from the table's colour to their segment's own colour (``alpha``, the
  projection onto that line);
* the foreground ARI (:func:`~lightning_modules.metrics.segmentation.adjusted_rand_index`) of
  the *nearest-colour segmentation*: each pixel given to the segment, or the background (table
  and floor colours), whose own colour is nearest. A decomposition that draws every segment in
  its own colour and lets each pixel go to the slot that explains it best scores about this.

    .venv/bin/python scripts/colour_ceiling.py data/video-<key>/video.h5 [more files]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from datamodules.formats.towel_pick_h5 import TowelPickFile
from datamodules.sims.push_scene import PUSHER_LABEL
from lightning_modules.metrics.segmentation import adjusted_rand_index


def own_colour(img: np.ndarray, segment: np.ndarray, table: np.ndarray) -> np.ndarray:
    """The median colour of ``segment``'s interior pixels of ``img [H, W, 3]``, or its pixel
    farthest from ``table`` when every pixel is on its edge."""
    padded = np.pad(segment, 1)
    interior = segment & padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:]
    if interior.any():
        return np.median(img[interior], 0)
    pixels = img[segment]
    return pixels[np.linalg.norm(pixels - table, axis=1).argmax()]


def reference_colours(img: np.ndarray, labels: np.ndarray) -> tuple[list[np.ndarray], list[int]]:
    """The colours a nearest-colour segmentation of ``img [H, W, 3]`` chooses among and the label
    each stands for: the table's (the median background colour, label 0), the floor's (the
    background pixels far from the table's, label 0, when there are any) and every foreground
    segment's :func:`own_colour`."""
    background = img[labels == 0]
    table = np.median(background, 0)
    colours, owners = [table], [0]
    darker = background[np.linalg.norm(background - table, axis=1) > 0.1]  # the floor
    if len(darker):
        colours.append(np.median(darker, 0))
        owners.append(0)
    for label in np.unique(labels).tolist():
        if label != 0:
            colours.append(own_colour(img, labels == label, table))
            owners.append(label)
    return colours, owners


def nearest_colour_labels(
    img: np.ndarray, labels: np.ndarray, references: tuple[list, list] | None = None
) -> np.ndarray:
    """The nearest-colour segmentation [H, W] of ``img [H, W, 3]``: each pixel labelled as the
    :func:`reference_colours` entry nearest to its colour (``references``: those entries when
    the caller has them already)."""
    colours, owners = references or reference_colours(img, labels)
    distance = np.stack([np.linalg.norm(img - c, axis=-1) for c in colours], -1)
    return np.asarray(owners)[distance.argmin(-1)]


def frame_scores(img: np.ndarray, labels: np.ndarray) -> tuple[dict[str, np.ndarray], float]:
    """``alpha`` per foreground pixel by kind (``objects``, ``pusher``) and the nearest-colour
    segmentation's foreground ARI, for one frame ``img [H, W, 3]`` in [0, 1], ``labels [H, W]``."""
    colours, owners = reference_colours(img, labels)
    table = colours[0]
    alphas: dict[str, list] = {"objects": [], "pusher": []}
    for own, label in zip(colours, owners):
        if label == 0:
            continue
        direction = own - table
        alpha = (
            (img[labels == label] - table) @ direction / max(float(direction @ direction), 1e-12)
        )
        alphas["pusher" if label == PUSHER_LABEL else "objects"].append(alpha)
    nearest = nearest_colour_labels(img, labels, (colours, owners))
    true = torch.as_tensor(labels.reshape(1, -1).astype(np.int64))
    ari = adjusted_rand_index(true, torch.as_tensor(nearest.reshape(1, -1)), valid=true != 0)
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in alphas.items()}, float(ari[0])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("videos", type=Path, nargs="+", help="generated video.h5 files with masks")
    parser.add_argument("--split", default="test")
    args = parser.parse_args(argv)
    for path in args.videos:
        with TowelPickFile(path, required=(args.split,)) as video:
            imgs, _ = video.split(args.split).load()
            masks = video.split(args.split).load_masks()
        if masks is None:
            raise SystemExit(f"{path}: no 'masks' dataset; generate it with intentlab data video")
        imgs = np.asarray(imgs, dtype=np.float64).reshape(-1, *imgs.shape[2:]) / 255.0
        masks = np.asarray(masks).reshape(-1, *masks.shape[2:])
        alphas: dict[str, list] = {"objects": [], "pusher": []}
        aris = []
        for img, labels in zip(imgs, masks):
            frame_alphas, ari = frame_scores(img, labels)
            for kind, values in frame_alphas.items():
                alphas[kind].append(values)
            aris.append(ari)
        print(f"{path} ({args.split}, {len(imgs)} frames)")
        for kind, values in alphas.items():
            a = np.concatenate(values)
            print(
                f"  {kind}: {len(a) / len(imgs):.1f} pixels a frame; alpha < 0.5: "
                f"{(a < 0.5).mean():.1%}, < 0.75: {(a < 0.75).mean():.1%}"
            )
        print(f"  nearest-colour segmentation: fg-ARI {np.mean(aris):.3f} ± {np.std(aris):.3f}")


if __name__ == "__main__":
    main()
