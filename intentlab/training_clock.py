"""A fit's training time over all its attempts, resumes from ``last.ckpt`` included.

A sweep child killed with its runner and resumed later is three processes; the runner's
``wall_time_s`` tag is the last one's. :class:`TrainingClock` keeps the seconds spent in ``fit``
in every checkpoint it writes (Lightning's callback state) and adds them back on a resume, and
sets the MLflow tag ``train_time_s`` to the running total at each checkpoint and at the fit's end.
``intentlab report`` shows it in the "wall time / run" column where a run has it. A fit resumed
from a checkpoint written without the clock (an older one) cannot know its earlier attempts'
time: it says so, keeps that in its own checkpoints, and tags the seconds it saw as
``train_time_partial_s`` instead, which the report shows as a lower bound (``>= N s``).
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import lightning.pytorch as pl

from intentlab.sweep import TRAIN_TIME_PARTIAL_TAG, TRAIN_TIME_TAG


class TrainingClock(pl.Callback):
    def __init__(self) -> None:
        self.before = 0.0  # seconds of earlier attempts, from the checkpoint resumed
        self.started: float | None = None
        self.restored = False  # the state came from the checkpoint resumed
        self.complete = True  # False: resumed from a checkpoint without a clock, time unknown
        self.cleared = False  # a stale whole-time tag was looked for on the run

    def elapsed(self) -> float:
        """Seconds of training so far, earlier attempts included."""
        since = 0.0 if self.started is None else time.time() - self.started
        return self.before + since

    def on_fit_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        if getattr(trainer, "ckpt_path", None) and not self.restored and self.complete:
            self.complete = False
            print(
                f"note: {trainer.ckpt_path} holds no training clock (written before it existed): "
                f"the time of the attempts before it is unknown, so the seconds from here on are "
                f"tagged {TRAIN_TIME_PARTIAL_TAG}, a lower bound, not {TRAIN_TIME_TAG}",
                file=sys.stderr,
            )
        self.started = time.time()

    def state_dict(self) -> dict[str, Any]:
        return {"seconds": self.elapsed(), "complete": self.complete}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        seconds = state_dict.get("seconds")
        if not isinstance(seconds, (int, float)) or not math.isfinite(seconds) or seconds < 0:
            raise ValueError(
                f"checkpoint field callbacks.TrainingClock.seconds = {seconds!r}: expected the "
                "non-negative number of seconds trained; the checkpoint is damaged or was edited"
            )
        complete = state_dict.get("complete", True)  # the first clocks kept only the seconds
        if not isinstance(complete, bool):
            raise ValueError(
                f"checkpoint field callbacks.TrainingClock.complete = {complete!r}: expected true "
                "or false; the checkpoint is damaged or was edited"
            )
        self.before, self.complete, self.restored = float(seconds), complete, True

    def on_save_checkpoint(self, trainer, pl_module, checkpoint: dict[str, Any]) -> None:
        self.record(trainer)

    def on_fit_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        self.before, self.started = self.elapsed(), None  # stopped: the test after is not training
        self.record(trainer)

    def record(self, trainer: pl.Trainer) -> None:
        from intentlab.tracking import mlflow_logger

        logger = mlflow_logger(trainer)
        if logger is None or trainer.global_rank != 0:
            return
        client, run_id = logger.experiment, logger.run_id
        if not self.complete and not self.cleared:
            # an earlier attempt's whole-time tag would outrank this one in the report
            if TRAIN_TIME_TAG in client.get_run(run_id).data.tags:
                client.delete_tag(run_id, TRAIN_TIME_TAG)
            self.cleared = True
        tag = TRAIN_TIME_TAG if self.complete else TRAIN_TIME_PARTIAL_TAG
        client.set_tag(run_id, tag, f"{self.elapsed():.1f}")
