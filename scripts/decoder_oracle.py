"""A decoder given the answer: can the object-centric SSM's decoder and likelihood segment a frame
when each slot's latent *is* a ground-truth segment?

A check that can fail, isolating the decoder and the mixture likelihood from inference. Each
slot's latent is a fixed summary of one segment of MuJoCo's ground-truth segmentation (slot 1: the
table; slots 2..K: the foreground segments by id, padded with zeros when fewer): whether it is
present, its centroid and spread in the decoder's coordinates, its pixel share and mean colour
(9 numbers). Only the spatial broadcast decoder is trained, on the asymmetric mixture NLL of
:mod:`lightning_modules.objectives.image_likelihood` (the model's own likelihood), with the model's
initialisation. Every ``--eval-every`` steps: the foreground ARI of its masks and the NLL on
held-out test frames, as an MLflow run (experiment ``ocssm-decoder-oracle``).

If the masks then match the objects (fg-ARI near 1) and the NLL falls well below the background-
only solution that discovery settles in, the decoder can represent the segmentation and the
likelihood rewards it: what fails in discovery is inference putting the objects into z.

At the end it also scores the test frames' objects by elongation band
(``object_iou_elongation_<band>``, :func:`objects_found.elongation_band`): whether the decoder
draws long segments as well as round ones.

    .venv/bin/python scripts/decoder_oracle.py --video data/video-<key>/video.h5 --steps 3000
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import matplotlib.pyplot as plt
import mlflow
import numpy as np
import torch

from datamodules.formats.dataset_cache import atomic_write
from datamodules.sims.push_scene import SIMPLE_PALETTE
from intentlab.tracking_store import use_experiment
from lightning_modules.components.broadcast_decoder import SpatialBroadcastDecoder
from lightning_modules.components.weight_init import xavier_normal_small
from lightning_modules.metrics.segmentation import foreground_ari, mask_entropy
from lightning_modules.objectives.image_likelihood import gaussian_mixture_nll, slot_log_sigmas
from lightning_modules.plots.video import slot_decomposition_strip

FEATURES = 9  # present, centroid x / y, spread x / y, pixel share, mean r / g / b
# with --orientation a tenth: the covariance of x and y (with the spreads, the segment's direction)


def segment_latents(
    frames: torch.Tensor, labels: torch.Tensor, slots: int, orientation: bool = False
) -> torch.Tensor:
    """``frames [N, 3, H, W]``, ``labels [N, H, W]`` (0 the table) -> ``[N, slots, 9]``: slot 0
    the table, slots 1.. the foreground segments in id order (zeros where a frame has fewer; a
    frame with more than ``slots - 1`` raises, naming the count). With ``orientation`` a tenth
    feature, the pixels' covariance of x and y: a spread in x and y alone does not tell a bar
    lying along one diagonal from one along the other."""
    n, _, h, w = frames.shape
    ys = torch.linspace(-1.0, 1.0, h).view(h, 1).expand(h, w)
    xs = torch.linspace(-1.0, 1.0, w).view(1, w).expand(h, w)
    out = torch.zeros(n, slots, FEATURES + int(orientation))
    for i in range(n):
        ids = [0] + [int(v) for v in torch.unique(labels[i]) if int(v) != 0]
        if len(ids) > slots:
            raise ValueError(
                f"frame {i} has {len(ids) - 1} foreground segments; --slots must be >= {len(ids)}"
            )
        for slot, segment in enumerate(ids):
            where = labels[i] == segment
            weight = where.float() / where.sum()
            cx, cy = (weight * xs).sum(), (weight * ys).sum()
            sx = ((weight * (xs - cx) ** 2).sum()).sqrt()
            sy = ((weight * (ys - cy) ** 2).sum()).sqrt()
            colour = (frames[i] * weight).sum((1, 2))
            features = [torch.tensor(1.0), cx, cy, sx, sy, where.float().mean()]
            out[i, slot, :FEATURES] = torch.cat([torch.stack(features), colour])
            if orientation:
                out[i, slot, FEATURES] = (weight * (xs - cx) * (ys - cy)).sum()
    return out


def decode(decoder: SpatialBroadcastDecoder, latents: torch.Tensor):
    """``latents [N, K, F]`` -> (rgb [N, K, 3, H, W], mask log-probabilities [N, K, 1, H, W])."""
    n, k, f = latents.shape
    rgb, logits = decoder(latents.reshape(n * k, f))
    size = rgb.shape[-1]
    logits = logits.view(n, k, 1, size, size)
    return rgb.view(n, k, 3, size, size), torch.log_softmax(logits, dim=1)


def noisy(
    latents: torch.Tensor, std: float, generator: torch.Generator | None = None
) -> torch.Tensor:
    """``latents`` plus independent N(0, std^2) noise drawn from ``generator`` (torch's global
    one when None); the same tensor when ``std`` is 0."""
    if std == 0:
        return latents
    noise = torch.randn(latents.shape, generator=generator, dtype=latents.dtype)
    return latents + std * noise


def noisy_scores(decoder, frames, labels, latents, log_sigmas, args) -> dict[str, float]:
    """fg-ARI and NLL of the decoder on one noisy draw of the test frames' latents (a fixed
    generator, so every evaluation draws the same noise): how well it draws the segments from
    latents sampled as a posterior's are."""
    draw = noisy(latents, args.latent_noise, torch.Generator().manual_seed(4321))
    rgb, mask_logprobs = decode(decoder, draw)
    nll = gaussian_mixture_nll(frames, rgb, mask_logprobs, log_sigmas, args.mixture)
    return {
        "noisy_fg_ari": foreground_ari(labels, mask_logprobs.exp()[:, :, 0]).mean().item(),
        "noisy_nll": nll.mean().item(),
    }


