"""Traffic generator throughput and latent MA-AIRL training cost, measured in one run.

* generation: vehicle-steps per second of the full generator (highway-env stepping, births and
  deaths, per-frame recording with highway-env's neighbour queries, HighD conversion) against
  highway-env's raw road stepping (``Road.act`` + ``Road.step``) of the same traffic;
* training: time of one Algorithm 1 step (rollouts, L_D, L_G + L_Q, three optimiser steps) on a
  batch of scenes with 10, 50, 100 and 200 agents each, and the peak resident memory of a fresh
  process doing it, for the dense encoder (every agent attends to every other: O(N^2)) and the
  neighbourhood encoder (the k nearest, ``--neighbours``, default 8: linear in N), and the same
  with the encoders' activations recomputed in backward (``recompute_encodings``), in one run.
  The dense encoder is not run where its memory, its growth over the smallest size extrapolated as
  N^2 from the largest size measured, would pass ``--max-gib``.

    .venv/bin/python benchmarks/traffic_throughput.py [--seconds 20] [--batch 4] [--steps 16] [--neighbours 8]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import statistics
import time

import torch

from datamodules.sims.highway_traffic import HighwaySection, TrafficSettings, simulate_recording
from datamodules.sims.traffic_to_highd import highd_tables


def raw_stepping(settings: TrafficSettings, seed: int) -> float:
    section = HighwaySection(settings, seed)
    for _ in range(int(settings.warmup * settings.frame_rate)):
        section.step()
    vehicle_steps, t0 = 0, time.perf_counter()
    for _ in range(int(settings.duration * settings.frame_rate)):
        section.road.act()
        section.road.step(section.dt)
        vehicle_steps += len(section.road.vehicles)
    return vehicle_steps / (time.perf_counter() - t0)


def full_generation(settings: TrafficSettings, seed: int) -> tuple[float, int]:
    t0 = time.perf_counter()
    recording = simulate_recording(settings, seed, progress=False)
    highd_tables(recording, 1)
    elapsed = time.perf_counter() - t0
    # warm-up steps are generated too
    warm = settings.warmup / (settings.warmup + settings.duration)
    vehicle_steps = recording.alive_per_frame.sum() / (1 - warm)
    return vehicle_steps / elapsed, int(recording.alive_per_frame.mean())


def synthetic_batch(agents: int, batch: int, steps: int) -> dict:
    g = torch.Generator().manual_seed(agents)
    lane = torch.randint(0, 3, (batch, agents), generator=g).float()
    x0 = torch.rand(batch, agents, generator=g) * 380
    v = 22 + 6 * torch.rand(batch, agents, generator=g)
    t = torch.arange(steps).float()[None, :, None] * 0.2
    state = torch.stack(
        [
            x0[:, None] + v[:, None] * t,
            (2 + 4 * lane)[:, None].expand(-1, steps, -1),
            v[:, None].expand(-1, steps, -1),
            torch.zeros(batch, steps, agents),
        ],
        -1,
    )
    alive = torch.ones(batch, steps, agents, dtype=torch.bool)
    return {
        "state": state,
        "action": state[:, 1:] - state[:, :-1],
        "alive": alive,
        "ontology": alive.to(torch.int8),
        "train": torch.ones(batch, agents, dtype=torch.bool),
        "size": torch.tensor([4.5, 1.9]).expand(batch, agents, 2).clone(),
        "context": torch.tensor([0.0, 4.0, 8.0, 12.0]).expand(batch, 4).clone(),
    }


def train_step_worker(
    agents: int, batch: int, steps: int, repeats: int, neighbours, recompute: bool, queue
) -> None:
    from lightning_modules.latent_ma_airl import LatentMultiAgentAIRL

    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(
        latent_dim=4, hidden=64, neighbours=neighbours, recompute_encodings=recompute
    )
    model.action_std.copy_(torch.tensor([0.7, 0.2, 0.2, 0.4]))
    optimizers = model.configure_optimizers()
    data = synthetic_batch(agents, batch, steps)
    times = []
    for i in range(repeats + 1):
        t0 = time.perf_counter()
        model.update(data, optimizers)
        if i:
            times.append(time.perf_counter() - t0)
    queue.put((statistics.median(times), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--seconds", type=float, default=20.0, help="simulated seconds per measurement"
    )
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument("--steps", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--neighbours", type=int, default=8, help="k of the neighbourhood encoder")
    parser.add_argument(
        "--max-gib", type=float, default=16.0, help="skip a dense size estimated above this"
    )
    args = parser.parse_args()
    settings = TrafficSettings(duration=args.seconds, warmup=20.0)
    raw = raw_stepping(settings, seed=1)
    full, alive = full_generation(settings, seed=1)
    print(f"raw highway-env stepping: {raw:.0f} vehicle-steps/s (about {alive} vehicles alive)")
    print(f"full generator:           {full:.0f} vehicle-steps/s (recording + HighD conversion)")
    print(f"ratio full/raw = {full / raw:.2f}")
    ctx = mp.get_context("spawn")
    results: dict = {}
    k = args.neighbours
    for neighbours, recompute in ((None, False), (k, False), (k, True)):
        name = (
            "dense" if neighbours is None else f"{k} nearest" + (", recomp." if recompute else "")
        )
        for agents in (10, 50, 100, 200):
            measured = results.get(name)
            if neighbours is None and measured:
                largest = max(measured)
                base = min(peak for _, peak in measured.values())  # the process before N matters
                estimate = (base + (measured[largest][1] - base) * (agents / largest) ** 2) / 1024
                if estimate > args.max_gib:
                    print(
                        f"training step, {name:>19}, {agents:3d} agents: not run (about {estimate:.0f} GiB, "
                        f"over --max-gib {args.max_gib:g})"
                    )
                    continue
            queue = ctx.Queue()
            worker = ctx.Process(
                target=train_step_worker,
                args=(agents, args.batch, args.steps, args.repeats, neighbours, recompute, queue),
            )
            worker.start()
            seconds, peak_mb = queue.get()
            worker.join()
            results.setdefault(name, {})[agents] = (seconds, peak_mb)
            print(
                f"training step, {name:>19}, {args.batch} scenes x {agents:3d} agents x {args.steps} steps: "
                f"{seconds * 1000:7.0f} ms, peak RSS {peak_mb:6.0f} MiB",
                flush=True,
            )
    near = results[f"{args.neighbours} nearest"]
    for agents in (50, 100):
        if agents in results["dense"]:
            print(
                f"at {agents} agents: dense / {args.neighbours} nearest = "
                f"{results['dense'][agents][0] / near[agents][0]:.1f}x time, "
                f"{results['dense'][agents][1] / near[agents][1]:.1f}x memory"
            )
    for name in (f"{k} nearest", f"{k} nearest, recomp."):
        near = results[name]
        print(
            f"{name}, 200 vs 100 agents: {near[200][0] / near[100][0]:.2f}x time "
            f"(linear: 2), target at 100 agents <= 2 s and <= 1.5 GiB: "
            f"{near[100][0]:.2f} s, {near[100][1] / 1024:.2f} GiB"
        )


if __name__ == "__main__":
    main()
