"""Does the object-centric SSM's discovery segment the scene at all, at a given scale?

Discovery alone, outside the video model: the model's iterative amortized inference of one frame
(eq. 2 with the t = 0 prior N(0, 1) and guess lambda_0, refined ``--iterations`` times, i / I
weighted, GECO on the NLL) trained on single frames of the generated video, with no dynamics and no
rollouts. Every ``--eval-every`` steps it reports the foreground ARI of the slot masks on held-out
test frames against MuJoCo's ground-truth segmentation, the mask entropy, the NLL and the KL, and
logs them as an MLflow run (experiment ``ocssm-discovery-probe``) with every argument as a
parameter. Discovery is where slots have to take the objects; if it does not segment here, no
rollout objective will make the full model segment.

    .venv/bin/intentlab data video --episodes 192 --test_episodes 16 --image_size 32 --simple true
    .venv/bin/python scripts/discovery_probe.py --video data/video-<key>/video.h5 \\
        --decoder-first-layer tiled --weight-init xavier_small --steps 3000
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

import matplotlib.pyplot as plt
import mlflow
import numpy as np
import torch

from datamodules.formats.dataset_cache import atomic_write
from datamodules.formats.towel_pick_h5 import TowelPickFile
from datamodules.sims.push_scene import PUSHER_LABEL, SLOT_NAMES
from intentlab.tracking_store import use_experiment
from lightning_modules.checkpoint_file import read_weights_only
from lightning_modules.components.broadcast_decoder import widened_state
from lightning_modules.components.variance import softplus_std
from lightning_modules.metrics.segmentation import (
    background_edge,
    background_slot_weight,
    best_slot_iou,
    foreground_ari,
    mask_entropy,
    share_in_background_slot,
)
from lightning_modules.object_centric_ssm import ObjectCentricSSM
from lightning_modules.objectives.image_likelihood import MIXTURES, gaussian_mixture_nll_map
from lightning_modules.plots.video import slot_decomposition_strip


def frames_of(video: TowelPickFile, split: str, limit: int | None, rng: np.random.Generator):
    """Frames [N, 3, H, W] in [0, 1] and labels [N, H, W] of a split (``limit`` at random)."""
    imgs, _ = video.split(split).load()  # [T, E, H, W, 3] uint8
    masks = video.split(split).load_masks()
    t, e = imgs.shape[:2]
    index = np.arange(t * e)
    if limit is not None and limit < len(index):
        index = np.sort(rng.choice(index, limit, replace=False))
    imgs = np.asarray(imgs).reshape(t * e, *imgs.shape[2:])[index]
    labels = None if masks is None else np.asarray(masks).reshape(t * e, *masks.shape[2:])[index]
    frames = torch.from_numpy(imgs).permute(0, 3, 1, 2).float() / 255.0
    return frames, None if labels is None else torch.from_numpy(labels.astype(np.int64))


def add_shared_arguments(parser: argparse.ArgumentParser, first_layer: str, eval_every: int):
    """The options this probe and ``decoder_oracle.py`` share: data, slots, decoder, optimiser,
    evaluation and output."""
    parser.add_argument("--video", type=Path, required=True, help="generated video.h5 with masks")
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--slots", type=int, default=4)
    parser.add_argument("--decoder-channels", type=int, default=16)
    parser.add_argument("--decoder-kernel", type=int, default=3)
    parser.add_argument(
        "--decoder-first-layer", choices=["factorised", "tiled"], default=first_layer
    )
    parser.add_argument(
        "--weight-init", choices=["pytorch", "xavier_small"], default="xavier_small"
    )
    parser.add_argument("--lr", type=float, default=3e-4)
    parser.add_argument(
        "--mixture",
        choices=MIXTURES,
        default="channel",
        help="the likelihood's slot mixture: per colour channel (the authors' code) or per "
        "pixel (the paper's equation, IODINE, GENESIS)",
    )
    parser.add_argument("--eval-every", type=int, default=eval_every)
    parser.add_argument("--eval-frames", type=int, default=128)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--run-name", default=None)
    parser.add_argument("--figure", type=Path, default=None, help="also write the figure here")


def load_frames(path: Path, eval_frames: int, rng: np.random.Generator):
    """(train frames, their labels, ``eval_frames`` held-out test frames, their labels) of a
    generated video; the test frames are the same for every probe (a fixed generator). A file
    without ground-truth masks is refused, naming it."""
    train, train_labels = frames_of(TowelPickFile(path), "train", None, rng)
    test, test_labels = held_out_frames(path, eval_frames)
    if train_labels is None:
        raise no_masks(path)
    return train, train_labels, test, test_labels


def held_out_frames(path: Path, eval_frames: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The ``eval_frames`` held-out test frames of a generated video and their labels, the same
    for every probe (a fixed generator); a file without ground-truth masks is refused."""
    test, test_labels = frames_of(
        TowelPickFile(path), "test", eval_frames, np.random.default_rng(1234)
    )
    if test_labels is None:
        raise no_masks(path)
    return test, test_labels


