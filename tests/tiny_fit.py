"""A LightningModule small enough to fit in a second, a callback that watches its fit and
stops it, and a quiet fit of it: the checkpoint tests' subjects."""

from pathlib import Path

import torch
from lightning.pytorch import LightningModule, Trainer
from lightning.pytorch.callbacks import Callback
from torch.utils.data import DataLoader

from lightning_modules.checkpoint_file import read_checkpoint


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


class Spy(Callback):
    """One second of fake time a batch; records the global step of every checkpoint saved and of
    every validation, and whether ``resume.ckpt`` was there at each save; raises (a machine that
    stops) after the training batch that makes global step ``crash_at``, or inside the
    validation at that step with ``in_validation``."""

    def __init__(self, now, crash_at=None, in_validation=False):
        self.now, self.crash_at, self.in_validation = now, crash_at, in_validation
        self.saved_at, self.validated_at = [], []
        self.resume_point_there = []  # whether resume.ckpt existed as each save began

    def on_train_batch_start(self, *args):
        self.now[0] += 1.0

    def on_save_checkpoint(self, trainer, pl_module, checkpoint):
        self.saved_at.append(trainer.global_step)
        folder = Path(trainer.checkpoint_callback.dirpath)
        self.resume_point_there.append((folder / "resume.ckpt").exists())

    def on_validation_end(self, trainer, pl_module):
        if not trainer.sanity_checking:
            self.validated_at.append(trainer.global_step)

    def crash(self, trainer, validating):
        if trainer.global_step == self.crash_at and validating == self.in_validation:
            raise RuntimeError("the machine stopped")

    def on_train_batch_end(self, trainer, *args):
        self.crash(trainer, validating=False)

    def on_validation_batch_end(self, trainer, *args):
        if not trainer.sanity_checking:
            self.crash(trainer, validating=True)


def quiet_fit(module, folder, callbacks, ckpt_path=None, **trainer_args):
    """``module`` fitted in ``folder`` with no logger, progress bar or model summary."""
    trainer = Trainer(
        logger=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=folder,
        callbacks=callbacks,
        **trainer_args,
    )
    trainer.fit(module, ckpt_path=ckpt_path)
    return trainer


def step_of(path):
    """The global step a checkpoint file was written at."""
    return read_checkpoint(path)["global_step"]
