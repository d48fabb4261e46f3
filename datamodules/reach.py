"""Reach demonstrations as windows of K consecutive steps from one trajectory (Algorithm 1 of the
I-SNN paper: a minibatch element of K steps shares one z), split 90 / 10 by task configuration.

Batches: ``image [B, K, 3, H, W]`` float in [0, 1]; ``pose [B, K, 3]`` the end-effector position
and ``action [B, K, 3]`` the displacement, each standardised by the training set's per-axis mean
and std (:meth:`ReachDataModule.normalize_pose` maps simulator positions in metres to network
inputs, :meth:`ReachDataModule.denormalize` maps predicted actions back to metres). Unscaled
positions (a few centimetres) would leave the control MLP almost blind to the pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import torch
from jsonargparse.typing import PositiveInt
from torch.utils.data import DataLoader, Dataset

from datamodules.batched_dataset import BatchedLoaders
from datamodules.formats.dataset_cache import DatasetCache
from datamodules.renamed_options import renamed_option
from datamodules.sims.reach_dataset import generate_reach_dataset, generation_settings
from datamodules.sims.reach_demonstrator import DemonstratorSettings
from datamodules.sims.reach_scene import ReachSceneSettings


@dataclass(frozen=True)
class Standardizer:
    """Per-axis ``(x - mean) / std`` and back."""

    mean: torch.Tensor
    std: torch.Tensor

    @classmethod
    def fit(cls, values: torch.Tensor) -> Standardizer:
        return cls(values.mean(dim=0), values.std(dim=0).clamp(min=1e-6))

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean.to(x)) / self.std.to(x)

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std.to(x) + self.mean.to(x)


class WindowDataset(Dataset):
    """Windows ``[start, start + K)`` over flat per-step tensors; batches are gathered at once."""

    def __init__(
        self,
        steps: dict[str, torch.Tensor],
        window_starts: torch.Tensor,
        window: int,
        action_standardizer: Standardizer,
        pose_standardizer: Standardizer,
    ) -> None:
        self.steps, self.window_starts, self.window = steps, window_starts, window
        self.action_standardizer, self.pose_standardizer = action_standardizer, pose_standardizer

    def __len__(self) -> int:
        return len(self.window_starts)

    def __getitems__(self, indices: list[int]) -> dict[str, torch.Tensor]:
        # [B, K]
        rows = self.window_starts[torch.as_tensor(indices)][:, None] + torch.arange(self.window)
        images = self.steps["images"][rows]  # [B, K, H, W, 3] uint8
        return {
            "image": images.permute(0, 1, 4, 2, 3).float().div_(255.0),
            "pose": self.pose_standardizer.normalize(self.steps["poses"][rows]),
            "action": self.action_standardizer.normalize(self.steps["actions"][rows]),
        }

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        return {k: v[0] for k, v in self.__getitems__([index]).items()}


def split_configs(
    num_configs: int, val_fraction: float, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Configuration ids for training and validation (never split inside a configuration)."""
    order = np.random.default_rng(seed).permutation(num_configs)
    num_val = max(1, round(val_fraction * num_configs))
    return np.sort(order[num_val:]), np.sort(order[:num_val])


def window_starts(arrays: dict[str, np.ndarray], configs: np.ndarray, window: int) -> np.ndarray:
    """Global step index of every window of ``window`` steps inside the trajectories of ``configs``."""
    keep = np.isin(arrays["traj_config"], configs)
    starts = []
    for start, length in zip(arrays["traj_start"][keep], arrays["traj_length"][keep]):
        if length >= window:
            starts.append(np.arange(start, start + length - window + 1))
    return np.concatenate(starts) if starts else np.zeros(0, dtype=np.int64)


