"""A resume point every few minutes of training, not only at validation.

A fit's checkpoint callback (``checkpoint`` in the config) writes ``last.ckpt`` when it validates,
which in a long CPU run can be half an hour apart; a machine that stops loses everything since.
:class:`PeriodicCheckpoint` writes the full training state to ``resume.ckpt`` in the same folder
after the first optimizer step that ends ``every_s`` seconds after its previous save. It removes
the file once the checkpoint callback has saved ``last.ckpt`` after it (a validation), when the
fit ends, and when a fit starts that does not resume from it (one left by an abandoned run).
``--ckpt_path last`` (and a sweep's resume) takes the newest of ``last*.ckpt`` and
``resume.ckpt`` (:mod:`intentlab.resume_point`). The checkpoint callback's own files are
untouched: ``last.ckpt`` stays the state at the last validation, the best checkpoints (and
``best.ckpt``, what a variant started from another's checkpoint reads) are its own.

It never saves on a batch that a validation follows: a fit stopped during that validation and
resumed from such a save would skip it. It is always on in ``intentlab fit``; list it under
``trainer.callbacks`` with another ``every_s`` to change the interval.
"""

from __future__ import annotations

import time
from pathlib import Path

import lightning.pytorch as pl

from intentlab.resume_point import RESUME_FILE

RESUME_EVERY_S = 600.0


def validation_follows(trainer: pl.Trainer, batch_idx: int) -> bool:
    """Whether the fit may validate after this training batch, as Lightning's training loop
    decides it (``_should_check_val_fx``): in an epoch it validates in, the last batch, every
    ``val_check_interval`` batches or, with a time as ``val_check_interval`` ("DD:HH:MM:SS"),
    once that time has passed since the last validation; or a stop requested early. Erring
    towards yes only delays a save."""
    n = trainer.check_val_every_n_epoch
    if not trainer.enable_validation or (n is not None and (trainer.current_epoch + 1) % n):
        return False
    loop = trainer.fit_loop.epoch_loop
    if loop.batch_progress.is_last_batch or trainer.should_stop:
        return True
    interval = getattr(trainer, "_val_check_time_interval", None)  # seconds, Lightning >= 2.6
    if interval is not None:
        # read again after this batch's other hooks: a save that crosses the interval only
        # postpones that validation on a resume, which restarts the time from its start
        return time.monotonic() - trainer._last_val_time >= interval
    every = trainer.val_check_batch
    if every is None or every == float("inf"):
        return False
    index = loop.total_batch_idx if n is None else batch_idx
    return (index + 1) % int(every) == 0


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two spellings name one file: the resumed-from path as the user gave it (often
    relative) and the checkpoint callback's, which Lightning resolves to an absolute path."""
    return Path(a).resolve() == Path(b).resolve()


class PeriodicCheckpoint(pl.Callback):
    """Writes ``resume.ckpt`` beside the checkpoint callback's files every ``every_s`` seconds of
    training, at optimizer steps, and removes it when the fit ends.

    Args:
        every_s: seconds of training between two saves (0: after every optimizer step).
    """

    def __init__(self, every_s: float = RESUME_EVERY_S) -> None:
        if not every_s >= 0:
            raise ValueError(f"every_s = {every_s!r}: expected seconds >= 0 between two saves")
        self.every_s = float(every_s)
        self.since: float | None = None
        self.step_seen = -1
        self.superseded = False  # another save (a validation's last.ckpt) came after ours

    @staticmethod
    def path(trainer: pl.Trainer) -> Path | None:
        """``resume.ckpt`` in the checkpoint callback's folder; None without one."""
        callback = trainer.checkpoint_callback
        folder = getattr(callback, "dirpath", None)
        return None if folder is None else Path(folder) / RESUME_FILE

    def on_train_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        self.since, self.step_seen = time.monotonic(), trainer.global_step
        path = self.path(trainer)
        if path is not None and not (trainer.ckpt_path and same_file(trainer.ckpt_path, path)):
            self.remove(trainer)  # an abandoned run's: a later --ckpt_path last must not take it

    def on_save_checkpoint(self, trainer, pl_module, checkpoint) -> None:
        callback = trainer.checkpoint_callback
        if callback is not None and callback.save_last:
            self.superseded = True  # ours too: reset once our save is written

    def remove(self, trainer: pl.Trainer) -> None:
        path = self.path(trainer)
        if path is not None and path.exists():
            trainer.strategy.remove_checkpoint(path)  # rank 0; a file, or a sharded folder

    def on_train_batch_start(self, trainer: pl.Trainer, *args) -> None:
        if self.superseded:  # the checkpoint callback's save is complete by now
            self.superseded = False
            self.remove(trainer)

    def on_train_batch_end(self, trainer: pl.Trainer, pl_module, outputs, batch, batch_idx) -> None:
        if trainer.global_step == self.step_seen:
            return  # no optimizer step (a micro-batch of an accumulation): nothing to resume
        self.step_seen = trainer.global_step  # the same on every rank
        due = (
            self.since is not None
            and time.monotonic() - self.since >= self.every_s
            and not validation_follows(trainer, batch_idx)
        )
        if not trainer.strategy.broadcast(due):  # rank 0 decides for all
            return
        path = self.path(trainer)
        if path is None:
            return
        trainer.save_checkpoint(path, weights_only=False)  # the whole training state
        self.since, self.superseded = time.monotonic(), False

    def on_fit_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        # finished: nothing to resume. Not at on_train_end, where the checkpoint callback (which
        # Lightning runs after the other callbacks) may still be writing the last last.ckpt
        self.remove(trainer)