def no_masks(path: Path) -> SystemExit:
    """The refusal of a video without ground-truth masks, naming it and the fix."""
    return SystemExit(f"{path}: no 'masks' dataset; generate the video with intentlab data video")


def discover(model: ObjectCentricSSM, images: torch.Tensor, steps: int, step: int) -> dict:
    """Eq. 2 at t = 0 on a batch of frames (the model's own discovery)."""
    prior, guess = model.first_frame_prior(images.shape[0])
    return model.discover(images, prior, guess, steps, step)


OBJECT_LABELS = tuple(range(1, len(SLOT_NAMES) + 1))


def segment_scores(labels: torch.Tensor, masks: torch.Tensor) -> dict[str, float]:
    """Per kind of ground-truth segment, the best slot's IoU (``pusher_iou``, ``object_iou``:
    which parts of the scene have a slot of their own) and the fraction of segments a slot covers
    at IoU >= 0.5 (``pusher_found``, ``objects_found``), over frames ``labels [N, H, W]`` and
    slot masks ``masks [N, K, H, W]``; and the mean share of a segment's pixels drawn in the
    background's slot (``pusher_in_background``, ``objects_in_background``: what the background
    has swallowed)."""
    segments = (PUSHER_LABEL, *OBJECT_LABELS)
    iou = best_slot_iou(labels, masks, segments)
    pusher, objects = iou[:, 0], iou[:, 1:].flatten()
    pusher, objects = pusher[~pusher.isnan()], objects[~objects.isnan()]
    swallowed = share_in_background_slot(labels, masks, segments)
    return {
        "pusher_iou": pusher.mean().item(),
        "object_iou": objects.mean().item(),
        "pusher_found": (pusher >= 0.5).float().mean().item(),
        "objects_found": (objects >= 0.5).float().mean().item(),
        "pusher_in_background": swallowed[:, 0].nanmean().item(),
        "objects_in_background": swallowed[:, 1:].nanmean().item(),
    }


SEGMENT_KINDS = {"background": (0,), "pusher": (PUSHER_LABEL,), "objects": OBJECT_LABELS}


def nll_by_kind(labels, frames, rgb, mask_logprobs, log_sigmas) -> dict[str, float]:
    """Where the NLL is paid: the mean NLL a pixel (nats, summed over its colour channels) on
    background, pusher and object pixels (``nll_<kind>_<mixture>``), and on the background
    split into its edge (next to a part, :func:`background_edge`) and the plain table
    (``nll_background_edge_*``, ``nll_background_plain_*``), under each slot mixture of
    :data:`MIXTURES` whichever one the model trains with, for frames [N, 3, H, W], labels
    [N, H, W] and the model's rgb [N, K, 3, H, W] and mask_logprobs [N, K, 1, H, W]. A kind
    absent from every frame scores NaN."""
    regions = {kind: torch.isin(labels, torch.tensor(v)) for kind, v in SEGMENT_KINDS.items()}
    edge = background_edge(labels)
    regions["background_edge"], regions["background_plain"] = edge, regions["background"] & ~edge
    scores = {}
    for mixture in MIXTURES:
        nll = gaussian_mixture_nll_map(frames, rgb, mask_logprobs, log_sigmas, mixture)
        for kind, where in regions.items():
            scores[f"nll_{kind}_{mixture}"] = nll[where].mean().item()
    return scores


