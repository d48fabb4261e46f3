"""How much of discovery's shortfall is inference's, and how much the decoder's?

Scores a discovery-probe state (``discovery_probe.py --resume`` file) on the probe's held-out test
frames three ways, always decoding the posteriors' means so that the rows compare:

1. as trained: the refinement network run for the probe's own ``--iterations`` (eq. 2);
2. with other numbers of refinement steps (``--iterations``): does the learnt refinement keep
   improving the posterior past the steps it was trained for, as an optimiser would?
3. with the posterior means optimised by gradient on each test frame, decoder and refinement
   network frozen (``--optimise-steps``): the training objective of discovery (the KL to the
   t = 0 prior N(0, 1), at the refined posteriors' std, plus GECO's weight times the NLL, eq. 3)
   descended from the amortised means. What this reaches is what the trained decoder can draw;
   the difference from row 1 is the amortisation gap, the rest of the way to a decoder given the
   answer (``decoder_oracle.py``) is the decoder's.

Each row gives fg-ARI, the objects' and the gripper's best-slot IoU, the table slot's weight on the
plain table, the NLL and the KL a frame. The table is printed and, with ``--out``, written as
JSON (atomically).

    .venv/bin/python scripts/inference_gap.py checkpoints/ocssm-probe/NAME.pt \\
        --iterations 2 4 --optimise-steps 300 --out logs/gap.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from torch.distributions import Normal, kl_divergence

from datamodules.formats.dataset_cache import atomic_write
from lightning_modules.components.variance import softplus_std
from lightning_modules.metrics.segmentation import background_slot_weight, foreground_ari
from lightning_modules.object_centric_ssm import ObjectCentricSSM
from lightning_modules.objectives.schedule import schedule_value

sys.path.insert(0, str(Path(__file__).resolve().parent))
import discovery_probe as probe  # noqa: E402


def saved_arguments(path: Path, state: dict) -> argparse.Namespace:
    """The probe arguments a state was written with, typed by the probe's own parser (an
    argument added to the probe after the state was written takes the value it ran at); values
    the parser refuses stop here, naming the file."""
    saved = {**probe.ADDED_ARGUMENTS, **state["args"]}
    parser = probe.probe_parser()
    flags = {a.dest: a for a in parser._actions if a.option_strings}
    argv = []
    for name, value in saved.items():
        action = flags.get(name)
        if action is None:
            raise SystemExit(f"{path}: saved argument {name!r} is not one of the probe's")
        option = action.option_strings[-1]
        if action.nargs == 0:  # a flag: saved as True / False
            if value not in ("True", "False"):
                raise SystemExit(f"{path}: saved argument {name!r} = {value!r}, not True/False")
            argv += [option] if value == "True" else []
        elif value != "None":
            argv += [option, value]
    try:
        return parser.parse_args(argv)
    except SystemExit as error:  # argparse has printed what it refused
        raise SystemExit(f"{path}: its saved arguments do not parse (see above)") from error


def trained_model(path: Path, state: dict, args: argparse.Namespace, size: int) -> ObjectCentricSSM:
    """The state's model (its --decoder-kernel, slots, GECO's weight, ...) for ``size`` frames."""
    model = probe.build_model(args, size)
    try:
        model.load_state_dict(state["model"])
    except (RuntimeError, TypeError, AttributeError) as error:
        raise SystemExit(f"{path}: its model does not fit its own arguments: {error}") from error
    return model.eval()


def amortised_posteriors(model, frames, iterations: int, step: int, batch: int = 32):
    """The posteriors' (mean, std) [N, K, D] after ``iterations`` steps of eq. 2."""
    means, stds = [], []
    for start in range(0, len(frames), batch):
        with torch.enable_grad():  # the refinement's inputs hold the loss's gradient
            lam = probe.discover(model, frames[start : start + batch], iterations, step)["lam"]
        mean, raw = lam.detach().chunk(2, dim=-1)
        means.append(mean)
        stds.append(softplus_std(raw))
    return torch.cat(means), torch.cat(stds)


def objective_terms(model: ObjectCentricSSM, frames, z, std):
    """(mask log-probabilities, NLL [N], KL [N]) at the latents ``z`` (decoded as they are) with
    posterior std ``std``, the KL to the model's t = 0 prior."""
    rgb, mask_logprobs = model.decode(z)
    prior, _ = model.first_frame_prior(z.shape[0])
    kl = kl_divergence(Normal(z, std), prior).sum(dim=(1, 2))
    return mask_logprobs, model.image_nll(frames, rgb, mask_logprobs), kl


def weighted(model: ObjectCentricSSM, nll, kl, step: int) -> torch.Tensor:
    """Discovery's loss a frame from its terms: beta KL + GECO's weight x NLL (C dropped)."""
    return schedule_value(model.kl_schedule, step) * kl + model.geco.nll_weight(step) * nll


def objective(model: ObjectCentricSSM, frames, z, std, step: int) -> torch.Tensor:
    """Discovery's loss a frame [N] at the latents ``z`` with posterior std ``std``: beta
    KL(N(z, std) || N(0, 1)) + GECO's weight x NLL (the constant C dropped)."""
    _, nll, kl = objective_terms(model, frames, z, std)
    return weighted(model, nll, kl, step)


