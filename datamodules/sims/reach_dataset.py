"""Generate the reach demonstration data set (I-SNN paper, section 5.2): for every task
configuration, three demonstrations, one per object (468 configurations, 1,404 trajectories by
default), stored as flat per-step arrays plus a per-trajectory index.

Arrays (numpy, no torch):
    images [S, H, W, 3] uint8, poses [S, 3] float32, actions [S, 3] float32   (S = all steps)
    traj_start [N] int64, traj_length [N] int64, traj_config [N] int64, traj_target [N] int64
    object_xy [C, 3, 2] float32, start [C, 3] float32, targets [C, 3, 3] float32
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict

import numpy as np
from tqdm.auto import tqdm

from datamodules.sims.reach_demonstrator import DemonstratorSettings, demonstrate
from datamodules.sims.reach_scene import ReachScene, ReachSceneSettings, sample_task, scene_xml

GENERATOR_VERSION = (
    4  # bump when the demonstrator's or the generator's code changes what they record
)


def generation_settings(
    scene: ReachSceneSettings, demo: DemonstratorSettings, num_configs: int, seed: int
) -> dict:
    """Everything the arrays depend on: the cache key. The MJCF's hash covers scene edits that no
    setting names (colours, sizes, lights)."""
    return {
        "scene": asdict(scene),
        "scene_xml_sha256": hashlib.sha256(scene_xml(scene).encode()).hexdigest()[:16],
        "demonstrator": asdict(demo),
        "generator_version": GENERATOR_VERSION,
        "num_configs": num_configs,
        "seed": seed,
    }


def generate_reach_dataset(
    scene_settings: ReachSceneSettings,
    demo_settings: DemonstratorSettings,
    num_configs: int,
    seed: int,
    progress: bool = True,
) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    scene = ReachScene(scene_settings)
    images, poses, actions = [], [], []
    starts, lengths, configs, targets_idx = [], [], [], []
    object_xy, start_pos, targets = [], [], []
    offset = 0
    try:
        for c in tqdm(
            range(num_configs), desc="reach demonstrations", unit="config", disable=not progress
        ):
            task = sample_task(rng, scene_settings)
            object_xy.append(task.object_xy)
            start_pos.append(task.start)
            targets.append(task.targets(scene_settings))
            for k in range(3):
                demo = demonstrate(scene, task, k, rng, demo_settings)
                if not demo.success:
                    raise RuntimeError(
                        f"demonstration {c}/{k} did not reach its object in {demo_settings.max_steps} steps; "
                        "raise max_steps or the demonstrator's speed"
                    )
                images.append(demo.images)
                poses.append(demo.poses)
                actions.append(demo.actions)
                starts.append(offset)
                lengths.append(len(demo.actions))
                configs.append(c)
                targets_idx.append(k)
                offset += len(demo.actions)
    finally:
        scene.close()
    return {
        "images": np.concatenate(images),
        "poses": np.concatenate(poses).astype(np.float32),
        "actions": np.concatenate(actions).astype(np.float32),
        "traj_start": np.asarray(starts, dtype=np.int64),
        "traj_length": np.asarray(lengths, dtype=np.int64),
        "traj_config": np.asarray(configs, dtype=np.int64),
        "traj_target": np.asarray(targets_idx, dtype=np.int64),
        "object_xy": np.asarray(object_xy, dtype=np.float32),
        "start": np.asarray(start_pos, dtype=np.float32),
        "targets": np.asarray(targets, dtype=np.float32),
    }