def evaluate(model, frames, labels, iterations: int, step: int, batch: int) -> dict[str, float]:
    """Scores of discovery on held-out frames: fg-ARI, mask entropy, NLL, KL, the posteriors'
    mean std after refinement (``posterior_std``) and the learnt sigma_O they start from
    (``sigma_o``), :func:`segment_scores`, the table's slot's mask weight on the plain table
    (``background_weight_plain``, :func:`background_slot_weight`) and :func:`nll_by_kind`.

    The slot masks scored are those decoded from a sample of the refined posteriors, as training
    decodes them; ``fg_ari_mean`` scores the masks decoded from the refined posteriors' means
    instead (the same refinement, without the last sample's noise)."""
    aris, aris_mean, entropies, nlls, kls, rgbs, logprobs, stds = [], [], [], [], [], [], [], []
    for start in range(0, len(frames), batch):
        out = discover(model, frames[start : start + batch], iterations, step)
        rgbs.append(out["rgb"].detach())
        logprobs.append(out["mask_logprobs"].detach())
        masks = logprobs[-1].exp()[:, :, 0]
        aris.append(foreground_ari(labels[start : start + batch], masks))
        with torch.no_grad():
            mean_masks = model.masks_of_means(out["lam"].detach())
        aris_mean.append(foreground_ari(labels[start : start + batch], mean_masks))
        entropies.append(mask_entropy(masks))
        nlls.append(out["nll"].detach())
        kls.append(out["kl"].detach())
        stds.append(softplus_std(out["lam"].detach().chunk(2, dim=-1)[1]).flatten())
    mask_logprobs = torch.cat(logprobs)
    slot_masks = mask_logprobs.exp()[:, :, 0]  # every frame's, where ``masks`` is a batch's
    return {
        "fg_ari": torch.cat(aris).mean().item(),
        "fg_ari_mean": torch.cat(aris_mean).mean().item(),
        "mask_entropy": torch.cat(entropies).mean().item(),
        "nll": torch.cat(nlls).mean().item(),
        "kl": torch.cat(kls).mean().item(),
        "posterior_std": torch.cat(stds).mean().item(),
        "sigma_o": softplus_std(model.discovery_raw_variance.detach()).mean().item(),
        **segment_scores(labels, slot_masks),
        "background_weight_plain": background_slot_weight(labels, slot_masks).nanmean().item(),
        **nll_by_kind(labels, frames, torch.cat(rgbs), mask_logprobs, model.log_sigmas),
    }


def train_step(
    model: ObjectCentricSSM, optimiser, images: torch.Tensor, iterations: int, step: int
):
    """One training step of discovery on a batch of frames: eq. 2 refined ``iterations`` times,
    the backward pass of its weighted loss, gradient clipping at norm 5, the optimiser's step and
    GECO's update; returns discovery's outputs."""
    out = discover(model, images, iterations, step)
    optimiser.zero_grad(set_to_none=True)
    out["loss"].backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
    optimiser.step()
    model.geco.update(out["nll"].mean().detach(), step)
    return out


def decomposition_figure(model, frames, iterations: int, step: int, title: str):
    """Columns: 8 test frames; rows: frame, reconstruction, each slot's mask x RGB."""
    out = discover(model, frames[:8], iterations, step)
    masks, rgb = out["mask_logprobs"].detach().exp(), out["rgb"].detach()
    return slot_decomposition_strip(frames[:8], (masks * rgb).sum(1), masks, rgb, title=title)


def read_saved(path: Path, option: str):
    """A file the probe saved, read weights-only (tensors and plain values; nothing of it runs);
    an unreadable or unsafe file stops the probe with the file and the option named."""
    try:
        return read_weights_only(path, option)
    except (OSError, ValueError) as error:  # UnsafeCheckpointError is a ValueError
        raise SystemExit(str(error)) from error


