"""Which objects the slots take and which they miss: each object's best-slot IoU by shape and colour.

A probe's ``object_iou`` averages over every object of every held-out frame. This splits it. For
each discovery-probe state (``discovery_probe.py --resume`` file), discovery runs on the probe's
held-out test frames (the same frames, the same I refinement steps it trained with) and, for every
object segment of every frame, records:

* its shape: the segmentation labels an object by the object slot it fills
  (:data:`datamodules.sims.push_scene.SLOT_NAMES`: cube, brick, puck, ...);
* its colour: the palette entry (:data:`~datamodules.sims.push_scene.SIMPLE_PALETTE` or
  ``FULL_PALETTE``, ``--palette``) nearest in direction to its own colour
  (:func:`colour_ceiling.reference_colours`), so that a colour darkened by the lighting is still named;
* its size in pixels, and the angle and elongation of its principal axis (a bar's direction);
* the best slot's IoU (:func:`~lightning_modules.metrics.segmentation.best_slot_iou`) of the masks
  decoded from a sample of the refined posteriors (as training decodes, ``iou_sample``) and from
  their means (``iou_means``) and, with ``--optimise-steps``, from those means optimised on each
  frame's loss with the model untouched (``iou_optimised``: whether the decoder can draw a
  segment that inference leaves out);
* and, as the oracle to read them against, the IoU of the nearest-colour segmentation
  (:func:`colour_ceiling.nearest_colour_labels`: each pixel given to the segment whose own colour
  is nearest, ``iou_colours``): what a decomposition that draws every segment in its own colour
  can score, so a shape the model misses but colours find is the model's failure, and one that
  colours miss too is the frames' (edge pixels blended with the table at 16 x 16).

It prints, per state, each shape's and each colour's count, mean IoU and share found (IoU >= 0.5)
for the sample and the means, and the colours' IoU; ``--out`` writes every segment's row (JSON).

    .venv/bin/python scripts/objects_found.py checkpoints/ocssm-probe/NAME.pt [more states] \\
        --out logs/objects_found.json
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from datamodules.formats.dataset_cache import atomic_write
from datamodules.sims.push_scene import FULL_PALETTE, PUSHER_LABEL, SIMPLE_PALETTE, SLOT_NAMES
from lightning_modules.components.variance import softplus_std
from lightning_modules.metrics.segmentation import best_slot_iou

sys.path.insert(0, str(Path(__file__).resolve().parent))
import discovery_probe as probe  # noqa: E402
from colour_ceiling import nearest_colour_labels, reference_colours  # noqa: E402
from inference_gap import (  # noqa: E402
    optimised_latents,
    refuse_missing_states,
    saved_arguments,
    state_file_parser,
    trained_model,
)

PALETTES = {"simple": SIMPLE_PALETTE, "full": FULL_PALETTE}
FOUND = 0.5  # a segment a slot has taken: best IoU at least this
ELONGATION_BANDS = (1.5, 2.5)  # the edges between round, elongated and long segments


def elongation_band(elongation: float) -> str:
    """The band of :data:`ELONGATION_BANDS` an elongation (at least 1) falls in: ``1.0-1.5``
    (round), ``1.5-2.5`` or ``2.5-inf`` (long); the labels sort in that order and are valid
    metric names."""
    low, high = ELONGATION_BANDS
    if elongation < low:
        return f"1.0-{low}"
    return f"{low}-{high}" if elongation < high else f"{high}-inf"


def colour_index(colour: np.ndarray, palette: np.ndarray) -> int:
    """The palette entry nearest in direction (cosine) to ``colour [3]``: the same entry for a
    colour scaled by the lighting."""
    unit = palette / np.linalg.norm(palette, axis=1, keepdims=True)
    return int((unit @ (colour / max(float(np.linalg.norm(colour)), 1e-12))).argmax())


def axes(segment: np.ndarray) -> tuple[float, float]:
    """The principal axis of a segment's pixels [H, W] (bool): its angle in degrees from the
    image's x axis, in [0, 180), and its elongation, the ratio of the pixels' standard deviations
    along and across it (1 for a segment with no preferred direction)."""
    ys, xs = np.nonzero(segment)
    if len(xs) < 2:
        return 0.0, 1.0
    covariance = np.cov(np.stack([xs, ys]).astype(np.float64))
    values, vectors = np.linalg.eigh(covariance)  # ascending
    major = vectors[:, 1]
    angle = float(np.degrees(np.arctan2(major[1], major[0])) % 180.0)
    return angle, float(np.sqrt(values[1] / max(values[0], 1e-12)))


def object_segments(frames: torch.Tensor, labels: torch.Tensor, palette: np.ndarray) -> list[dict]:
    """One row per object segment of frames [N, 3, H, W] (0-1) with labels [N, H, W]: ``frame``,
    ``label``, ``shape`` (its slot's name), ``colour`` (palette index), ``pixels``, its
    :func:`axes` (``angle``, ``elongation``) and :func:`elongation_band`."""
    rows = []
    images = frames.permute(0, 2, 3, 1).double().numpy()
    for n, (img, lab) in enumerate(zip(images, labels.numpy())):
        own = dict(zip(*reversed(reference_colours(img, lab))))  # label -> its own colour
        for label in range(1, len(SLOT_NAMES) + 1):
            segment = lab == label
            if segment.any():
                colour = colour_index(own[label], palette)
                angle, elongation = axes(segment)
                rows.append(
                    {
                        "frame": n,
                        "label": label,
                        "shape": SLOT_NAMES[label - 1],
                        "colour": colour,
                        "pixels": int(segment.sum()),
                        "angle": angle,
                        "elongation": elongation,
                        "elongation_band": elongation_band(elongation),
                    }
                )
    return rows


def colour_masks(frames: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """The nearest-colour segmentation of frames [N, 3, H, W] as one-hot masks [N, L, H, W], one
    channel per segmentation label (0 to the pusher's)."""
    images = frames.permute(0, 2, 3, 1).double().numpy()
    nearest = np.stack([nearest_colour_labels(i, lab) for i, lab in zip(images, labels.numpy())])
    one_hot = torch.nn.functional.one_hot(torch.from_numpy(nearest), PUSHER_LABEL + 1)
    return one_hot.permute(0, 3, 1, 2).float()


def with_ious(rows: list[dict], labels: torch.Tensor, masks: dict[str, torch.Tensor]) -> list[dict]:
    """``rows`` with each decoding's best-slot IoU (``iou_<name>``) for masks [N, K, H, W]."""
    objects = tuple(range(1, len(SLOT_NAMES) + 1))
    ious = {name: best_slot_iou(labels, m, objects) for name, m in masks.items()}
    return [
        r | {f"iou_{name}": float(iou[r["frame"], r["label"] - 1]) for name, iou in ious.items()}
        for r in rows
    ]


def grouped(rows: list[dict], key: str, decoding: str) -> dict:
    """Per value of ``key``: the segments' count, mean IoU and share found under ``decoding``."""
    groups = defaultdict(list)
    for r in rows:
        groups[r[key]].append(r[f"iou_{decoding}"])
    return {
        value: {
            "count": len(v),
            "iou": float(np.mean(v)),
            "found": float(np.mean(np.asarray(v) >= FOUND)),
        }
        for value, v in sorted(groups.items())
    }


def colour_name(index: int, palette: np.ndarray) -> str:
    """A palette entry as ``#rrggbb``."""
    return "#" + "".join(f"{round(255 * c):02x}" for c in palette[index])


def report(name: str, rows: list[dict], palette: np.ndarray) -> str:
    """One state's table: every shape and colour with its count, the IoU and found share of a
    sample and of the means, the optimised means' IoU (when scored) and the nearest-colour
    segmentation's IoU."""
    optimised = bool(rows) and "iou_optimised" in rows[0]
    extra = " IoU optimised |" if optimised else ""
    lines = [
        f"{name}: {len(rows)} object segments",
        "| group | n | IoU sample | found sample | IoU means | found means |"
        + extra
        + " IoU colours |",
        "|---|---|---|---|---|---|---|" + ("---|" if optimised else ""),
    ]
    decodings = ("sample", "means", "colours") + (("optimised",) if optimised else ())
    for key in ("shape", "colour", "elongation_band"):
        groups = {d: grouped(rows, key, d) for d in decodings}
        for value, s in groups["sample"].items():
            m, c = groups["means"][value], groups["colours"][value]
            label = colour_name(value, palette) if key == "colour" else value
            label = f"elongation {label}" if key == "elongation_band" else label
            o = f" {groups['optimised'][value]['iou']:.2f} |" if optimised else ""
            lines.append(
                f"| {label} | {s['count']} | {s['iou']:.2f} | {s['found']:.2f} |"
                f" {m['iou']:.2f} | {m['found']:.2f} |{o} {c['iou']:.2f} |"
            )
    return "\n".join(lines)


def optimised_masks(model, frames, lam: torch.Tensor, step: int, args) -> torch.Tensor:
    """The masks [N, K, H, W] of the refined means ``lam [N, K, 2D]`` after
    ``--optimise-steps`` of Adam on discovery's loss of each frame, the model untouched
    (:func:`inference_gap.optimised_latents`): what the trained decoder draws at the best latents
    near those inference found."""
    mean, raw = lam.chunk(2, dim=-1)
    steps = args.optimise_steps
    z = optimised_latents(
        model, frames, mean, softplus_std(raw), step, steps, args.optimise_lr, steps
    )
    with torch.no_grad():
        return model.decode(z[steps])[1].exp()[:, :, 0]


def state_rows(path: Path, args) -> list[dict]:
    """Every object segment of the held-out frames with its IoUs under one state."""
    state = probe.read_probe_state(path, "STATE", ("step", "model", "args"))
    saved = saved_arguments(path, state)
    frames, labels = probe.held_out_frames(args.video or saved.video, args.eval_frames)
    model = trained_model(path, state, saved, frames.shape[-1])
    step = int(state["step"])
    torch.manual_seed(0)  # the first refinement step samples
    sample, means, lams = [], [], []
    for start in range(0, len(frames), 32):
        with torch.enable_grad():  # the refinement's inputs hold the loss's gradient
            out = probe.discover(model, frames[start : start + 32], saved.iterations, step)
        sample.append(out["mask_logprobs"].detach().exp()[:, :, 0])
        lams.append(out["lam"].detach())
        with torch.no_grad():
            means.append(model.masks_of_means(lams[-1]))
    rows = object_segments(frames, labels, PALETTES[args.palette])
    masks = {"sample": torch.cat(sample), "means": torch.cat(means)}
    if args.optimise_steps:
        masks["optimised"] = optimised_masks(model, frames, torch.cat(lams), step, args)
    rows = with_ious(rows, labels, masks | {"colours": colour_masks(frames, labels)})
    return [{"state": str(path), "step": step, **r} for r in rows]


def main(argv: list[str] | None = None) -> None:
    parser = state_file_parser(__doc__.split("\n\n")[0])
    parser.add_argument(
        "--palette",
        choices=tuple(PALETTES),
        default="simple",
        help="the scene's palette (simple: the simple scene's six colours)",
    )
    parser.add_argument(
        "--optimise-steps",
        type=int,
        default=0,
        help="also score the refined means after this many steps of Adam on each frame's loss",
    )
    parser.add_argument("--optimise-lr", type=float, default=0.05, help="Adam's rate on z")
    args = parser.parse_args(argv)
    if args.eval_frames < 1:
        raise SystemExit(f"--eval-frames {args.eval_frames}: out of range (at least 1)")
    if args.optimise_steps < 0 or not args.optimise_lr > 0:
        raise SystemExit(
            f"--optimise-steps {args.optimise_steps} / --optimise-lr {args.optimise_lr}: "
            "the steps at least 0, the rate above 0"
        )
    refuse_missing_states(args.states)
    rows = []
    for path in args.states:
        rows += (new := state_rows(path, args))
        print(report(path.stem, new, PALETTES[args.palette]), flush=True)
    if args.out is not None:
        atomic_write(args.out, lambda f: json.dump(rows, f, indent=1), mode="w")


if __name__ == "__main__":
    main()
