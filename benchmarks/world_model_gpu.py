"""The object-centric SSM at the paper's scale on an accelerator, in one short run a GPU machine
executes as is: seconds per training step, peak accelerator memory and the J = 5 / J = 1 ratio.

Paper scale (``configs/ocssm/paper_scale.yaml`` + ``ssm_paper_scale.yaml``): 64 x 64 frames, batch
16, K = 6 slots of 64 dims, I = 4 / 2 refinement steps, 32-channel 5 x 5 decoder and refinement
convolutions, the authors' initialisation; rollouts of 1 frame (the first curriculum stage) and 8
(the last). Data are random frames (the step's cost does not depend on their content). Each
configuration runs ``--steps`` timed steps after ``--warmup`` steps; the whole run stops early,
saying so, when ``--budget-s`` is spent, so it ends in under 8 minutes by default.

    .venv/bin/python benchmarks/world_model_gpu.py                   # on the machine's GPU
    .venv/bin/python benchmarks/world_model_gpu.py --device cpu --tiny --steps 2   # a smoke run
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

PAPER = dict(
    slots=6,
    latent_dim=64,
    image_size=64,
    refinement_steps=(4, 2),
    decoder_channels=32,
    decoder_kernel=5,
    refinement_channels=32,
    refinement_kernel=3,
    hidden=128,
    weight_init="xavier_small",
    geco_target=[[0, -25500.0]],
)
TINY = dict(
    slots=3,
    latent_dim=8,
    image_size=16,
    refinement_steps=(2, 1),
    decoder_channels=8,
    decoder_kernel=3,
    refinement_channels=8,
    refinement_kernel=3,
    hidden=16,
    weight_init="xavier_small",
    geco_target=[[0, -500.0]],
)


def synchronise(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def measure(
    rollouts: int, horizon: int, args, device: torch.device, deadline: float
) -> dict | None:
    """Median seconds per step and peak memory of ours with J = ``rollouts``, or None past the deadline."""
    from lightning_modules.object_centric_ssm import ObjectCentricSSM

    if time.monotonic() > deadline:
        return None
    torch.manual_seed(0)
    settings = TINY if args.tiny else PAPER
    model = ObjectCentricSSM(**settings, train_rollouts=[[0, rollouts]]).to(device)
    optimiser = torch.optim.Adam(model.parameters(), lr=3e-4)
    size = settings["image_size"]
    images = torch.rand(args.batch, 2 + horizon, 3, size, size, device=device)
    actions = torch.randn(args.batch, 2 + horizon, 4, device=device)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    times = []
    for i in range(args.warmup + args.steps):
        if time.monotonic() > deadline:
            break
        synchronise(device)
        start = time.perf_counter()
        optimiser.zero_grad(set_to_none=True)
        model.loss(images, actions, horizon, step=0)["loss"].backward()
        optimiser.step()
        synchronise(device)
        if i >= args.warmup:
            times.append(time.perf_counter() - start)
    if not times:
        return None
    peak = (
        torch.cuda.max_memory_allocated(device) / 2**30 if device.type == "cuda" else float("nan")
    )
    return {"seconds": statistics.median(times), "steps": len(times), "peak_gib": peak}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--steps", type=int, default=50, help="timed steps per configuration")
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument(
        "--budget-s", type=float, default=420.0, help="stop measuring after this many seconds"
    )
    parser.add_argument(
        "--tiny", action="store_true", help="a tiny model (a smoke run on any machine)"
    )
    args = parser.parse_args(argv)
    device = torch.device(args.device)
    deadline = time.monotonic() + args.budget_s
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
    scale = "tiny" if args.tiny else "paper"
    print(
        f"device {name}, {scale} scale, batch {args.batch}, {args.steps} timed steps after {args.warmup}"
    )
    results = {}
    for horizon in (1, 8):
        for rollouts in (1, 5):
            result = measure(rollouts, horizon, args, device, deadline)
            if result is None:
                print(
                    f"  J = {rollouts}, rollout {horizon}: not measured (the {args.budget_s:.0f} s budget is spent)"
                )
                continue
            results[rollouts, horizon] = result
            print(
                f"  J = {rollouts}, rollout {horizon}: {result['seconds']:.3f} s/step over {result['steps']} steps, "
                f"peak memory {result['peak_gib']:.2f} GiB",
                flush=True,
            )
        if (1, horizon) in results and (5, horizon) in results:
            ratio = results[5, horizon]["seconds"] / results[1, horizon]["seconds"]
            print(f"  rollout {horizon}: J = 5 / J = 1 = {ratio:.2f}x (target <= 1.5x)")


if __name__ == "__main__":
    main()