def load_decoder(decoder: torch.nn.Module, path: Path) -> None:
    """Load saved weights (tensors only) into ``decoder``, naming the file and the mismatch."""
    state = read_saved(path, "--decoder-from")
    try:
        decoder.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as error:
        raise SystemExit(
            f"{path}: does not fit this decoder (check --latent-dim, --decoder-channels, "
            f"--decoder-kernel, --decoder-first-layer against the oracle run): {error}"
        ) from error


# arguments a resumed probe may change; every other one must equal the saved run's
FREE_ON_RESUME = {"steps", "minutes", "resume", "figure", "run_name", "evaluate_only"}
# arguments added after states were first written: a state without one was run at this value
ADDED_ARGUMENTS = {
    "mixture": "channel",
    "decoder_lr": "None",
    "model_from": "None",
    "discovery_std_init": "None",
    "kl_warmup": "0",
    "kl_warmup_weight": "0.0",
    "keep_optimiser": "False",
    "slot_sigma_first": "0.09",
    "slot_sigma_rest": "0.11",
}
STATE_FIELDS = ("step", "model", "optimiser", "numpy_rng", "torch_rng", "run_id", "seconds", "args")
# the arguments that shape the model's tensors: a --model-from state must share them
ARCHITECTURE = (
    "slots",
    "latent_dim",
    "hidden",
    "decoder_channels",
    "decoder_kernel",
    "decoder_first_layer",
    "refinement_channels",
    "refinement_kernel",
)


def parameter_groups(model: ObjectCentricSSM, decoder_lr: float | None):
    """Adam's parameter groups: all parameters at one rate when ``decoder_lr`` is None (the
    optimiser states of earlier probes hold this one group), else the decoder's at
    ``decoder_lr`` and the rest (refinement network, lambda_0) at the optimiser's default."""
    if decoder_lr is None:
        return list(model.parameters())
    if decoder_lr <= 0:
        raise SystemExit(f"--decoder-lr {decoder_lr}: a learning rate, > 0")
    decoder = {id(p) for p in model.decoder.parameters()}
    rest = [p for p in model.parameters() if id(p) not in decoder]
    return [{"params": rest}, {"params": list(model.decoder.parameters()), "lr": decoder_lr}]


def probe_arguments(args: argparse.Namespace) -> dict[str, str]:
    return {k: str(v) for k, v in vars(args).items() if k not in FREE_ON_RESUME}


def save_state(path: Path, model, optimiser, rng, step: int, run_id: str, seconds: float, args):
    """Everything the probe needs to go on after ``step`` exactly as if it had not stopped;
    written atomically (a stop mid-write keeps the last state)."""
    state = {
        "step": step,
        "model": model.state_dict(),
        "optimiser": optimiser.state_dict(),
        "numpy_rng": rng.bit_generator.state,
        "torch_rng": torch.get_rng_state(),
        "run_id": run_id,
        "seconds": seconds,
        "args": probe_arguments(args),
    }
    atomic_write(path, lambda handle: torch.save(state, handle))


def read_probe_state(path: Path, option: str, fields: tuple[str, ...]) -> dict:
    """A state file ``save_state`` wrote, read weights-only; one without any of ``fields`` is
    refused, naming the file and the fields it lacks."""
    state = read_saved(path, option)
    missing = [f for f in fields if not isinstance(state, dict) or f not in state]
    if missing:
        raise SystemExit(f"{path}: not a discovery-probe state (no {', '.join(missing)})")
    return state


def load_state(path: Path, args: argparse.Namespace) -> dict:
    """A state written by ``save_state`` (tensors and plain values only), checked against this
    run's arguments; any difference other than --steps is refused, naming the arguments."""
    state = read_probe_state(path, "--resume", STATE_FIELDS)
    now, saved = probe_arguments(args), {**ADDED_ARGUMENTS, **state["args"]}
    differing = sorted(k for k in now.keys() | saved.keys() if now.get(k) != saved.get(k))
    if differing:
        named = ", ".join(f"--{k.replace('_', '-')} {saved.get(k)}" for k in differing)
        raise SystemExit(
            f"{path}: written by a probe with other arguments ({named}); resume with those, "
            "or give a new --resume file"
        )
    return state


