"""Predict-the-Goal data (I-SNN paper, appendix 10): images with N coloured targets, each labelled
with one target's position chosen uniformly at random.

Batches are dicts with a time axis of length 1 (a single-step decision problem), so the same
policy code serves trajectory windows:
``image [B, 1, 3, H, W]`` float in [0, 1], ``action [B, 1, 2]`` the label (x, y),
``targets [B, N, 2]`` every target, ``label_index [B]``.
"""

from __future__ import annotations

from pathlib import Path

import lightning.pytorch as pl
import torch
from jsonargparse.typing import PositiveInt
from torch.utils.data import DataLoader

from datamodules.batched_dataset import BatchedLoaders, BatchedTensorDataset
from datamodules.formats.dataset_cache import DatasetCache
from datamodules.renamed_options import renamed_option
from datamodules.sims.goal_images import GoalImageSettings, generate

SPLITS = ("train", "val", "test")


def to_float_images(batch: dict) -> dict:
    batch = dict(batch)
    batch["image"] = batch["image"].permute(0, 3, 1, 2).unsqueeze(1).float().div_(255.0)
    return batch


class PredictTheGoalDataModule(BatchedLoaders, pl.LightningDataModule):
    """Generates (once, cached under ``cache_dir``) and serves the three splits.

    Args:
        num_targets: targets per image (N = 2, 3, 5 in Figure 7).
        image_size: side in pixels (64 is paper-like; smaller for the CPU scale).
        target_radius: disc radius in units of the image side; also the coverage hit radius.
        min_separation: minimal distance between target centres, in units of the image side.
        background_noise: std of the Gaussian pixel noise on the background.
        num_train: training images (each split has its own seed offset).
        num_val: validation images.
        num_test: test images.
        batch_size: images per batch.
        seed: the data seed; the same settings and seed give byte-identical arrays.
        cache_dir: cache root; the data go to ``cache_dir/predict_the_goal-<key>/``.
        num_workers: DataLoader worker processes.
        data_dir: deprecated name of ``cache_dir``.
    """

    action_dim = 2
    pose_dim = 0

    def __init__(
        self,
        num_targets: PositiveInt = 5,
        image_size: PositiveInt = 32,
        target_radius: float = 0.07,
        min_separation: float = 0.2,
        background_noise: float = 0.02,
        num_train: PositiveInt = 20000,
        num_val: PositiveInt = 1000,
        num_test: PositiveInt = 2000,
        batch_size: PositiveInt = 128,
        seed: int = 0,
        cache_dir: str = "data",
        num_workers: int = 0,
        data_dir: str | None = None,
    ) -> None:
        super().__init__()
        cache_dir = renamed_option("data.data_dir", data_dir, "data.cache_dir", cache_dir, "data")
        self.save_hyperparameters(logger=False)
        self.hparams.update(cache_dir=cache_dir, data_dir=None)
        self.settings = GoalImageSettings(
            num_targets, image_size, target_radius, min_separation, background_noise
        )
        self.settings.validate()  # bad settings fail at config time, before any generation
        self.sizes = {"train": num_train, "val": num_val, "test": num_test}
        self.cache = DatasetCache(
            Path(cache_dir),
            "predict_the_goal",
            {**self.settings.to_dict(), "sizes": self.sizes, "seed": seed},
        )
        self.datasets: dict[str, BatchedTensorDataset] = {}

    @property
    def hit_radius(self) -> float:
        return self.settings.target_radius

    @property
    def fingerprint(self) -> str:
        return self.cache.fingerprint

    def _generate(self) -> dict:
        arrays = {}
        for offset, split in enumerate(SPLITS):
            part = generate(
                self.settings,
                self.sizes[split],
                self.hparams.seed * 1000 + offset,
                desc=f"goal {split}",
            )
            arrays.update({f"{split}/{k}": v for k, v in part.items()})
        return arrays

    def prepare_data(self) -> None:
        self.cache.ensure(self._generate)

    def setup(self, stage: str | None = None) -> None:
        if self.datasets:
            return
        arrays = self.cache.load()
        for split in SPLITS:
            self.datasets[split] = BatchedTensorDataset(
                {
                    "image": torch.from_numpy(arrays[f"{split}/images"]),
                    "action": torch.from_numpy(arrays[f"{split}/labels"]).unsqueeze(1),
                    "targets": torch.from_numpy(arrays[f"{split}/targets"]),
                    "label_index": torch.from_numpy(arrays[f"{split}/label_index"]),
                },
                transform=to_float_images,
            )

    def predict_dataloader(self) -> DataLoader:
        return self._loader("test", shuffle=False)
