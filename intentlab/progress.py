"""One line per validation epoch when the progress bar is off (sweep children, CI, log files)."""

from __future__ import annotations

import time

import lightning.pytorch as pl

from intentlab.epoch_line import epoch_line


class EpochSummary(pl.Callback):
    def __init__(self) -> None:
        self.started = time.time()

    def on_fit_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        self.started = time.time()

    def on_validation_epoch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        if (
            trainer.progress_bar_callback is not None
            or trainer.sanity_checking
            or trainer.global_rank != 0
        ):
            return
        shown = {
            k: float(v)
            for k, v in trainer.callback_metrics.items()
            if k.startswith(("val/", "train/loss"))
        }
        line = epoch_line(
            trainer.current_epoch + 1,
            trainer.max_epochs,
            trainer.global_step,
            time.time() - self.started,
            shown,
        )
        print(line, flush=True)
