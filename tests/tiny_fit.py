"""A LightningModule small enough to fit in a second: the checkpoint tests' subject."""

import torch
from lightning.pytorch import LightningModule
from torch.utils.data import DataLoader


class Tiny(LightningModule):
    """y = w x + b fitted to 0, with the mean square as the validation loss."""

    def __init__(self):
        super().__init__()
        self.layer = torch.nn.Linear(2, 1)

    def training_step(self, batch, batch_idx):
        return self.layer(batch).pow(2).mean()

    def validation_step(self, batch, batch_idx):
        self.log("val_loss", self.layer(batch).pow(2).mean())

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)

    def train_dataloader(self):  # 16 batches an epoch
        return DataLoader(
            torch.randn(64, 2, generator=torch.Generator().manual_seed(0)), batch_size=4
        )

    def val_dataloader(self):
        return DataLoader(
            torch.randn(8, 2, generator=torch.Generator().manual_seed(1)), batch_size=4
        )