def gradient_inference(
    decoder: SpatialBroadcastDecoder,
    frames: torch.Tensor,
    slots: int,
    steps: int,
    lr: float = 0.05,
    seed: int = 0,
    mixture: str = "channel",
    features: int = FEATURES,
) -> torch.Tensor:
    """Inference without a refinement network: Adam on each frame's slot latents, from a draw of
    N(0, 1) (the model's t = 0 prior, which also breaks the slots' symmetry), minimising the
    mixture NLL + 0.5 ||z||^2 (the MAP objective under that prior) through the frozen decoder.
    Returns the latents ``[N, slots, features]``. Iterative amortized inference learns to take such
    steps; if plain gradient steps do not reach the segments, a learned refinement has little to
    imitate."""
    generator = torch.Generator().manual_seed(seed)
    z = torch.randn(frames.shape[0], slots, features, generator=generator).requires_grad_(True)
    optimiser = torch.optim.Adam([z], lr=lr)
    log_sigmas = slot_log_sigmas(slots)
    decoder.requires_grad_(False)
    for _ in range(steps):
        rgb, mask_logprobs = decode(decoder, z)
        loss = gaussian_mixture_nll(frames, rgb, mask_logprobs, log_sigmas, mixture).sum()
        loss = loss + 0.5 * z.pow(2).sum()
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
    decoder.requires_grad_(True)
    return z.detach()


def by_elongation(frames, labels, masks) -> dict[str, dict]:
    """The objects' best-slot IoU and found share under ``masks [N, K, H, W]`` in the
    elongation bands of :func:`objects_found.elongation_band`."""
    from objects_found import grouped, object_segments, with_ious

    rows = object_segments(frames, labels, SIMPLE_PALETTE)
    return grouped(with_ious(rows, labels, {"oracle": masks}), "elongation_band", "oracle")