class ReachDataModule(BatchedLoaders, pl.LightningDataModule):
    """Generates (once, cached) and serves the reach demonstrations.

    Args:
        num_configs: task configurations; three demonstrations each (paper: 468 -> 1,404).
        window: K, steps per window (one z per window).
        val_fraction: fraction of configurations held out for validation.
        batch_size: windows per batch.
        seed: data seed (placements, demonstrations, split).
        image_size: camera image side in pixels.
        max_step: bound on the end-effector's displacement per step and axis (metres).
        demo_speed: the demonstrator's cruise speed range (metres per step); the demo_* settings
            are :class:`~datamodules.sims.reach_demonstrator.DemonstratorSettings`.
        demo_bend: sideways via-point offset range, as a fraction of the distance.
        demo_lift: upward via-point offset range, as a fraction of the distance.
        demo_approach_gain: speed near the goal is this gain times the remaining distance (+ a minimum).
        demo_noise: std of the per-step jitter of the demonstrator's command (metres).
        demo_execution_noise: std of the per-axis error between command and executed step (metres).
        demo_hold_steps: recorded steps at the goal after arriving.
        tolerance: success radius around the target point (metres).
        cache_dir: cache root; the data go to ``cache_dir/reach-<key>/``.
        num_workers: DataLoader worker processes.
        data_dir: deprecated name of ``cache_dir``.
    """

    action_dim = 3
    pose_dim = 3

    def __init__(
        self,
        num_configs: PositiveInt = 468,
        window: PositiveInt = 8,
        val_fraction: float = 0.1,
        batch_size: PositiveInt = 32,
        seed: int = 0,
        image_size: PositiveInt = 64,
        max_step: float = 0.02,
        demo_speed: tuple[float, float] = (0.015, 0.017),
        demo_bend: tuple[float, float] = (-0.05, 0.05),
        demo_lift: tuple[float, float] = (0.0, 0.03),
        demo_approach_gain: float = 0.5,
        demo_noise: float = 0.0005,
        demo_execution_noise: float = 0.003,
        demo_hold_steps: int = 8,
        tolerance: float = 0.015,
        cache_dir: str = "data",
        num_workers: int = 0,
        data_dir: str | None = None,
    ) -> None:
        super().__init__()
        cache_dir = renamed_option("data.data_dir", data_dir, "data.cache_dir", cache_dir, "data")
        if not 0.0 < val_fraction < 1.0:
            raise ValueError(f"data.val_fraction must be in (0, 1), got {val_fraction}")
        self.save_hyperparameters(logger=False)
        self.hparams.update(cache_dir=cache_dir, data_dir=None)
        self.scene_settings = ReachSceneSettings(image_size=image_size, max_step=max_step)
        self.demo_settings = DemonstratorSettings(
            speed=tuple(demo_speed),
            bend=tuple(demo_bend),
            lift=tuple(demo_lift),
            approach_gain=demo_approach_gain,
            noise=demo_noise,
            execution_noise=demo_execution_noise,
            tolerance=tolerance,
            hold_steps=demo_hold_steps,
        )
        self.cache = DatasetCache(
            Path(cache_dir),
            "reach",
            generation_settings(self.scene_settings, self.demo_settings, num_configs, seed),
        )
        self.datasets: dict[str, WindowDataset] = {}
        self.action_standardizer = self.pose_standardizer = None

    @property
    def fingerprint(self) -> str:
        return self.cache.fingerprint

    def prepare_data(self) -> None:
        h = self.hparams
        self.cache.ensure(
            lambda: generate_reach_dataset(
                self.scene_settings, self.demo_settings, h.num_configs, h.seed
            )
        )

    def setup(self, stage: str | None = None) -> None:
        if self.datasets:
            return
        h = self.hparams
        arrays = self.cache.load()
        train_cfg, val_cfg = split_configs(h.num_configs, h.val_fraction, h.seed)
        steps = {k: torch.from_numpy(arrays[k]) for k in ("images", "poses", "actions")}
        in_train = np.isin(arrays["traj_config"], train_cfg)
        train_steps = np.concatenate(
            [
                np.arange(s, s + n)
                for s, n in zip(arrays["traj_start"][in_train], arrays["traj_length"][in_train])
            ]
        )
        train_steps = torch.from_numpy(train_steps)
        self.action_standardizer = Standardizer.fit(steps["actions"][train_steps])
        self.pose_standardizer = Standardizer.fit(steps["poses"][train_steps])
        self.split_configs = {"train": train_cfg, "val": val_cfg}
        for split, cfg in self.split_configs.items():
            starts = torch.from_numpy(window_starts(arrays, cfg, h.window))
            self.datasets[split] = WindowDataset(
                steps, starts, h.window, self.action_standardizer, self.pose_standardizer
            )

    def denormalize(self, actions: torch.Tensor) -> torch.Tensor:
        """Network actions -> displacements in metres."""
        return self.action_standardizer.denormalize(actions)

    def normalize_pose(self, positions: torch.Tensor) -> torch.Tensor:
        """End-effector positions in metres -> network inputs."""
        return self.pose_standardizer.normalize(positions)

    def test_dataloader(self) -> DataLoader:
        """Open-loop test on the held-out configurations; the closed-loop evaluation is the
        :class:`~lightning_modules.reach_evaluation.ClosedLoopReachEvaluation` callback."""
        return self._loader("val", shuffle=False)
