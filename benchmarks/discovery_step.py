"""Seconds per training step of the discovery probe (``scripts/discovery_probe.py``), per thread count.

A step is the probe's own ``train_step``: discovery (eq. 2, refined ``--iterations`` times) on a
batch of random frames, the backward pass of its weighted loss, gradient clipping, Adam and the
GECO update. The model is the probe's own (``discovery_probe.build_model`` from the probe's defaults
and the options below), on random frames of ``--image-size``; the data's content does not change
a step's cost. Each thread count runs in a fresh process (``torch.set_num_threads`` is set
before any work), and each reports the median of ``--repeats`` steps after ``--warmup``.

It says how many steps "N minutes of this machine" buy: one probe alone with every core, against
one thread each for probes run side by side.

    .venv/bin/python benchmarks/discovery_step.py --threads 1 2 --slots 5 --iterations 6 \\
        --mixture pixel --decoder-channels 16
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import discovery_probe as probe  # noqa: E402


def step_seconds(args: argparse.Namespace, threads: int) -> dict:
    """Median seconds per probe training step with ``threads`` intra-op threads."""
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = probe.build_model(args, args.image_size)
    optimiser = torch.optim.Adam(model.parameters(), lr=args.lr)
    frames = torch.rand(args.batch, 3, args.image_size, args.image_size)
    times = []
    for step in range(1, args.warmup + args.repeats + 1):
        start = time.perf_counter()
        probe.train_step(model, optimiser, frames, args.iterations, step)
        if step > args.warmup:
            times.append(time.perf_counter() - start)
    return {"threads": threads, "median_s": statistics.median(times), "steps": len(times)}


def benchmark_parser() -> argparse.ArgumentParser:
    """The probe's own options (the model they describe) and the benchmark's."""
    parser = probe.probe_parser()
    parser.description = __doc__.split("\n\n")[0]
    for action in parser._actions:  # the probe needs a video; the benchmark draws its frames
        if action.dest == "video":
            action.required = False
    parser.add_argument("--image-size", type=int, default=16)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=40)
    return parser


def main(argv: list[str] | None = None) -> None:
    args = benchmark_parser().parse_args(argv)
    for name in ("image_size", "warmup", "repeats"):
        if getattr(args, name) < (0 if name == "warmup" else 1):
            raise SystemExit(f"--{name.replace('_', '-')} {getattr(args, name)}: out of range")
    if any(t < 1 for t in args.threads):
        raise SystemExit(f"--threads {args.threads}: each >= 1")
    context = mp.get_context("spawn")  # a fresh process per thread count
    rows = []
    for threads in args.threads:
        with context.Pool(1) as pool:
            rows.append(pool.apply(step_seconds, (args, threads)))
    base = rows[0]["median_s"]
    print(
        f"discovery step: {args.image_size} x {args.image_size}, K = {args.slots}, "
        f"I = {args.iterations}, {args.decoder_channels} channels, "
        f"{args.decoder_kernel} x {args.decoder_kernel}, batch {args.batch}, {args.mixture} mixture"
    )
    print("| threads | s / step (median) | steps in 90 min | speed-up |")
    print("|---|---|---|---|")
    for row in rows:
        s = row["median_s"]
        print(f"| {row['threads']} | {s:.3f} | {int(90 * 60 / s):,} | {base / s:.2f}x |")


if __name__ == "__main__":
    main()
