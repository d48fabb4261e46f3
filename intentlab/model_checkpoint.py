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

Beside them it keeps ``best.ckpt``, the same file as the best top-k checkpoint (a hard link; a
copy where the file system has none): the state the fit's test numbers come from, under a name
known before the fit ends. A sweep variant that starts from another child (``checkpoints:``,
e.g. the I-SNN's trunk from the deterministic network's, the I-SNN paper's section 5.2) reads it.
"""

from __future__ import annotations

import errno
import os
import re
import shutil
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
from lightning.pytorch.callbacks import model_checkpoint
from lightning.pytorch.utilities import rank_zero_warn

BEST_FILE = "best.ckpt"
_NOT_TOP_K = re.compile(r"(last|best)(-v\d+)?|resume")  # stems of a folder's other files
_NO_HARD_LINK = {errno.EXDEV, errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK}


class ModelCheckpoint(model_checkpoint.ModelCheckpoint):
    """Lightning's ``ModelCheckpoint``; with ``save_last=True``, ``last.ckpt`` holds the state at
    the latest validation and at the end of training, not a copy of the newest top-k file.
    The arguments are Lightning's."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._linked: tuple[str, int] | None = None  # (best file, its mtime) best.ckpt is of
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
        if not best.is_file() or best.parent.resolve() != Path(self.dirpath).resolve():
            return
        state = (str(best), best.stat().st_mtime_ns)
        if state != self._linked or not (best.parent / BEST_FILE).is_file():
            link_best(best)
            self._linked = state


def link_best(source: Path) -> Path:
    """Make ``best.ckpt`` in ``source``'s folder the same file as ``source``, atomically (a
    reader sees the old best or the new one, never part of a file). Returns its path."""
    target = source.parent / BEST_FILE
    if target.exists() and os.path.samefile(source, target):
        return target
    partial = target.with_name(f".{BEST_FILE}.partial")
    partial.unlink(missing_ok=True)
    try:
        os.link(source, partial)
    except OSError as err:
        if err.errno not in _NO_HARD_LINK:
            raise
        shutil.copyfile(source, partial)  # a file system without hard links
    os.replace(partial, target)
    return target


def best_checkpoint(folder: Path) -> Path:
    """``folder``'s ``best.ckpt``; for a folder written before the callback kept it, made from
    the folder's one top-k file (``save_top_k: 1``, the configs' default).

    Raises:
        FileNotFoundError: no ``best.ckpt`` and not exactly one top-k file, naming the folder.
    """
    folder = Path(folder)
    target = folder / BEST_FILE
    if target.is_file():
        return target
    top_k = sorted(p for p in folder.glob("*.ckpt") if not _NOT_TOP_K.fullmatch(p.stem))
    if len(top_k) != 1:
        found = ", ".join(p.name for p in top_k) or "none"
        raise FileNotFoundError(
            f"{folder}: no {BEST_FILE} and {len(top_k)} top-k checkpoints ({found}), so the "
            f"best state is not known; link the one to start from as {folder / BEST_FILE}"
        )
    return link_best(top_k[0])
