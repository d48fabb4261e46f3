"""The fit's checkpoint callback (``checkpoint`` in a config): ``last.ckpt`` at every validation.

Since Lightning 2.6, ``ModelCheckpoint(save_last=True)`` writes ``last.ckpt`` only when it also
writes a top-k file; with ``save_top_k: 1`` and a monitor, ``last.ckpt`` is then a copy of the
best checkpoint, and a validation that does not improve the monitor leaves it behind. A resume
from it repeats the steps since the best (1,000 steps, half an hour of a slot model on CPU, for
one validation without a new best), and a fit killed after training but before its test
resumes from the best and trains the steps after it again.

This :class:`ModelCheckpoint` is Lightning's with ``save_last=True`` meaning what it says: the
state at every validation (at every training epoch's end where the fit saves there, no
validation) and at the end of training, whether or not a top-k file was written. Its class name
is Lightning's, so its state in a checkpoint (best score, best path) is restored from files
either class wrote. ``save_last: link`` and ``save_last: false`` behave as in Lightning.

Beside them it keeps ``best.ckpt`` (:mod:`intentlab.best_checkpoint`), the same file as the best
top-k checkpoint: the state the fit's test numbers come from, under a name known before the fit
ends, which a sweep variant that starts from another child reads (``checkpoints:``, e.g. the
I-SNN's trunk from the deterministic network's, the I-SNN paper's section 5.2).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import lightning.pytorch as pl
from lightning.pytorch.callbacks import model_checkpoint
from lightning.pytorch.utilities import rank_zero_warn

from intentlab.best_checkpoint import link_best


class ModelCheckpoint(model_checkpoint.ModelCheckpoint):
    """Lightning's ``ModelCheckpoint``; with ``save_last=True``, ``last.ckpt`` holds the state at
    the latest validation and at the end of training, not a copy of the newest top-k file.
    The arguments are Lightning's."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.save_last == "link":
            rank_zero_warn(
                "checkpoint.save_last = 'link': last.ckpt will link to the newest top-k file, not "
                "hold the state at every validation, so a resume repeats the steps since the last "
                "new best; set checkpoint.save_last: true for the state at every validation"
            )

    def on_validation_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        super().on_validation_end(trainer, pl_module)
        if not self._should_save_on_train_epoch_end(trainer):
            self._save_last_if_not_saved(trainer)

    def on_train_epoch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        super().on_train_epoch_end(trainer, pl_module)
        if self._should_save_on_train_epoch_end(trainer):
            self._save_last_if_not_saved(trainer)

    def on_train_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        super().on_train_end(trainer, pl_module)
        self._save_last_if_not_saved(trainer)

    def _save_last_if_not_saved(self, trainer: pl.Trainer) -> None:
        """``last.ckpt`` now, unless this callback saved at this step (a top-k file, whose save
        wrote ``last.ckpt`` too) or must not save (sanity check, not fitting)."""
        if self.save_last is True and not self._should_skip_saving_checkpoint(trainer):
            self._save_last_checkpoint(trainer, self._monitor_candidates(trainer))

    def _save_topk_checkpoint(self, trainer: pl.Trainer, monitor_candidates: dict) -> None:
        super()._save_topk_checkpoint(trainer, monitor_candidates)
        if not trainer.is_global_zero or not self.best_model_path or self.dirpath is None:
            return
        best = Path(self.best_model_path)
        # a best path restored from a run in another folder is not this folder's to link
        if best.is_file() and best.parent.resolve() == Path(self.dirpath).resolve():
            link_best(best)