def kl_schedule(warmup: int, weight: float) -> list[list[float]]:
    """The model's ``kl_weight`` schedule for ``--kl-warmup`` steps at ``weight``, then 1."""
    if warmup < 0:
        raise SystemExit(f"--kl-warmup {warmup}: a number of steps, >= 0")
    if weight < 0:
        raise SystemExit(f"--kl-warmup-weight {weight}: a weight, >= 0")
    return [[0, 1.0]] if warmup == 0 else [[0, weight], [warmup, 1.0]]


def widened_model_state(weights: dict, kernel_size: int, decoder) -> dict:
    """A model's state with its ``kernel_size`` decoder carried into ``decoder``'s wider kernels
    (``widened_state``: the same image inside a border ring of ``layers - 1`` pixels)."""
    prefix = "decoder."
    narrow = {k[len(prefix) :]: v for k, v in weights.items() if k.startswith(prefix)}
    wide = widened_state(narrow, kernel_size, decoder)
    rest = {k: v for k, v in weights.items() if not k.startswith(prefix)}
    return {**rest, **{prefix + k: v for k, v in wide.items()}}


def load_model_from(
    path: Path, state: dict, model: ObjectCentricSSM, args: argparse.Namespace
) -> int:
    """Load the model (decoder, refinement network, lambda_0, GECO's state) of the probe state
    ``state``, read from ``path`` by :func:`read_probe_state`, into ``model`` for a new run, and
    return the step it was saved at (the new run counts on from it).

    The optimiser, the random streams and the MLflow run are the new run's own; only the
    architecture's arguments must equal the saved run's (any other, --freeze-decoder or --lr for
    example, may change: that is what the new run is for), except that --decoder-kernel may grow:
    the saved decoder is then widened (``widened_state``). A different architecture, or a file
    that is not a probe state, is refused naming the file and the arguments."""
    now = probe_arguments(args)
    saved_kernel = state["args"].get("decoder_kernel", now["decoder_kernel"])
    if not str(saved_kernel).isdigit():
        raise SystemExit(f"{path}: its decoder_kernel {saved_kernel!r} is not a kernel size")
    saved_kernel = int(saved_kernel)
    widen = saved_kernel < args.decoder_kernel
    differing = [
        k
        for k in ARCHITECTURE
        if state["args"].get(k) != now[k] and not (k == "decoder_kernel" and widen)
    ]
    if differing:
        named = ", ".join(f"--{k.replace('_', '-')} {state['args'].get(k)}" for k in differing)
        raise SystemExit(
            f"{path}: a model of another shape ({named}); start with those "
            "(only --decoder-kernel may grow)"
        )
    weights = state["model"]
    if widen:
        weights = widened_model_state(weights, saved_kernel, model.decoder)
        print(
            f"{path}: its {saved_kernel} x {saved_kernel} decoder widened to {args.decoder_kernel}"
        )
    try:
        model.load_state_dict(weights)
    except (RuntimeError, TypeError, AttributeError) as error:
        raise SystemExit(f"{path}: its model does not load into this probe's: {error}") from error
    return int(state["step"])


