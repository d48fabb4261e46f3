"""``last.ckpt`` every few minutes of training, not only at validation.

A fit's checkpoint callback (``checkpoint`` in the config) writes ``last.ckpt`` when it validates,
which in a long CPU run can be half an hour apart; a machine that stops loses everything since.
:class:`PeriodicLastCheckpoint` also writes it after the first optimizer step that ends
``every_s`` seconds after the previous save, into the same file and through the same callback's
bookkeeping (its ``last_model_path``), so ``--ckpt_path last`` and a sweep's resume pick it up as
before and the checkpoint callback's own saves (best and last) are unchanged. It is always on
(``intentlab fit``); list it under ``trainer.callbacks`` with another ``every_s`` to change the
interval.
"""

from __future__ import annotations

import time
from pathlib import Path

import lightning.pytorch as pl

LAST_CHECKPOINT_EVERY_S = 600.0


class PeriodicLastCheckpoint(pl.Callback):
    """Writes the checkpoint callback's ``last.ckpt`` every ``every_s`` seconds of training.

    Args:
        every_s: seconds of training between two saves (0: after every optimizer step).
    """

    def __init__(self, every_s: float = LAST_CHECKPOINT_EVERY_S) -> None:
        if not every_s >= 0:
            raise ValueError(f"every_s = {every_s!r}: expected seconds >= 0 between two saves")
        self.every_s = float(every_s)
        self.since: float | None = None
        self.step_seen = -1

    def on_train_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        self.since, self.step_seen = time.monotonic(), trainer.global_step

    def on_save_checkpoint(self, trainer, pl_module, checkpoint) -> None:
        self.since = time.monotonic()  # any save restarts the interval

    def on_train_batch_end(self, trainer: pl.Trainer, *args) -> None:
        stepped = (
            trainer.global_step > self.step_seen
        )  # an optimizer step, not a partial accumulation
        self.step_seen = trainer.global_step
        due = stepped and self.since is not None and time.monotonic() - self.since >= self.every_s
        if not trainer.strategy.broadcast(due):  # rank 0 decides, so no rank waits alone
            return
        callback = trainer.checkpoint_callback
        if callback is None or not callback.save_last or callback.dirpath is None:
            return
        names = {"epoch": trainer.current_epoch, "step": trainer.global_step}
        path = callback.format_checkpoint_name(names, callback.CHECKPOINT_NAME_LAST)
        # the callback then treats the file as its own: it overwrites it instead of writing last-v1
        callback.last_model_path = path
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        trainer.save_checkpoint(path, callback.save_weights_only)
