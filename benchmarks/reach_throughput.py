"""Reach simulator throughput, measured in one run.

* generation: end-to-end frames per second of ``generate_reach_dataset`` (sampling tasks,
  demonstrator, rendering, array assembly) against the raw render rate of the same scene
  (target: at least 70 %);
* evaluation: closed-loop trials per minute of the reach-sized I-SNN (untrained, so every trial
  runs to the step limit: the worst case).

    .venv/bin/python benchmarks/reach_throughput.py [--configs 20] [--eval-configs 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from datamodules.sims.reach_dataset import generate_reach_dataset
from datamodules.sims.reach_demonstrator import DemonstratorSettings
from datamodules.sims.reach_scene import ReachScene, ReachSceneSettings, sample_task
from lightning_modules.intention_policy import IntentionPolicy
from lightning_modules.reach_evaluation import evaluate


def raw_render_fps(settings: ReachSceneSettings, frames: int) -> float:
    scene = ReachScene(settings)
    scene.reset(sample_task(np.random.default_rng(0), settings))
    scene.render()
    t0 = time.perf_counter()
    for i in range(frames):
        scene.step([0.001 * (-1) ** i, 0.0, 0.0])  # a changing state, as in generation
        scene.render()
    fps = frames / (time.perf_counter() - t0)
    scene.close()
    return fps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--configs", type=int, default=20)
    parser.add_argument("--eval-configs", type=int, default=2)
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--max-steps", type=int, default=150)
    args = parser.parse_args()
    settings = ReachSceneSettings()
    raw = raw_render_fps(settings, 2000)
    t0 = time.perf_counter()
    data = generate_reach_dataset(
        settings, DemonstratorSettings(), args.configs, seed=0, progress=False
    )
    gen_s = time.perf_counter() - t0
    gen_fps = len(data["images"]) / gen_s
    print(f"raw render: {raw:.0f} frames/s (64 x 64, shadows off)")
    print(
        f"generation: {gen_fps:.0f} frames/s end to end ({len(data['images'])} frames, "
        f"{args.configs} configurations, {gen_s:.1f} s)"
    )
    print(f"ratio generation/raw render = {gen_fps / raw:.2f} (target >= 0.70)")

    torch.manual_seed(0)
    policy = IntentionPolicy(
        objective="ids",
        action_dim=3,
        pose_dim=3,
        trunk_channels=(16, 32, 32),
        trunk_kernel_sizes=(5, 5, 3),
        trunk_strides=(2, 2, 1),
        trunk_padding_mode="replicate",
        attention_gain="keypoints",
        test_sampling="prior",
    ).eval()  # configs/isnn/reach/base.yaml
    scene = ReachScene(settings)
    t0 = time.perf_counter()
    outcomes, steps, _ = evaluate(
        policy,
        scene,
        args.eval_configs,
        args.trials,
        args.max_steps,
        0.015,
        lambda u: u * 0.01,
        seed=1,
        progress=False,
    )
    eval_s = time.perf_counter() - t0
    scene.close()
    trials = outcomes.size
    print(
        f"evaluation: {trials / eval_s * 60:.0f} trials/min ({trials} trials, {int(steps.sum())} policy steps, "
        f"{steps.sum() / eval_s:.0f} steps/s, {eval_s:.1f} s; untrained policy, so most trials run all "
        f"{args.max_steps} steps)"
    )


if __name__ == "__main__":
    main()
