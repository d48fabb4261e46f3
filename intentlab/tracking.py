"""MLflow tracking: where runs go, what each run records, and how a resumed fit continues its run.

* Store: ``$MLFLOW_TRACKING_URI`` if set, else ``sqlite:///mlruns/mlflow.db`` with artifacts under
  ``mlruns/artifacts/`` (MLflow 3 no longer accepts a plain ``./mlruns`` file store); see
  :mod:`intentlab.tracking_store`.
* :class:`IntentlabMLFlowLogger` -- Lightning's MLFlowLogger with those defaults; when given a
  ``run_id`` (a resumed fit) it marks that run RUNNING again and keeps logging into it, one value
  per step: the steps replayed between the checkpoint and the crash are not logged twice. Its
  writes wait out a busy or unreachable store (:mod:`intentlab.store_retry`) instead of ending
  training; a run stopped by Ctrl-C or SIGTERM ends KILLED, one that raised ends FAILED.
* :class:`RunRecorder` -- tags every run with the git commit, dirty flag and the data set
  fingerprint, and stores the MLflow run id inside every checkpoint so ``--ckpt_path last``
  continues the same run.
* :class:`LogConfigToMLflow` -- replaces LightningCLI's SaveConfigCallback (which needs a log_dir
  that MLflow does not have): logs the resolved config YAML as an artifact and every config value
  as a flattened parameter.
"""

from __future__ import annotations

import re
import subprocess
import time
import warnings
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
from lightning.pytorch.cli import SaveConfigCallback
from lightning.pytorch.loggers import MLFlowLogger
from lightning.pytorch.utilities import rank_zero_only
from lightning.pytorch.utilities.exceptions import SIGTERMException

from intentlab.store_retry import PendingMetrics, RetryingClient, TrackingStoreUnavailable
from intentlab.tracking_store import active_tracking_uri, default_artifact_location, ensure_store

RUN_ID_KEY = "mlflow_run_id"
MAX_PARAM_LENGTH = 6000  # MLflow 3's limit on a parameter value


class IntentlabMLFlowLogger(MLFlowLogger):
    """MLFlowLogger that defaults to the project's store and can reopen a run to resume it."""

    def __init__(
        self,
        experiment_name: str = "intentlab",
        run_name: str | None = None,
        tracking_uri: str | None = None,
        tags: dict[str, Any] | None = None,
        log_model: bool = False,
        run_id: str | None = None,
        parent_run_id: str | None = None,
    ) -> None:
        uri = tracking_uri or active_tracking_uri()
        ensure_store(uri)
        tags = dict(tags or {})
        if parent_run_id:
            tags["mlflow.parentRunId"] = parent_run_id
        super().__init__(
            experiment_name=experiment_name,
            run_name=run_name,
            tracking_uri=uri,
            tags=tags,
            log_model=log_model,
            artifact_location=default_artifact_location(uri, experiment_name),
            run_id=run_id,
        )
        self._resumed = run_id is not None
        self._store = uri
        self._raw_client = self._mlflow_client
        self._mlflow_client = RetryingClient(self._raw_client, uri)
        self._pending = PendingMetrics(uri)
        self._logged_up_to: dict[str, int] | None = (
            None  # a resumed run: last step already in the store, per key
        )
        self.interrupted = False  # set by RunRecorder on Ctrl-C / SIGTERM: the run ends KILLED
        # set by the CLI while a fit's final test is still to come: a successful fit then leaves the
        # run RUNNING, so no reader (the sweep runner, the report) takes it for finished without
        # its test metrics; the test's own end closes it
        self.hold_open = False

    @property
    def experiment(self):
        first_access = not self._initialized
        client = super().experiment
        if first_access and self._resumed:
            client.update_run(self._run_id, status="RUNNING")
            self._logged_up_to = self._steps_in_store(client)
        return client

    def _steps_in_store(self, client) -> dict[str, int]:
        """The last step of every metric the resumed run already holds."""
        keys = client.get_run(self._run_id).data.metrics
        return {
            key: max((m.step for m in client.get_metric_history(self._run_id, key)), default=-1)
            for key in keys
        }

    @rank_zero_only
    def log_metrics(self, metrics, step: int | None = None) -> None:
        """Queue the values and write what the store takes now; a busy store never stops training.
        On a resumed run, a (key, step) the store already holds is not written again."""
        from mlflow.entities import Metric

        _ = self.experiment
        timestamp_ms, step = int(time.time() * 1000), step or 0
        for key, value in metrics.items():
            if isinstance(value, str):
                continue
            key = re.sub("[^a-zA-Z0-9_/. -]+", "", key)
            if self._logged_up_to is not None and step <= self._logged_up_to.get(key, -1):
                continue  # replayed after a resume: the first value of this step stays
            self._pending.values.append(
                Metric(key=key, value=float(value), timestamp=timestamp_ms, step=step)
            )
        self._pending.flush(self._write_metrics, patient=False)

    def _write_metrics(self, values: list) -> None:
        self._raw_client.log_batch(self.run_id, metrics=values)

    @rank_zero_only
    def finalize(self, status: str = "success") -> None:
        """Write what is still queued (waiting for the store), then close the run: FINISHED,
        FAILED, or KILLED when Ctrl-C or SIGTERM stopped it. If the store never returns, the queued
        values go to ``unwritten_metrics-<run id>.jsonl`` and the error names the store."""
        if not self._initialized:
            return
        try:
            self._pending.flush(self._write_metrics, patient=True)
        except TrackingStoreUnavailable as err:
            saved = self._pending.save(Path(f"unwritten_metrics-{self.run_id}.jsonl"))
            raise TrackingStoreUnavailable(
                f"{err}; the {len(self._pending.values)} metric value(s) not written "
                f"are kept in {saved.resolve()}"
            ) from err
        if status == "success" and self.hold_open:
            return  # the fit's final test follows and closes the run
        if status == "failed" and self.interrupted:
            status = "KILLED"
        super().finalize(status)


