"""Where runs go: the MLflow store, without Lightning.

``$MLFLOW_TRACKING_URI`` if set, else ``sqlite:///mlruns/mlflow.db`` with artifacts beside it under
``mlruns/artifacts/``. What only reads or prepares the store (the report, the sweep runner's parent
run and lock) imports this and not :mod:`intentlab.tracking`, whose Lightning import costs about
10 s of a process's start.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

DEFAULT_TRACKING_URI = "sqlite:///mlruns/mlflow.db"
# the tag of a run that tested another run's checkpoint with other evaluation options or into
# another experiment (cli.py)
TESTED_FROM_TAG = "tested_from_run_id"
# the tag of a fit resumed from another run's checkpoint into a new run: the checkpoint's run is
# not in the store, or the fit goes on into another experiment (cli.py)
RESUMED_FROM_TAG = "resumed_from_run_id"


def is_retest(run: Any) -> bool:
    """Whether an MLflow run is a later test of another run's checkpoint (tagged
    ``tested_from_run_id`` by ``intentlab test``), not a fit. Run from a sweep child's logged
    config it carries the child's parent and tags, yet it is no attempt of the child: the report
    and the sweep runner both pass over it."""
    return TESTED_FROM_TAG in run.data.tags


def active_tracking_uri() -> str:
    """``$MLFLOW_TRACKING_URI`` if set, else the project store ``sqlite:///mlruns/mlflow.db``."""
    return os.environ.get("MLFLOW_TRACKING_URI") or DEFAULT_TRACKING_URI


def sqlite_store_dir(uri: str) -> Path | None:
    """The folder holding a ``sqlite:///`` store, created if missing; None for other stores."""
    if not uri.startswith("sqlite:///"):
        return None
    folder = Path(uri[len("sqlite:///") :]).parent
    folder.mkdir(parents=True, exist_ok=True)
    return folder.resolve()


_READY_STORES: set[str] = set()


def ensure_store(uri: str) -> None:
    """Create a ``sqlite:///`` store's schema under an exclusive lock, once per process.

    Two processes opening a fresh store at once (two ``intentlab fit`` started together) would
    both run MLflow's schema migrations and one would fail ("duplicate column name"); with the
    lock the second waits and finds the schema made. Other stores are left to their server."""
    folder = sqlite_store_dir(uri)
    if folder is None or uri in _READY_STORES:
        return
    import fcntl

    from mlflow.tracking import MlflowClient

    lock = folder / "locks" / "store-schema.lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a+") as handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)  # released when the file closes
        MlflowClient(uri).search_experiments(max_results=1)
    _READY_STORES.add(uri)


def safe_name(name: str) -> str:
    """``name`` as a file name: letters, digits and ``-_.`` kept, anything else ``_``."""
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


def default_artifact_location(uri: str, experiment_name: str) -> str | None:
    """Artifacts of a local sqlite store live beside it, in ``artifacts/<experiment>``."""
    folder = sqlite_store_dir(uri)
    if folder is None:
        return None  # a tracking server decides for itself
    return (folder / "artifacts" / safe_name(experiment_name)).as_uri()


def experiment_id(client: Any, name: str, uri: str) -> str:
    """The id of experiment ``name`` in the store ``uri``, read through ``client`` (an
    ``MlflowClient`` or one that wraps it); created if missing, with its artifacts beside a sqlite
    store (:func:`default_artifact_location`). Another process creating it first is no error."""
    from mlflow.exceptions import MlflowException

    found = client.get_experiment_by_name(name)
    if found is not None:
        return found.experiment_id
    try:
        return client.create_experiment(name, default_artifact_location(uri, name))
    except MlflowException:  # another process created it first
        found = client.get_experiment_by_name(name)
        if found is None:
            raise
        return found.experiment_id


def use_experiment(name: str, uri: str | None = None) -> str:
    """Make ``name`` the active MLflow experiment of the store ``uri`` (default: the active store)
    and return its id. A new experiment gets its artifacts beside a sqlite store
    (:func:`default_artifact_location`), as a fit's do; ``mlflow.set_experiment`` alone would put
    them under ``./mlruns`` of whatever folder the process runs in."""
    import mlflow

    uri = uri or active_tracking_uri()
    ensure_store(uri)
    mlflow.set_tracking_uri(uri)
    found = experiment_id(mlflow.tracking.MlflowClient(uri), name, uri)
    mlflow.set_experiment(experiment_id=found)
    return found
