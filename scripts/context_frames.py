"""How well does a world model segment each context frame, and what spoils the later ones?

Scores a Lightning checkpoint of the object-centric SSM (ours or OP3-style) on its data's
validation or test clips: the foreground ARI of each context frame's slot masks, decoded from a
sample and from the refined posteriors' means, and of the second frame discovered afresh from the
t = 0 prior (``discovered``: what the filter would give if it ignored the dynamics) and of the
dynamics' prediction of it before refinement (``predicted``). Options swap
one part of the filter of the later frames (eq. 2 from the dynamics' prediction) at a time:
``--later-steps`` refinement steps, ``--later-prior dynamics`` (the dynamics' own variance for the
prior and guess), ``--later-prior still`` (the dynamics' mean replaced by the previous frame's
sample), ``--later-std`` (a fixed std for them); the first frame is left as trained.
``--discovery-from`` scores instead a fresh model of the checkpoint's shape with only a discovery
state loaded (``model.discovery_from``: the start of a world model's training).

    MUJOCO_GL=egl .venv/bin/python scripts/context_frames.py \\
        checkpoints/<sweep>/<child>/epoch=72-step=4000.ckpt --split test --later-steps 6
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from torch.distributions import Normal

from lightning_modules.checkpoint_file import read_checkpoint, saved_init_args
from lightning_modules.components.variance import raw_for_std, softplus_std
from lightning_modules.metrics.segmentation import foreground_ari
from lightning_modules.object_centric_ssm import ObjectCentricSSM


def swap_later_prior(model: ObjectCentricSSM, prior: str, std: float | None) -> None:
    """Change how the frames after the first start their refinement (the first is left as is)."""
    if prior == "dynamics":
        model.hparams.discovery_prior = "dynamics"
    elif prior == "still":
        predict = model.dynamics.forward

        def still(z, action, state):
            _, raw, state = predict(z, action, state)
            return z, raw, state  # the previous frame's sample as the prediction

        model.dynamics.forward = still
    if std is not None:
        trained = model.discovery_raw_variance.detach().clone()
        first = model.first_frame_prior

        def first_as_trained(batch: int):
            later = model.discovery_raw_variance.detach().clone()
            with torch.no_grad():
                model.discovery_raw_variance.copy_(trained)
            prior, guess = first(batch)  # copies, not views, of the trained variance
            prior, guess = Normal(prior.loc.clone(), prior.scale.clone()), guess.clone()
            with torch.no_grad():
                model.discovery_raw_variance.copy_(later)
            return prior, guess

        model.first_frame_prior = first_as_trained
        with torch.no_grad():
            model.discovery_raw_variance.fill_(raw_for_std(std))


def frame_scores(model: ObjectCentricSSM, batches, samples: int = 0) -> dict[str, float]:
    """Mean fg-ARI over the clips of ``batches`` (dicts with ``image``, ``action``, ``mask``):
    ``sample_t<i>`` / ``mean_t<i>`` for each context frame i, ``discovered_t1`` for the second
    frame discovered from the t = 0 prior with the first frame's refinement steps, and
    ``predicted_t1`` for the dynamics' prediction of it from the first frame's sample, decoded
    before any refinement (what the filter starts from); with ``samples`` J, also
    ``predicted_best_of_<J>_t1``, the best of J draws of the dynamics' distribution by the next
    frame's NLL (the rollout BMR keeps), decoded."""
    scores: dict[str, list[torch.Tensor]] = {}
    for batch in batches:
        images, actions, truth = batch["image"], batch["action"], batch["mask"]
        masks = model.context_masks(images, actions)
        for kind in ("sample", "mean"):
            for t in range(masks[kind].shape[1]):
                ari = foreground_ari(truth[:, t], masks[kind][:, t])
                scores.setdefault(f"{kind}_t{t}", []).append(ari)
        with torch.enable_grad():
            prior, guess = model.first_frame_prior(images.shape[0])
            steps = model.hparams.refinement_steps[0]
            found = model.discover(images[:, 1], prior, guess, steps, 10**9)
        masks = model.masks_of_means(found["lam"].detach())
        scores.setdefault("discovered_t1", []).append(foreground_ari(truth[:, 1], masks))
        with torch.enable_grad():
            first, state = model.infer_context(images, actions, 10**9, 1)
        with torch.no_grad():
            z = first[0]["z"].detach()
            predicted, raw, _ = model.dynamics(z, actions[:, 0], state.detach())
            masks = model.decode(predicted)[1].exp()[:, :, 0]
            scores.setdefault("predicted_t1", []).append(foreground_ari(truth[:, 1], masks))
            if samples:  # the best of J draws of p_D by the next frame's NLL, as BMR picks
                draws = predicted + softplus_std(raw) * torch.randn(samples, *predicted.shape)
                rgb, logprobs = model.decode(draws.flatten(0, 1))
                target = images[:, 1].expand(samples, *images[:, 1].shape).flatten(0, 1)
                nll = model.image_nll(target, rgb, logprobs).view(samples, -1)
                best = nll.argmin(0)
                masks = logprobs.exp()[:, :, 0].unflatten(0, (samples, -1))
                masks = masks[best, torch.arange(len(best))]
                scores.setdefault(f"predicted_best_of_{samples}_t1", []).append(
                    foreground_ari(truth[:, 1], masks)
                )
    return {k: float(torch.cat(v).nanmean()) for k, v in scores.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", type=Path, help="a fit's .ckpt of an object-centric SSM")
    parser.add_argument(
        "--discovery-from",
        type=Path,
        default=None,
        help="score a fresh model of the checkpoint's shape with only this discovery state loaded",
    )
    parser.add_argument("--split", choices=["val", "test"], default="test", help="which clips")
    parser.add_argument("--batches", type=int, default=10, help="batches of the split scored")
    parser.add_argument(
        "--later-steps",
        type=int,
        default=None,
        help="refinement steps of the later frames (default: the checkpoint's own)",
    )
    parser.add_argument(
        "--later-prior",
        choices=["own", "dynamics", "still"],
        default="own",
        help="the later frames' prior and guess: as trained, the dynamics' own variance, or the "
        "previous frame's sample for the dynamics' mean",
    )
    parser.add_argument(
        "--later-std",
        type=float,
        default=None,
        help="a fixed std for the later frames' prior and guess instead of the trained one",
    )
    parser.add_argument("--samples", type=int, default=5, help="J draws of p_D (0: none)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the posteriors' draws")
    parser.add_argument("--out", type=Path, default=None, help="also write the scores as JSON")
    args = parser.parse_args()
    if args.batches < 1 or (args.later_steps is not None and args.later_steps < 1):
        raise SystemExit("--batches and --later-steps: whole numbers >= 1")
    if args.samples < 0:
        raise SystemExit(f"--samples {args.samples}: a whole number >= 0")
    if args.later_std is not None and not args.later_std > 0.0032:
        raise SystemExit(f"--later-std {args.later_std}: a standard deviation above 0.0032")
    from datamodules.video import VideoDataModule

    checkpoint = read_checkpoint(args.checkpoint, "checkpoint")
    hparams = saved_init_args(checkpoint, "hyper_parameters", args.checkpoint)
    data = saved_init_args(checkpoint, "datamodule_hyper_parameters", args.checkpoint)
    hparams.pop("discovery_from", None)
    if args.later_steps is not None:
        hparams["refinement_steps"] = (hparams["refinement_steps"][0], args.later_steps)
    try:
        model = ObjectCentricSSM(**hparams)
    except TypeError as error:
        raise SystemExit(f"{args.checkpoint}: not an object-centric SSM's ({error})") from error
    if args.discovery_from is not None:
        model.load_part(str(args.discovery_from))
    else:
        model.load_state_dict(checkpoint["state_dict"])
    swap_later_prior(model, args.later_prior, args.later_std)
    model.eval()
    datamodule = VideoDataModule(**data)
    datamodule.setup("fit" if args.split == "val" else "test")
    loader = datamodule.val_dataloader() if args.split == "val" else datamodule.test_dataloader()
    torch.manual_seed(args.seed)
    batches = (b for i, b in enumerate(loader) if i < args.batches)
    scores = frame_scores(model, batches, args.samples)
    source = args.discovery_from or f"{args.checkpoint} (step {checkpoint.get('global_step')})"
    print(f"{source}, {args.split} clips:")
    for key, value in scores.items():
        print(f"  fg-ARI {key:14s} {value:.3f}")
    if args.out is not None:
        from datamodules.formats.dataset_cache import atomic_write

        text = json.dumps({"source": str(source), **vars(args), **scores}, default=str, indent=1)
        atomic_write(args.out, lambda handle: handle.write(text.encode()))


if __name__ == "__main__":
    main()
