"""A callback used by the resume test: SIGKILL the process when an epoch starts (a hard crash)."""

import os
import signal

import lightning.pytorch as pl


class KillAtEpoch(pl.Callback):
    def __init__(self, kill_at_epoch: int = 1) -> None:
        self.kill_at_epoch = kill_at_epoch

    def on_train_epoch_start(self, trainer, pl_module) -> None:
        if trainer.current_epoch == self.kill_at_epoch:
            os.kill(os.getpid(), signal.SIGKILL)
