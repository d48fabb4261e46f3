"""Callbacks the end-to-end tests inject into a fit: hard crashes (SIGKILL) and a locked store."""

import os
import signal

import lightning.pytorch as pl

LOCKER = """
import sqlite3, sys, time
con = sqlite3.connect(sys.argv[1], isolation_level=None)
con.execute("BEGIN EXCLUSIVE")
print("locked", flush=True)
time.sleep(float(sys.argv[2]))
con.execute("COMMIT")
"""


def lock_sqlite_store(path: str, seconds: float):
    """Start a process that holds an exclusive lock on the sqlite file ``path`` for ``seconds``;
    returns once the lock is held (the process, to wait for or kill)."""
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-c", LOCKER, path, str(seconds)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "locked"
    return proc


class LockStoreAtEpoch(pl.Callback):
    """Lock the run's sqlite store (``$MLFLOW_TRACKING_URI``) for ``seconds`` when an epoch starts,
    as a dashboard or a second writer would."""

    def __init__(self, lock_at_epoch: int = 1, seconds: float = 12.0) -> None:
        self.lock_at_epoch, self.seconds = lock_at_epoch, seconds

    def on_train_epoch_start(self, trainer, pl_module) -> None:
        if trainer.current_epoch == self.lock_at_epoch:
            lock_sqlite_store(os.environ["MLFLOW_TRACKING_URI"][len("sqlite:///") :], self.seconds)


class KillAtStep(pl.Callback):
    """SIGKILL the process when training step ``kill_at_step`` is about to start."""

    def __init__(self, kill_at_step: int = 6) -> None:
        self.kill_at_step = kill_at_step

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if trainer.global_step == self.kill_at_step:
            os.kill(os.getpid(), signal.SIGKILL)