def git_state(cwd: str | Path | None = None) -> dict[str, str]:
    """The commit and dirty flag of the working tree, or 'unknown' outside a git checkout."""

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=cwd, capture_output=True, text=True, check=True
        ).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.CalledProcessError):
        return {"git_commit": "unknown", "git_dirty": "unknown"}
    return {
        "git_commit": commit,
        "git_dirty": str(dirty).lower(),
        "mlflow.source.git.commit": commit,
    }


def flatten(config: Any, prefix: str = "") -> dict[str, Any]:
    """Flatten nested dicts/lists to dotted keys; ``init_args`` levels are dropped for readability."""
    out: dict[str, Any] = {}
    if isinstance(config, dict):
        items = config.items()
    elif isinstance(config, (list, tuple)) and any(
        isinstance(v, (dict, list, tuple)) for v in config
    ):
        items = ((str(i), v) for i, v in enumerate(config))
    else:
        return {prefix: config}
    for key, value in items:
        if key == "init_args":
            out.update(flatten(value, prefix))
            continue
        out.update(flatten(value, f"{prefix}.{key}" if prefix else str(key)))
    return out


def mlflow_logger(trainer: pl.Trainer) -> IntentlabMLFlowLogger | None:
    for logger in trainer.loggers:
        if isinstance(logger, MLFlowLogger):
            return logger
    return None


def log_params_once(logger: MLFlowLogger, params: dict[str, Any]) -> None:
    """Log parameters; on a resumed run keep those already there (MLflow params are immutable)."""
    from mlflow.entities import Param

    client, run_id = logger.experiment, logger.run_id
    existing = client.get_run(run_id).data.params
    fresh = []
    for key, value in params.items():
        text = "None" if value is None else str(value)
        text = text[:MAX_PARAM_LENGTH]
        if key in existing:
            if existing[key] != text:
                warnings.warn(
                    f"parameter {key!r} changed on resume ({existing[key]!r} -> {text!r}); keeping the first",
                    stacklevel=2,
                )
            continue
        fresh.append(Param(key=key[:250], value=text))
    for i in range(0, len(fresh), 100):
        client.log_batch(run_id, params=fresh[i : i + 100])


class LogConfigToMLflow(SaveConfigCallback):
    """Log the resolved config as ``config.yaml`` and its flattened values as parameters."""

    def save_config(self, trainer: pl.Trainer, pl_module: pl.LightningModule, stage: str) -> None:
        logger = mlflow_logger(trainer)
        if logger is None or trainer.global_rank != 0:
            return
        text = self.parser.dump(self.config, skip_unset=False)
        logger.experiment.log_text(
            logger.run_id, text, f"config_{stage}.yaml" if stage != "fit" else "config.yaml"
        )
        import yaml

        log_params_once(logger, flatten(yaml.safe_load(text)))


class RunRecorder(pl.Callback):
    """Tag the run (git state, data fingerprint), put the run id into every checkpoint, and mark a
    run stopped by Ctrl-C or SIGTERM as interrupted (it ends KILLED, not FAILED)."""

    def setup(self, trainer: pl.Trainer, pl_module: pl.LightningModule, stage: str) -> None:
        logger = mlflow_logger(trainer)
        if logger is None or trainer.global_rank != 0:
            return
        tags = git_state(Path(__file__).resolve().parent)
        fingerprint = getattr(trainer.datamodule, "fingerprint", None)
        if fingerprint:
            tags["data_fingerprint"] = str(fingerprint)
            before = logger.experiment.get_run(logger.run_id).data.tags.get("data_fingerprint")
            if stage == "fit" and before and before != str(fingerprint):
                # a resumed fit whose data changed (other settings, a new generator version)
                raise RuntimeError(
                    f"MLflow run {logger.run_id} was trained on data {before}, but the data are now "
                    f"{fingerprint}: resuming would continue its checkpoint on other data. Start a "
                    "new run instead (without --ckpt_path last; for a sweep child, remove its "
                    "folder under checkpoints/ and its MLflow run)"
                )
        for key, value in tags.items():
            logger.experiment.set_tag(logger.run_id, key, value)

    def on_save_checkpoint(self, trainer, pl_module, checkpoint: dict[str, Any]) -> None:
        logger = mlflow_logger(trainer)
        if logger is not None:
            checkpoint[RUN_ID_KEY] = logger.run_id

    def on_exception(
        self, trainer: pl.Trainer, pl_module: pl.LightningModule, exception: BaseException
    ) -> None:
        """Ctrl-C and SIGTERM (a cancelled sweep child, a scheduler's stop) end the run KILLED."""
        logger = mlflow_logger(trainer)
        if isinstance(logger, IntentlabMLFlowLogger) and isinstance(
            exception, (KeyboardInterrupt, SIGTERMException)
        ):
            logger.interrupted = True