def load_optimiser_from(path: Path, state: dict, optimiser: torch.optim.Optimizer, args) -> None:
    """Load Adam's moments from the probe state ``state`` (read from ``path``) into
    ``optimiser``, keeping this run's learning rates (--lr, --decoder-lr): a change of rate is
    then the only change from the saved run. A widened decoder (moments of other shapes) or
    other parameter groups than the saved run's are refused, naming the file and the argument."""
    saved = {**ADDED_ARGUMENTS, **state["args"]}
    mismatched = {
        "decoder_kernel": saved["decoder_kernel"] != str(args.decoder_kernel),  # shapes
        "decoder_lr": (saved["decoder_lr"] == "None") != (args.decoder_lr is None),  # groups
    }
    differing = [name for name, differs in mismatched.items() if differs]
    if differing:
        name = differing[0]
        raise SystemExit(
            f"{path}: --keep-optimiser needs the saved run's parameter shapes and groups "
            f"(--{name.replace('_', '-')} {saved[name]} there, {getattr(args, name)} here)"
        )
    rates = [group["lr"] for group in optimiser.param_groups]
    try:
        optimiser.load_state_dict(state["optimiser"])
    except (ValueError, KeyError, TypeError) as error:
        raise SystemExit(f"{path}: its optimiser does not fit this probe's: {error}") from error
    for group, rate in zip(optimiser.param_groups, rates, strict=True):
        group["lr"] = rate  # load_state_dict brings the saved rates back; this run's are kept


def log_evaluation(model, test, labels, args: argparse.Namespace, step: int, started: float):
    """Score ``model`` on the test frames at ``step``: metrics and the slot figure into the active
    MLflow run, one line printed; returns the metrics."""
    metrics = evaluate(model, test, labels, args.iterations, step, 32)
    metrics["geco_weight"] = float(model.geco.weight)
    metrics["seconds"] = time.perf_counter() - started
    mlflow.log_metrics(metrics, step=step)
    print(
        f"step {step:6d}  {metrics['seconds']:7.0f} s  fg-ARI {metrics['fg_ari']:.3f}  "
        f"(means {metrics['fg_ari_mean']:.3f})  "
        f"mask entropy {metrics['mask_entropy']:.3f}  NLL {metrics['nll']:8.0f}  "
        f"KL {metrics['kl']:6.1f}  posterior std {metrics['posterior_std']:.3f}  "
        f"GECO weight {metrics['geco_weight']:.2f}  "
        f"IoU pusher {metrics['pusher_iou']:.2f} objects {metrics['object_iou']:.2f}",
        flush=True,
    )
    figure = decomposition_figure(
        model, test, args.iterations, step, f"discovery after {step} steps"
    )
    mlflow.log_figure(figure, f"slots_step{step:06d}.png")
    if args.figure is not None:
        figure.savefig(args.figure, dpi=120, bbox_inches="tight")
    plt.close(figure)
    return metrics


