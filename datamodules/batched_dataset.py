"""A map-style dataset over in-memory arrays that returns whole batches at once.

``DataLoader`` calls ``__getitems__`` with the batch's indices, so a batch is one fancy-indexing
operation per array instead of ``batch_size`` Python calls and a collate.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import torch
from torch.utils.data import DataLoader, Dataset


class BatchedTensorDataset(Dataset):
    def __init__(
        self, tensors: Mapping[str, torch.Tensor], transform: Callable[[dict], dict] | None = None
    ) -> None:
        lengths = {len(t) for t in tensors.values()}
        if len(lengths) != 1:
            raise ValueError(
                f"all arrays must have the same length, got { {k: len(v) for k, v in tensors.items()} }"
            )
        self.tensors = dict(tensors)
        self.length = lengths.pop()
        self.transform = transform or (lambda batch: batch)

    def __len__(self) -> int:
        return self.length

    def __getitems__(self, indices: list[int]) -> dict[str, torch.Tensor]:
        idx = torch.as_tensor(indices, dtype=torch.long)
        return self.transform({k: v[idx] for k, v in self.tensors.items()})

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        return {k: v[0] for k, v in self.__getitems__([index]).items()}


def keep_batch(batch):
    """``collate_fn`` for :class:`BatchedTensorDataset`: the batch is already assembled."""
    return batch


class SplitLoaders:
    """The train / val / test loaders of a DataModule, each ``self._loader(split, shuffle)``; only
    the training split is shuffled. Goes before ``pl.LightningDataModule`` among the bases."""

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        raise NotImplementedError

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", shuffle=False)


class BatchedLoaders(SplitLoaders):
    """:class:`SplitLoaders` over ``self.datasets[split]`` (datasets with ``__getitems__``), with
    ``hparams.batch_size`` and ``hparams.num_workers`` (:func:`batch_loader`)."""

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        return batch_loader(
            self.datasets[split], self.hparams.batch_size, shuffle, self.hparams.num_workers
        )


def batch_loader(
    dataset: Dataset, batch_size: int, shuffle: bool, num_workers: int = 0
) -> DataLoader:
    """A DataLoader over a dataset with ``__getitems__`` that assembles whole batches itself."""
    return DataLoader(
        dataset,
        batch_size=batch_size,
        shuffle=shuffle,
        collate_fn=keep_batch,
        num_workers=num_workers,
        persistent_workers=num_workers > 0,
    )