def optimised_latents(model, frames, mean, std, step: int, steps: int, lr: float, every: int):
    """Adam on the means alone (the model untouched) for ``steps`` steps from ``mean``; returns
    {steps done: means} at 0, every ``every`` steps and at the end."""
    z = mean.clone().requires_grad_(True)
    adam = torch.optim.Adam([z], lr=lr)
    kept = {0: mean.clone()}
    for done in range(1, steps + 1):
        loss = objective(model, frames, z, std, step).sum()
        (grad,) = torch.autograd.grad(loss, z)
        z.grad = grad
        adam.step()
        if done % every == 0 or done == steps:
            kept[done] = z.detach().clone()
    return kept


def scores(model, frames, labels, z, std, step: int) -> dict[str, float]:
    """fg-ARI, best-slot IoUs, the table slot's weight on the plain table, NLL, KL and the loss a
    frame, decoding the latents ``z`` as they are."""
    with torch.no_grad():
        mask_logprobs, nll, kl = objective_terms(model, frames, z, std)
        loss = weighted(model, nll, kl, step)
    masks = mask_logprobs.exp()[:, :, 0]
    segments = probe.segment_scores(labels, masks)
    return {
        "fg_ari": foreground_ari(labels, masks).mean().item(),
        "object_iou": segments["object_iou"],
        "pusher_iou": segments["pusher_iou"],
        "background_weight_plain": background_slot_weight(labels, masks).nanmean().item(),
        "nll": nll.mean().item(),
        "kl": kl.mean().item(),
        "loss": loss.mean().item(),
    }


def gap_rows(path: Path, args: argparse.Namespace) -> list[dict]:
    """The rows of one state: its trained refinement, the other ``--iterations``, then the
    optimised means."""
    state = probe.read_probe_state(path, "STATE", ("step", "model", "args"))
    saved = saved_arguments(path, state)
    frames, labels = probe.held_out_frames(args.video or saved.video, args.eval_frames)
    model = trained_model(path, state, saved, frames.shape[-1])
    step = int(state["step"])
    rows = []
    torch.manual_seed(0)  # the first refinement step samples
    for iterations in dict.fromkeys([saved.iterations, *args.iterations]):
        mean, std = amortised_posteriors(model, frames, iterations, step)
        if iterations == saved.iterations:
            start, start_std = mean, std
        row = {"latents": f"refined, I = {iterations}", "iterations": iterations}
        rows.append(row | scores(model, frames, labels, mean, std, step))
    started = time.perf_counter()
    kept = optimised_latents(
        model, frames, start, start_std, step, args.optimise_steps, args.optimise_lr, args.every
    )
    for done, z in kept.items():
        if done:
            row = {"latents": f"optimised, {done} steps", "optimise_steps": done}
            rows.append(row | scores(model, frames, labels, z, start_std, step))
    seconds = time.perf_counter() - started
    return [{"state": str(path), "step": step, **r, "optimise_seconds": seconds} for r in rows]


COLUMNS = ("fg_ari", "object_iou", "pusher_iou", "background_weight_plain", "nll", "kl", "loss")


def table(rows: list[dict]) -> str:
    """The rows as a Markdown table."""
    lines = ["| state | step | latents | " + " | ".join(COLUMNS) + " |"]
    lines.append("|" + "---|" * (3 + len(COLUMNS)))
    for r in rows:
        values = " | ".join(f"{r[c]:.3f}" if abs(r[c]) < 10 else f"{r[c]:.0f}" for c in COLUMNS)
        lines.append(f"| {Path(r['state']).stem} | {r['step']} | {r['latents']} | {values} |")
    return "\n".join(lines)


def state_file_parser(description: str) -> argparse.ArgumentParser:
    """The command line every script that scores saved probe states shares: the state files,
    ``--video`` (default: each state's own), ``--eval-frames`` and ``--out`` (JSON rows)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("states", type=Path, nargs="+", help="discovery-probe state files")
    parser.add_argument("--video", type=Path, default=None, help="default: each state's own")
    parser.add_argument("--eval-frames", type=int, default=128)
    parser.add_argument("--out", type=Path, default=None, help="also write the rows here (JSON)")
    return parser


def refuse_missing_states(states: list[Path]) -> None:
    """Stop before any work when a state file does not exist, naming each missing one."""
    missing = [str(p) for p in states if not p.exists()]
    if missing:
        raise SystemExit(f"no such state file: {', '.join(missing)}")


def main() -> None:
    parser = state_file_parser(__doc__.split("\n\n")[0])
    parser.add_argument(
        "--iterations", type=int, nargs="*", default=[], help="other refinement step counts"
    )
    parser.add_argument("--optimise-steps", type=int, default=300)
    parser.add_argument("--optimise-lr", type=float, default=0.05, help="Adam's rate on z")
    parser.add_argument("--every", type=int, default=100, help="score the optimised means every")
    args = parser.parse_args()
    for name in ("eval_frames", "optimise_steps", "every"):
        if getattr(args, name) < (0 if name == "optimise_steps" else 1):
            raise SystemExit(f"--{name.replace('_', '-')} {getattr(args, name)}: out of range")
    if any(i < 1 for i in args.iterations):
        raise SystemExit(f"--iterations {args.iterations}: each >= 1")
    refuse_missing_states(args.states)
    rows = []
    for path in args.states:
        rows += (new := gap_rows(path, args))
        print(table(new), flush=True)
    if args.out is not None:
        atomic_write(args.out, lambda f: json.dump(rows, f, indent=1), mode="w")


if __name__ == "__main__":
    main()