def probe_parser() -> argparse.ArgumentParser:
    """The probe's command line (also how ``inference_gap.py`` reads a saved state's arguments
    back with their types)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_shared_arguments(parser, first_layer="tiled", eval_every=250)
    parser.add_argument("--latent-dim", type=int, default=32)
    parser.add_argument("--iterations", type=int, default=3, help="refinement steps I")
    parser.add_argument("--refinement-channels", type=int, default=16)
    parser.add_argument("--refinement-kernel", type=int, default=3)
    parser.add_argument("--hidden", type=int, default=64)
    parser.add_argument("--geco-target", type=float, default=-6500.0, help="C per frame")
    parser.add_argument("--geco-warm-start", type=int, default=100)
    parser.add_argument("--geco-step-size", type=float, default=1e-6)
    parser.add_argument(
        "--decoder-from",
        type=Path,
        default=None,
        help="start the decoder from these weights (decoder_oracle.py --save-decoder; "
        "--latent-dim 9): does inference find the segments when the decoder can draw them?",
    )
    parser.add_argument(
        "--freeze-decoder",
        action="store_true",
        help="with --decoder-from: train only inference (refinement network, lambda_0), so "
        "the decoder cannot fall back to the table alone",
    )
    parser.add_argument(
        "--decoder-lr",
        type=float,
        default=None,
        help="Adam's learning rate for the decoder alone (default: --lr, one rate for all): "
        "does the decoder forget what it draws faster than inference learns to use it?",
    )
    parser.add_argument(
        "--discovery-std-init",
        type=float,
        default=None,
        help="the posterior's std sigma_O at step 0 (default: the authors' start, 1.15): do "
        "the first posteriors carry anything when their samples are not mostly noise?",
    )
    parser.add_argument(
        "--kl-warmup",
        type=int,
        default=0,
        help="steps before the KL term gets its full weight (0: from the start, the paper's)",
    )
    parser.add_argument(
        "--kl-warmup-weight",
        type=float,
        default=0.0,
        help="the KL term's weight during --kl-warmup",
    )
    parser.add_argument(
        "--slot-sigma-first",
        type=float,
        default=0.09,
        help="the likelihood's sigma for slot 1 (appendix B.2: 0.09, so that one slot takes the "
        "background); equal to --slot-sigma-rest makes the slots alike",
    )
    parser.add_argument(
        "--slot-sigma-rest", type=float, default=0.11, help="the sigma for slots 2..K"
    )
    parser.add_argument(
        "--model-from",
        type=Path,
        default=None,
        help="start from the model of another probe's state file (its --resume), in a new run "
        "that counts steps on from it with a fresh optimiser: for example a --freeze-decoder "
        "probe's state trained on with the decoder free",
    )
    parser.add_argument(
        "--keep-optimiser",
        action="store_true",
        help="with --model-from: carry its Adam moments over too, at this run's --lr, so that "
        "the learning rate is the one thing changed (does a lower rate lift a slow climb?)",
    )
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        help="state file, written at every evaluation; if it exists the probe goes on from it "
        "in the same MLflow run (same arguments; --steps may grow)",
    )
    parser.add_argument(
        "--minutes",
        type=float,
        default=None,
        help="a time budget: stop training once the run's clock (the logged seconds: every "
        "step and evaluation, summed over resumes) has passed this many minutes, and "
        "evaluate and save the state at that step; the goal's '90 minutes of this machine'",
    )
    parser.add_argument(
        "--evaluate-only",
        action="store_true",
        help="with --resume: score the saved state once (every metric, logged in its MLflow run "
        "at its step) and train nothing; for metrics added after the probe ran",
    )
    return parser


def build_model(args: argparse.Namespace, image_size: int) -> ObjectCentricSSM:
    """The untrained model the probe's arguments describe (discovery's part of it is used)."""
    sigmas = (args.slot_sigma_first, args.slot_sigma_rest)
    if min(sigmas) <= 0:
        raise SystemExit(
            f"--slot-sigma-first {sigmas[0]} / --slot-sigma-rest {sigmas[1]}: "
            "standard deviations, > 0"
        )
    return ObjectCentricSSM(
        slots=args.slots,
        latent_dim=args.latent_dim,
        image_size=image_size,
        refinement_steps=(args.iterations, 1),
        decoder_channels=args.decoder_channels,
        decoder_kernel=args.decoder_kernel,
        decoder_first_layer=args.decoder_first_layer,
        refinement_channels=args.refinement_channels,
        refinement_kernel=args.refinement_kernel,
        hidden=args.hidden,
        weight_init=args.weight_init,
        geco_target=[[0, args.geco_target]],
        geco_warm_start=args.geco_warm_start,
        geco_step_size=args.geco_step_size,
        mixture=args.mixture,
        slot_sigmas=sigmas,
        discovery_std_init=args.discovery_std_init,
        kl_weight=kl_schedule(args.kl_warmup, args.kl_warmup_weight),
    )


def main() -> None:
    args = probe_parser().parse_args()
    if args.evaluate_only and (args.resume is None or not args.resume.exists()):
        raise SystemExit("--evaluate-only needs --resume with an existing state file")
    if args.freeze_decoder and args.decoder_from is None and args.model_from is None:
        raise SystemExit(  # refused before any data is read
            "--freeze-decoder needs --decoder-from or --model-from (a decoder that can draw)"
        )
    kl_schedule(args.kl_warmup, args.kl_warmup_weight)  # refused before any data is read
    if args.minutes is not None and not args.minutes > 0:
        raise SystemExit(f"--minutes {args.minutes:g}: a time budget, > 0")
    if args.model_from is not None and args.decoder_from is not None:
        raise SystemExit("--model-from holds a decoder already; give it or --decoder-from")
    if args.keep_optimiser and args.model_from is None:
        raise SystemExit("--keep-optimiser needs --model-from (the state whose moments to keep)")
    # a resumed run's state holds everything: what it started from is not read again
    resuming = args.resume is not None and args.resume.exists()
    if args.model_from is not None and not args.model_from.exists() and not resuming:
        raise SystemExit(f"--model-from {args.model_from}: no such file")

    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    train, _, test, labels = load_frames(args.video, args.eval_frames, rng)
    model = build_model(args, train.shape[-1])
    first = 1
    if args.decoder_from is not None and not resuming:
        load_decoder(model.decoder, args.decoder_from)
    if args.model_from is not None and not resuming:  # read once: model and (kept) optimiser
        fields = ("step", "model", "args") + (("optimiser",) if args.keep_optimiser else ())
        saved_state = read_probe_state(args.model_from, "--model-from", fields)
        first = load_model_from(args.model_from, saved_state, model, args) + 1
        print(f"{args.model_from}: its model after step {first - 1}, trained on in a new run")
    if args.freeze_decoder:
        model.decoder.requires_grad_(False)  # z still gets its gradient through it
    optimiser = torch.optim.Adam(parameter_groups(model, args.decoder_lr), lr=args.lr)
    if args.keep_optimiser and not resuming:
        load_optimiser_from(args.model_from, saved_state, optimiser, args)
    run_id, offset = None, 0.0
    if resuming:
        state = load_state(args.resume, args)
        model.load_state_dict(state["model"])
        optimiser.load_state_dict(state["optimiser"])
        rng.bit_generator.state = state["numpy_rng"]
        torch.set_rng_state(state["torch_rng"])
        first, run_id, offset = state["step"] + 1, state["run_id"], state["seconds"]
        print(f"{args.resume}: resuming after step {state['step']}", flush=True)
    print(f"{torch.get_num_threads()} torch threads", flush=True)
    use_experiment("ocssm-discovery-probe")
    started = time.perf_counter() - offset
    # a stopped probe ends its MLflow run as failed instead of leaving it "running"
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    with mlflow.start_run(run_id=run_id, run_name=None if run_id else args.run_name) as run:
        if run_id is None:
            mlflow.log_params({k: str(v) for k, v in vars(args).items()})
            if args.model_from is not None:  # the new run's curve starts at the loaded model
                log_evaluation(model, test, labels, args, first - 1, started)
        if args.evaluate_only:
            metrics = evaluate(model, test, labels, args.iterations, first - 1, 32)
            mlflow.log_metrics(metrics, step=first - 1)
            print(f"step {first - 1}: " + "  ".join(f"{k} {v:.3f}" for k, v in metrics.items()))
            return
        if args.minutes is not None and offset >= 60 * args.minutes:  # a resume, budget spent
            print(
                f"--minutes {args.minutes:g}: spent already ({offset / 60:.1f} min to step "
                f"{first - 1}); nothing trained",
                flush=True,
            )
            return
        for step in range(first, args.steps + 1):
            index = torch.from_numpy(rng.integers(0, len(train), args.batch))
            train_step(model, optimiser, train[index], args.iterations, step)
            out_of_time = args.minutes is not None and (
                time.perf_counter() - started >= 60 * args.minutes
            )
            on_grid = step % args.eval_every == 0 or step == args.steps
            if on_grid or out_of_time:
                # an evaluation off the grid (the budget's end) leaves the random stream as an
                # unbroken run has it, so that a resume with a larger budget goes on the same way
                with torch.random.fork_rng(devices=[], enabled=not on_grid):
                    metrics = log_evaluation(model, test, labels, args, step, started)
                if args.resume is not None:
                    save_state(
                        args.resume,
                        model,
                        optimiser,
                        rng,
                        step,
                        run.info.run_id,
                        metrics["seconds"],
                        args,
                    )
            if out_of_time:
                print(f"--minutes {args.minutes:g}: the budget ends after step {step}", flush=True)
                break


if __name__ == "__main__":
    main()
