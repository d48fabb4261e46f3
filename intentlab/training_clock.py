"""A fit's training time over all its attempts, resumes from ``last.ckpt`` included.

A sweep child killed with its runner and resumed later is three processes; the runner's
``wall_time_s`` tag is the last one's. :class:`TrainingClock` keeps the seconds spent in ``fit``
in every checkpoint it writes (Lightning's callback state) and adds them back on a resume, and
sets the MLflow tag ``train_time_s`` to the running total at each checkpoint and at the fit's end.
``intentlab report`` shows it in the "wall time / run" column where a run has it.
"""

from __future__ import annotations

import math
import time
from typing import Any

import lightning.pytorch as pl

from intentlab.sweep import TRAIN_TIME_TAG


class TrainingClock(pl.Callback):
    def __init__(self) -> None:
        self.before = 0.0  # seconds of earlier attempts, from the checkpoint resumed
        self.started: float | None = None

    def elapsed(self) -> float:
        """Seconds of training so far, earlier attempts included."""
        since = 0.0 if self.started is None else time.time() - self.started
        return self.before + since

    def on_fit_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        self.started = time.time()

    def state_dict(self) -> dict[str, Any]:
        return {"seconds": self.elapsed()}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        seconds = state_dict.get("seconds")
        if not isinstance(seconds, (int, float)) or not math.isfinite(seconds) or seconds < 0:
            raise ValueError(
                f"checkpoint field callbacks.TrainingClock.seconds = {seconds!r}: expected the "
                "non-negative number of seconds trained; the checkpoint is damaged or was edited"
            )
        self.before = float(seconds)

    def on_save_checkpoint(self, trainer, pl_module, checkpoint: dict[str, Any]) -> None:
        self.record(trainer)

    def on_fit_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        self.before, self.started = self.elapsed(), None  # stopped: the test after is not training
        self.record(trainer)

    def record(self, trainer: pl.Trainer) -> None:
        from intentlab.tracking import mlflow_logger

        logger = mlflow_logger(trainer)
        if logger is not None and trainer.global_rank == 0:
            logger.experiment.set_tag(logger.run_id, TRAIN_TIME_TAG, f"{self.elapsed():.1f}")