def main() -> None:
    from discovery_probe import (  # shared
        add_shared_arguments,
        load_frames,
        nll_by_kind,
        segment_scores,
    )

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_shared_arguments(parser, first_layer="factorised", eval_every=500)
    parser.add_argument(
        "--save-decoder",
        type=Path,
        default=None,
        help="write the trained decoder's weights here (discovery_probe.py --decoder-from)",
    )
    parser.add_argument(
        "--decoder-from",
        type=Path,
        default=None,
        help="start from a saved decoder (--save-decoder); with --steps 0 only evaluate it",
    )
    parser.add_argument(
        "--latent-noise",
        type=float,
        default=0.0,
        help="train on each latent plus N(0, s^2) noise, s this value (0: exact latents), so "
        "the decoder also draws the segments from sampled latents, as the posterior's are; "
        "evaluation decodes both the exact latents and one noisy draw (noisy_fg_ari, noisy_nll)",
    )
    parser.add_argument(
        "--gradient-inference",
        type=int,
        default=0,
        help="after training, this many Adam steps on the test frames' latents from N(0, 1) "
        "through the frozen decoder (logged as gradient_inference_fg_ari / _nll)",
    )
    parser.add_argument(
        "--orientation",
        action="store_true",
        help="give each latent a tenth feature, its segment's covariance of x and y, so that the "
        "answer holds a bar's direction",
    )
    args = parser.parse_args()
    if args.latent_noise < 0:
        raise SystemExit(f"--latent-noise {args.latent_noise}: a standard deviation, >= 0")

    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    train, train_labels, test, test_labels = load_frames(args.video, args.eval_frames, rng)
    train_z = segment_latents(train, train_labels, args.slots, args.orientation)
    test_z = segment_latents(test, test_labels, args.slots, args.orientation)
    decoder = SpatialBroadcastDecoder(
        test_z.shape[-1],
        train.shape[-1],
        args.decoder_channels,
        kernel_size=args.decoder_kernel,
        first_layer=args.decoder_first_layer,
    )
    if args.weight_init == "xavier_small":
        xavier_normal_small(decoder)
    if args.decoder_from is not None:  # tensors only; a mismatch names the file and the flags
        from discovery_probe import load_decoder

        load_decoder(decoder, args.decoder_from)
    log_sigmas = slot_log_sigmas(args.slots)
    optimiser = torch.optim.Adam(decoder.parameters(), lr=args.lr)
    use_experiment("ocssm-decoder-oracle")
    started = time.perf_counter()
    with mlflow.start_run(run_name=args.run_name):
        mlflow.log_params({k: str(v) for k, v in vars(args).items()})
        for step in range(args.steps + 1):
            if step > 0:
                index = torch.from_numpy(rng.integers(0, len(train), args.batch))
                rgb, mask_logprobs = decode(decoder, noisy(train_z[index], args.latent_noise))
                loss = gaussian_mixture_nll(
                    train[index], rgb, mask_logprobs, log_sigmas, args.mixture
                ).mean()
                optimiser.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(decoder.parameters(), 5.0)
                optimiser.step()
            if step % args.eval_every == 0 and step > 0 or step == args.steps:
                with torch.no_grad():
                    rgb, mask_logprobs = decode(decoder, test_z)
                    nll = gaussian_mixture_nll(test, rgb, mask_logprobs, log_sigmas, args.mixture)
                    masks = mask_logprobs.exp()
                    metrics = {
                        "fg_ari": foreground_ari(test_labels, masks[:, :, 0]).mean().item(),
                        "mask_entropy": mask_entropy(masks[:, :, 0]).mean().item(),
                        "nll": nll.mean().item(),
                        **segment_scores(test_labels, masks[:, :, 0]),
                        **nll_by_kind(test_labels, test, rgb, mask_logprobs, log_sigmas),
                        "seconds": time.perf_counter() - started,
                    }
                    if args.latent_noise > 0:
                        metrics.update(
                            noisy_scores(decoder, test, test_labels, test_z, log_sigmas, args)
                        )
                mlflow.log_metrics(metrics, step=step)
                line = (
                    f"step {step:6d}  {metrics['seconds']:6.0f} s  fg-ARI {metrics['fg_ari']:.3f}  "
                    f"mask entropy {metrics['mask_entropy']:.3f}  NLL {metrics['nll']:8.0f}"
                )
                if "noisy_fg_ari" in metrics:
                    line += (
                        f"  noisy fg-ARI {metrics['noisy_fg_ari']:.3f}  "
                        f"noisy NLL {metrics['noisy_nll']:8.0f}"
                    )
                print(line, flush=True)
        title = f"decoder given the answer, {args.steps} steps"
        figure = slot_decomposition_strip(
            test[:8], (masks * rgb).sum(1)[:8], masks[:8], rgb[:8], title=title
        )
        mlflow.log_figure(figure, "slots_oracle.png")
        elongation = by_elongation(test, test_labels, masks[:, :, 0])
        mlflow.log_metrics(
            {f"object_iou_elongation_{band}": v["iou"] for band, v in elongation.items()}
        )
        for band, v in elongation.items():
            print(
                f"elongation {band}: {v['count']} objects, IoU {v['iou']:.3f}, found {v['found']:.2f}"
            )
        if args.figure is not None:
            figure.savefig(args.figure, dpi=120, bbox_inches="tight")
        plt.close(figure)
        if args.gradient_inference > 0:
            z = gradient_inference(
                decoder,
                test,
                args.slots,
                args.gradient_inference,
                mixture=args.mixture,
                features=test_z.shape[-1],
            )
            with torch.no_grad():
                rgb, mask_logprobs = decode(decoder, z)
                found = {
                    "gradient_inference_fg_ari": foreground_ari(
                        test_labels, mask_logprobs.exp()[:, :, 0]
                    )
                    .mean()
                    .item(),
                    "gradient_inference_nll": gaussian_mixture_nll(
                        test, rgb, mask_logprobs, log_sigmas, args.mixture
                    )
                    .mean()
                    .item(),
                }
            mlflow.log_metrics(found)
            print(
                f"gradient inference, {args.gradient_inference} steps from N(0, 1): "
                f"fg-ARI {found['gradient_inference_fg_ari']:.3f}  "
                f"NLL {found['gradient_inference_nll']:8.0f}",
                flush=True,
            )
    if args.save_decoder is not None:
        args.save_decoder.parent.mkdir(parents=True, exist_ok=True)
        state = decoder.state_dict()  # atomic: a stopped run leaves no half-written file
        atomic_write(args.save_decoder, lambda handle: torch.save(state, handle))


if __name__ == "__main__":
    main()
