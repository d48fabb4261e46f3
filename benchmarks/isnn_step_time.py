"""Training-step time of I-SNN trained by IDS (N = 5) against the deterministic network.

Same batch, same 64 x 64 images and the reach task's trunk (3 conv layers, 32 keypoints, 3-D
pose input). Only the intention head depends on z, so IDS should cost little more than the
deterministic network (target: ratio <= 1.3); running the whole network once per sample would
cost about N times as much, shown for reference as ``per-sample loop``.

    .venv/bin/python benchmarks/isnn_step_time.py [--batch 64] [--repeats 30]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from lightning_modules.intention_policy import IntentionPolicy
from lightning_modules.objectives.best_of_many import best_of_many

REACH_NET = dict(
    action_dim=3,
    pose_dim=3,
    trunk_channels=(32, 32, 32),
    trunk_kernel_sizes=(7, 5, 5),
    trunk_strides=(2, 1, 1),
    attention_hidden=(64,),
    control_hidden=(64, 64),
)


def make(objective: str) -> IntentionPolicy:
    module = IntentionPolicy(
        objective=objective, num_samples=5, intention_prior="multinomial", **REACH_NET
    )
    module.log_dict = lambda *a, **k: None  # no trainer attached
    return module


def loop_step(module: IntentionPolicy, batch: dict) -> torch.Tensor:
    """The naive alternative: the whole network (trunk included) once per intention sample."""
    b, n = batch["image"].shape[0], module.hparams.num_samples
    z = module.prior.sample((b, n))
    losses = []
    for i in range(n):
        keypoints = module.net.encode(batch["image"])
        pred, _ = module.net.head(keypoints, z[:, i : i + 1], batch["pose"])
        losses.append(module.window_losses(pred, batch["action"]))
    return best_of_many(torch.cat(losses, dim=1), "ids").loss


def time_steps(step, module: IntentionPolicy, batch: dict, repeats: int) -> list[float]:
    opt = torch.optim.Adam(module.parameters(), lr=1e-3)
    times = []
    for i in range(repeats + 3):
        t0 = time.perf_counter()
        loss = step(batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if i >= 3:  # warm-up
            times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    torch.manual_seed(0)
    batch = {
        "image": torch.rand(args.batch, 1, 3, 64, 64),
        "pose": torch.randn(args.batch, 1, 3),
        "action": torch.randn(args.batch, 1, 3),
    }
    ids, nn_ = make("ids"), make("deterministic")
    cases = {
        "deterministic": (lambda b: nn_.training_step(b, 0), nn_),
        "ids N=5": (lambda b: ids.training_step(b, 0), ids),
        "per-sample loop N=5": (lambda b: loop_step(ids, b), ids),
    }
    results = {name: [] for name in cases}
    for _ in range(3):  # interleave the cases so drifts in machine load hit all alike
        for name, (step, module) in cases.items():
            results[name] += time_steps(step, module, batch, args.repeats // 3)
    medians = {name: statistics.median(t) * 1000 for name, t in results.items()}
    print(
        f"threads={torch.get_num_threads()} batch={args.batch} images=64x64 trunk=3 conv, 32 keypoints"
    )
    for name, ms in medians.items():
        print(f"  {name:22s} {ms:8.1f} ms / training step (median of {len(results[name])})")
    base = medians["deterministic"]
    print(f"ratio ids/deterministic = {medians['ids N=5'] / base:.2f} (target <= 1.3)")
    print(
        f"ratio per-sample-loop/deterministic = {medians['per-sample loop N=5'] / base:.2f} (for reference)"
    )


if __name__ == "__main__":
    main()
