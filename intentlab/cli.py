"""``intentlab``: Lightning's CLI for training and evaluation, plus the project's subcommands.

``intentlab fit|validate|test|predict --config FILE [--config FILE2] [--dotted.key value]`` is
LightningCLI (OmegaConf parser mode, so configs may interpolate ``${...}``), set up so that every
run is tracked in MLflow (see :mod:`intentlab.tracking`), checkpoints go to
``checkpoints/<experiment>/<run name>/`` and ``fit --ckpt_path last`` resumes both the training
state (from the newer of ``last.ckpt`` and ``resume.ckpt``, :mod:`intentlab.resume_point`) and the
same MLflow run. ``fit`` ends with a test on the best checkpoint unless
``--test_after_fit false``.

``intentlab sweep FILE``, ``intentlab report SWEEP`` and ``intentlab data NAME`` are documented in
:mod:`intentlab.sweep`, :mod:`intentlab.report` and :mod:`intentlab.data`.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
from lightning.pytorch.cli import LightningArgumentParser, LightningCLI
from lightning.pytorch.utilities.model_helpers import is_overridden

from intentlab.config_files import config_file_problem
from intentlab.model_checkpoint import ModelCheckpoint
from intentlab.periodic_checkpoint import PeriodicCheckpoint
from intentlab.progress import EpochSummary
from intentlab.resume_point import newest_resume_point
from intentlab.tracking import (
    RUN_ID_KEY,
    IntentlabMLFlowLogger,
    LogConfigToMLflow,
    RunRecorder,
    mlflow_logger,
)
from intentlab.tracking_store import RESUMED_FROM_TAG, TESTED_FROM_TAG, active_tracking_uri
from intentlab.training_clock import TrainingClock
from lightning_modules.checkpoint_file import checkpoint_classes, read_checkpoint

LOGGER_CLASS = f"{IntentlabMLFlowLogger.__module__}.{IntentlabMLFlowLogger.__name__}"
CHECKPOINT_ROOT = Path("checkpoints")


def _get(ns: Any, key: str, default: Any = None) -> Any:
    value = ns.get(key, default) if hasattr(ns, "get") else getattr(ns, key, default)
    return default if value is None else value


def run_id_from_checkpoint(path: Path) -> str | None:
    """The MLflow run id stored in a checkpoint by :class:`RunRecorder`, if any (read safely)."""
    return read_checkpoint(path).get(RUN_ID_KEY)


def _config_class(cfg: Any, key: str) -> str | None:
    entry = _get(cfg, key)
    value = _get(entry, "class_path") if entry is not None else None
    return str(value) if value else None


def check_checkpoint_matches(path: Path, cfg: Any) -> str | None:
    """Read ``path`` safely and refuse it when its model or data class differs from the config's.

    Returns the MLflow run id stored in it. Runs before any MLflow run is opened, so a checkpoint
    of another method family never reopens (and fails) that family's run.
    """
    checkpoint = read_checkpoint(path)
    for what, recorded, configured in zip(
        ("model", "data"),
        checkpoint_classes(checkpoint),
        (_config_class(cfg, "model"), _config_class(cfg, "data")),
    ):
        if recorded and configured and recorded != configured:
            raise ValueError(
                f"ckpt_path={path} was written by {what} class {recorded}, but the config's {what} is "
                f"{configured}; resume it with the config it was trained with (its run's config.yaml in MLflow), "
                f"or drop --ckpt_path to start afresh"
            )
    return checkpoint.get(RUN_ID_KEY)


#: subcommands whose explicit model options win over the checkpoint's hyper-parameters
EVALUATION_SUBCOMMANDS = ("test", "validate", "predict")


def explicit_model_options(command_line: list[str]) -> list[str]:
    """The model options named on a command line, as config keys: ``--model.init_args.k 5`` and
    ``--model.init_args.k=5`` give ``model.init_args.k``; ``--model.k`` too."""
    keys = []
    for token in command_line:
        if not token.startswith("--model."):
            continue
        name = token[2:].split("=", 1)[0]
        if not name.startswith("model.init_args."):
            name = "model.init_args." + name.removeprefix("model.")
        keys.append(name)
    return keys


def run_experiment(run_id: str, tracking_uri: str) -> str | None:
    """The experiment name of the active run ``run_id`` in the store at ``tracking_uri``; None if
    the store has no such run (or it was deleted)."""
    from mlflow import MlflowClient
    from mlflow.exceptions import MlflowException

    client = MlflowClient(tracking_uri)
    try:
        run = client.get_run(run_id)
    except MlflowException:
        return None
    if run.info.lifecycle_stage != "active":
        return None
    return client.get_experiment(run.info.experiment_id).name


class IntentlabCLI(LightningCLI):
    def __init__(self, args: list[str] | None = None, run: bool = True) -> None:
        super().__init__(
            model_class=pl.LightningModule,
            datamodule_class=pl.LightningDataModule,
            subclass_mode_model=True,
            subclass_mode_data=True,
            save_config_callback=LogConfigToMLflow,
            save_config_kwargs={"save_to_log_dir": False},
            parser_kwargs={"parser_mode": "omegaconf"},
            trainer_defaults={"logger": {"class_path": LOGGER_CLASS}},
            seed_everything_default=0,
            args=args,
            run=run,
        )

    def add_arguments_to_parser(self, parser: LightningArgumentParser) -> None:
        parser.add_lightning_class_args(ModelCheckpoint, "checkpoint")
        parser.set_defaults({"checkpoint.save_last": True})
        parser.add_argument(
            "--test_after_fit",
            type=bool,
            default=True,
            help="after fit, test the best checkpoint (fit only)",
        )

    def parse_arguments(self, parser: LightningArgumentParser, args: Any) -> None:
        from_command_line = args is None or isinstance(args, list)
        self._command_line = (
            list(sys.argv[1:] if args is None else args) if from_command_line else []
        )
        if from_command_line:
            problem = config_file_problem(self._command_line)
            if problem:
                # names the file, before jsonargparse's own message that does not
                parser.error(problem)
        super().parse_arguments(parser, args)
        subcommand = self.config.get("subcommand")
        # before Lightning reads the checkpoint's hyper-parameters (LightningCLI._parse_ckpt_path),
        # so that --ckpt_path last is a file by then, checked below like any other
        self._place_run(self.config[subcommand] if subcommand else self.config)
        if (
            subcommand
            and "weights_only" in self.config[subcommand]
            and self.config[subcommand].weights_only is None
        ):
            self.config[
                subcommand
            ].weights_only = True  # Lightning restores --ckpt_path without running code
        ckpt_path = self.config[subcommand].get("ckpt_path") if subcommand else None
        if ckpt_path and Path(str(ckpt_path)).is_file():
            # checked (safely) before Lightning reads its hparams and before any run is opened; the
            # run id is kept for the resume
            path = Path(str(ckpt_path))
            self._checkpoint_run_id = (
                path,
                check_checkpoint_matches(path, self.config[subcommand]),
            )

    def _parse_ckpt_path(self) -> None:
        """Lightning puts the checkpoint's model hyper-parameters over the parsed config. For
        ``test``, ``validate`` and ``predict``, a model option given on the command line (e.g.
        ``--model.init_args.eval_samples 100``) is the user's request for this evaluation and
        wins; ``fit`` keeps the checkpoint's (a resume continues the model it was)."""
        subcommand = self.config.get("subcommand")
        if subcommand not in EVALUATION_SUBCOMMANDS:
            super()._parse_ckpt_path()
            return
        before = self.config[subcommand].clone()
        super()._parse_ckpt_path()
        self._evaluation_overrides = []
        for key in explicit_model_options(getattr(self, "_command_line", [])):
            if key in before and before[key] != self.config[subcommand][key]:
                self._evaluation_overrides.append(key)
                print(
                    f"note: --{key} {before[key]} given, the checkpoint has "
                    f"{self.config[subcommand][key]}: using {before[key]}",
                    file=sys.stderr,
                )
                self.config[subcommand][key] = before[key]

    def instantiate_trainer(self, **kwargs: Any) -> pl.Trainer:
        trainer = super().instantiate_trainer(**kwargs)
        # always on, whatever callbacks the config lists
        trainer.callbacks += [
            RunRecorder(),
            EpochSummary(),
            TrainingClock(),
        ]
        if not any(isinstance(c, PeriodicCheckpoint) for c in trainer.callbacks):
            trainer.callbacks.append(PeriodicCheckpoint())  # unless the config sets its own
        return trainer

    # ---- run naming, checkpoint folder, resume --------------------------------------------------
    def _logger_args(self, cfg: Any) -> Any | None:
        logger = _get(cfg.trainer, "logger")
        for entry in logger if isinstance(logger, list) else [logger]:
            if entry is not None and _get(entry, "class_path") == LOGGER_CLASS:
                return entry.init_args
        return None

    def _place_run(self, cfg: Any) -> None:
        """The run's name (the last config file's stem unless given), its checkpoint folder
        (``checkpoints/<experiment>/<run name>``) and, for ``--ckpt_path last``, the file in it
        to resume from (:func:`intentlab.resume_point.newest_resume_point`)."""
        logger_args = self._logger_args(cfg)
        config_files = [Path(str(p)) for p in (_get(cfg, "config") or []) if p is not None]
        experiment = (
            _get(logger_args, "experiment_name", "intentlab")
            if logger_args is not None
            else "intentlab"
        )
        run_name = _get(logger_args, "run_name") if logger_args is not None else None
        if logger_args is not None and run_name is None:
            run_name = config_files[-1].stem if config_files else "run"
            logger_args.run_name = run_name
        if _get(cfg.checkpoint, "dirpath") is None:
            cfg.checkpoint.dirpath = str(CHECKPOINT_ROOT / experiment / (run_name or "run"))
        if _get(cfg, "ckpt_path") == "last":
            newest = newest_resume_point(cfg.checkpoint.dirpath)
            if newest is not None:  # the newest resume point, for Lightning too
                cfg.ckpt_path = str(newest)

    def before_instantiate_classes(self) -> None:
        cfg = self.config[self.subcommand] if self.subcommand else self.config
        logger_args = self._logger_args(cfg)
        ckpt_path = _get(cfg, "ckpt_path")
        if ckpt_path is None or logger_args is None or _get(logger_args, "run_id") is not None:
            return
        path = Path(str(ckpt_path))
        if ckpt_path in ("best", "last", "hpc", "registry") and not path.is_file():
            return  # Lightning resolves it (or says what is missing)
        if not path.is_file():
            raise FileNotFoundError(f"ckpt_path={ckpt_path}: no such checkpoint file")
        checked = getattr(self, "_checkpoint_run_id", None)
        run_id = (
            checked[1] if checked and checked[0] == path else check_checkpoint_matches(path, cfg)
        )
        if not run_id:
            return
        uri = _get(logger_args, "tracking_uri") or active_tracking_uri()
        experiment = run_experiment(run_id, uri)
        named = _get(logger_args, "experiment_name")
        overrides = getattr(self, "_evaluation_overrides", None)
        if self.subcommand != "fit" and (overrides or (experiment and named != experiment)):
            # another evaluation than the run's own, or into another experiment: its metrics go
            # to a run of their own, so the trained run (and the sweep tables read from it) keep
            # the numbers they were made with
            logger_args.tags = {**(_get(logger_args, "tags") or {}), TESTED_FROM_TAG: run_id}
            why = (
                f"{', '.join(overrides)} differ from the checkpoint's"
                if overrides
                else f"experiment {named}, not the run's own {experiment}"
            )
            print(
                f"note: {why}: testing into a new MLflow run tagged {TESTED_FROM_TAG}={run_id}",
                file=sys.stderr,
            )
            return
        if experiment is not None and named == experiment:
            logger_args.run_id = run_id  # continue the same MLflow run
            return
        if experiment is not None:
            print(
                f"note: ckpt_path={path} belongs to MLflow run {run_id} of experiment {experiment}; "
                f"training on into experiment {named}, in a new run tagged {RESUMED_FROM_TAG} "
                "(the run it came from is left as it is)",
                file=sys.stderr,
            )
        else:
            print(
                f"note: ckpt_path={path} belongs to MLflow run {run_id}, which is not in the store "
                f"{uri} (a checkpoint copied from another machine or store?); the training state "
                f"is resumed into a new run, tagged {RESUMED_FROM_TAG}",
                file=sys.stderr,
            )
        logger_args.tags = {**(_get(logger_args, "tags") or {}), RESUMED_FROM_TAG: run_id}

    # ---- data and model agree, before any data is generated or read --------------------------------
    def _check_data(self) -> None:
        check = getattr(self.model, "check_data", None)
        if check is not None and self.datamodule is not None:
            check(self.datamodule)

    def before_fit(self) -> None:
        self._check_data()
        prepare = getattr(self.model, "load_pretrained", None)
        if prepare is not None:
            # a pretrained part is read (and checked) before any data is generated; a resumed
            # fit's checkpoint holds it as trained since (lightning_modules/pretrained_part.py)
            prepare(resuming=self.config[self.subcommand].get("ckpt_path") is not None)
        logger = mlflow_logger(self.trainer)
        if logger is not None and self._tests_after_fit():
            logger.hold_open = True  # the run is FINISHED only once the final test has ended

    def _tests_after_fit(self) -> bool:
        return bool(self.config[self.subcommand].get("test_after_fit", True)) and is_overridden(
            "test_dataloader", self.datamodule, pl.LightningDataModule
        )

    def before_validate(self) -> None:
        self._check_data()

    def before_test(self) -> None:
        self._check_data()

    def after_fit(self) -> None:
        logger = mlflow_logger(self.trainer)
        if logger is not None:
            # the final test's end closes the run (an interrupted fit was closed as failed already)
            logger.hold_open = False
        if not self._tests_after_fit() or self.trainer.interrupted:
            return
        best = getattr(self.trainer.checkpoint_callback, "best_model_path", "")
        self.trainer.test(
            self.model, datamodule=self.datamodule, ckpt_path=best or None, weights_only=True
        )
