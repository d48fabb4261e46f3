"""Logging helpers shared by the method families: figures go to MLflow when it is the logger,
otherwise into the trainer's log directory."""

from __future__ import annotations

from pathlib import Path

import lightning.pytorch as pl
from lightning.pytorch.loggers import MLFlowLogger


def log_figure(trainer: pl.Trainer, figure, artifact_file: str) -> None:
    import matplotlib.pyplot as plt

    try:
        if trainer.global_rank != 0:
            return
        for logger in trainer.loggers:
            if isinstance(logger, MLFlowLogger):
                logger.experiment.log_figure(logger.run_id, figure, artifact_file)
                return
        target = Path(trainer.log_dir or trainer.default_root_dir) / artifact_file
        target.parent.mkdir(parents=True, exist_ok=True)
        figure.savefig(target, dpi=100)
    finally:
        plt.close(figure)


def log_file(trainer: pl.Trainer, path: Path, artifact_dir: str) -> None:
    """Log a file (a GIF, a CSV, ...) as an artifact, or copy it into the trainer's log directory."""
    import shutil

    if trainer.global_rank != 0:
        return
    for logger in trainer.loggers:
        if isinstance(logger, MLFlowLogger):
            logger.experiment.log_artifact(logger.run_id, str(path), artifact_dir)
            return
    target = Path(trainer.log_dir or trainer.default_root_dir) / artifact_dir / Path(path).name
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(path, target)
