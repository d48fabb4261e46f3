"""Cost of the video world models, each configuration measured in a fresh process.

* decoder: forward + backward milliseconds per slot-frame of the spatial broadcast decoder, the
  project's factorised first layer (Linear(z) + conv(coordinates)) against the plain layer that
  convolves the tiled latent, at the given image size / width / kernel;
* training step (forward + backward of the whole loss) of ours with J = 5 and J = 1 rollouts,
  OP3-style and the VRNN at the CPU scale of ``configs/ocssm/base.yaml``, for rollout lengths 1
  (the first curriculum stage) and ``--rollout``, with the process's peak resident memory; ours
  also with NCHW convolutions (``channels_last: false``, the code before channels-last), the same
  maths, for the step time before and after;
* the J rollouts batched (one ``roll_out`` over B x J) against a loop of J single rollouts;
* sampling ``--futures`` test rollouts per clip.

The J rollouts are batched, so J = 5 should cost at most 1.5x J = 1 where the hardware runs the
bigger batch in parallel (a GPU); on a CPU whose cores are already busy with one rollout the
extra rollouts' convolutions cost their FLOPs, and the ratio approaches the ratio of decoded
slot-frames, printed beside it.

    .venv/bin/python benchmarks/world_model_step.py [--image-size 32] [--channels 16] [--kernel 3]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import statistics
import time

import torch

from lightning_modules.components.broadcast_decoder import SpatialBroadcastDecoder


def median_seconds(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


REFINEMENT_STEPS = (3, 2)  # I at t = 0, I at 0 < t < T (configs/ocssm/base.yaml)
# J of each SSM configuration; "NCHW" is ours before channels-last convolutions (the same maths)
SSM_ROLLOUTS = {"ours J=5": 5, "ours J=5 NCHW": 5, "ours J=1": 1, "op3": 1}


def build(name: str, args):
    from lightning_modules.conditional_vrnn import ConditionalVRNN
    from lightning_modules.object_centric_ssm import ObjectCentricSSM

    common = dict(
        image_size=args.image_size,
        decoder_channels=args.channels,
        decoder_kernel=args.kernel,
        eval_rollouts=args.futures,
    )
    if name == "vrnn":
        return ConditionalVRNN(latent_dim=32, hidden=128, geco_target=[[0, -3500.0]], **common)
    ssm = dict(
        slots=args.slots,
        latent_dim=32,
        refinement_steps=REFINEMENT_STEPS,
        refinement_channels=16,
        hidden=64,
        geco_target=[[0, -6500.0]],
        train_rollouts=[[0, SSM_ROLLOUTS[name]]],
        **common,
    )
    if name == "op3":
        return ObjectCentricSSM(**ssm, discovery_prior="dynamics", rollout_objective="mean")
    return ObjectCentricSSM(**ssm, channels_last="NCHW" not in name)


def step_worker(name: str, rollout: int, args, queue) -> None:
    """Median training-step seconds, peak RSS (MiB) before and after stepping, sampling seconds per clip."""
    torch.manual_seed(0)
    model = build(name, args)
    images = torch.rand(args.batch, 2 + rollout, 3, args.image_size, args.image_size)
    actions = torch.randn(args.batch, 2 + rollout, 4)
    model.train()
    before = peak_rss_mib()

    def step():
        model.zero_grad()
        model.loss(images, actions, rollout, step=0)["loss"].backward()

    seconds = median_seconds(step, args.repeats)
    peak = peak_rss_mib()
    sample = None
    if rollout == args.rollout:
        model.eval()
        sample = (
            median_seconds(lambda: model.sample_rollouts(images, actions, rollout, args.futures), 1)
            / args.batch
        )
    queue.put((seconds, before, peak, sample))


def rollout_worker(args, queue) -> None:
    """Forward + backward of J = 5 rollouts of ``--rollout`` frames: batched against a loop."""
    torch.manual_seed(0)
    model = build("ours J=5", args)
    b, k, d, h = args.batch, args.slots, 32, args.rollout
    images = torch.rand(b, 2 + h, 3, args.image_size, args.image_size)
    actions = torch.randn(b, 2 + h, 4)
    z = torch.randn(b, k, d, requires_grad=True)
    state = model.dynamics.initial_state(b, k, z.device, z.dtype)
    targets = images[:, 2:]

    def batched():
        model.zero_grad()
        model.roll_out(z, state, actions, 2, h, 5, targets=targets)["nll"].sum().backward()

    def looped():
        model.zero_grad()
        nll = [model.roll_out(z, state, actions, 2, h, 1, targets=targets)["nll"] for _ in range(5)]
        torch.cat(nll, dim=1).sum().backward()

    queue.put((median_seconds(batched, args.repeats), median_seconds(looped, args.repeats)))


def in_fresh_process(target, *args):
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    worker = ctx.Process(target=target, args=(*args, queue))
    worker.start()
    result = queue.get()
    worker.join()
    return result


def decoded_slot_frames(name: str, rollout: int, args) -> int | None:
    """Slot-frames one SSM training step decodes: B x K x (refinement steps + J x rollout)."""
    j = SSM_ROLLOUTS.get(name)
    return None if j is None else args.batch * args.slots * (sum(REFINEMENT_STEPS) + j * rollout)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--image-size", type=int, default=32)
    parser.add_argument("--channels", type=int, default=16)
    parser.add_argument("--kernel", type=int, default=3)
    parser.add_argument("--slots", type=int, default=4)
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument("--rollout", type=int, default=4)
    parser.add_argument("--futures", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    torch.manual_seed(0)
    print(f"torch threads: {torch.get_num_threads()}")

    latent, n = 32, 128
    decoders = {
        layer: SpatialBroadcastDecoder(
            latent, args.image_size, args.channels, kernel_size=args.kernel, first_layer=layer
        )
        for layer in ("factorised", "tiled")
    }
    z = torch.randn(n, latent, requires_grad=True)
    factorised_ms, tiled_ms = (
        median_seconds(lambda d=d: sum(o.sum() for o in d(z)).backward(), 3) / n * 1e3
        for d in decoders.values()
    )
    print(
        f"decoder {args.image_size}x{args.image_size}, {args.channels} ch, {args.kernel}x{args.kernel}: "
        f"factorised {factorised_ms:.2f} ms / slot-frame, tiled {tiled_ms:.2f} ms, ratio {tiled_ms / factorised_ms:.2f}"
    )

    print(
        f"training step, batch {args.batch}, K = {args.slots} (median of {args.repeats}); peak RSS of a fresh process"
    )
    steps = {}
    for rollout in sorted({1, args.rollout}):
        for name in ("ours J=5 NCHW", "ours J=5", "ours J=1", "op3", "vrnn"):
            seconds, before, peak, sample = in_fresh_process(step_worker, name, rollout, args)
            steps[name, rollout] = seconds
            frames = decoded_slot_frames(name, rollout, args)
            line = (
                f"  {name:13s} rollout {rollout}: {seconds:5.2f} s/step, peak RSS {peak:5.0f} MiB "
                f"({peak - before:+.0f} MiB over the built model)"
            )
            if frames:
                line += f", {frames} slot-frames decoded"
            if sample is not None:
                line += f"; {args.futures} test futures {sample:.2f} s per clip"
            print(line)
        ratio = steps["ours J=5", rollout] / steps["ours J=1", rollout]
        work = decoded_slot_frames("ours J=5", rollout, args) / decoded_slot_frames(
            "ours J=1", rollout, args
        )
        print(
            f"  rollout {rollout}: J = 5 / J = 1 step time {ratio:.2f}x "
            f"(target <= 1.5x; decoded slot-frames {work:.2f}x); channels-last against NCHW "
            f"{steps['ours J=5 NCHW', rollout] / steps['ours J=5', rollout]:.2f}x faster"
        )
    batched, looped = in_fresh_process(rollout_worker, args)
    print(
        f"J = 5 rollouts of {args.rollout} frames, forward + backward: batched {batched:.3f} s, "
        f"loop of 5 single rollouts {looped:.3f} s (batched / loop {batched / looped:.2f})"
    )


if __name__ == "__main__":
    main()
