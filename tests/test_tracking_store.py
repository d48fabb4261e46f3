"""Tracking that survives a busy store, a crash-and-resume and Ctrl-C: one value per step, true statuses."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import TINY_GOAL, default_sigint, goal_configs, run_cli
from mlflow import MlflowClient

from intentlab.store_retry import (
    TrackingStoreUnavailable,
    call_with_retry,
    sigint_deferred,
    store_unavailable,
)
from intentlab.tracking import IntentlabMLFlowLogger

CALLBACKS_ENV = {"PYTHONPATH": str(Path(__file__).parent)}


def test_only_a_busy_or_unreachable_store_is_waited_for():
    assert store_unavailable(RuntimeError("(sqlite3.OperationalError) database is locked"))
    assert store_unavailable(ConnectionError("refused"))
    assert not store_unavailable(ValueError("Invalid metric name: 'a//b'"))
    calls = []

    def flaky():
        calls.append(1)
        if len(calls) < 3:
            raise RuntimeError("database is locked")
        return "written"

    assert (
        call_with_retry(flaky, "sqlite:///x.db", "a test write", 30) == "written"
        and len(calls) == 3
    )
    with pytest.raises(ValueError, match="Invalid metric"):  # a real error is not retried
        call_with_retry(lambda: (_ for _ in ()).throw(ValueError("Invalid metric")), "s", "w", 30)


def test_a_store_that_stays_unavailable_fails_the_run_naming_it_and_keeps_the_values(
    workdir, monkeypatch
):
    # the store answers the first write, then stays locked (what sqlite says after its busy timeout;
    # the end-to-end test below holds a real lock)
    uri = os.environ["MLFLOW_TRACKING_URI"]
    logger = IntentlabMLFlowLogger(experiment_name="locked", run_name="r")
    logger.log_metrics({"train/loss": 1.5}, step=0)  # written: the store is free

    def locked(*args, **kwargs):
        raise RuntimeError("(sqlite3.OperationalError) database is locked")

    monkeypatch.setattr(logger._raw_client, "log_batch", locked)
    started = time.monotonic()
    logger.log_metrics({"train/loss": 0.5}, step=1)  # queued, training goes on at once
    assert time.monotonic() - started < 1 and len(logger._pending.values) == 1
    monkeypatch.setenv("INTENTLAB_STORE_WAIT_S", "2")
    with pytest.raises(
        TrackingStoreUnavailable, match=rf"MLflow store {uri} unavailable .* kept in .*unwritten"
    ):
        logger.finalize("success")
    saved = (workdir / f"unwritten_metrics-{logger.run_id}.jsonl").read_text()
    assert '"key": "train/loss"' in saved and '"value": 0.5' in saved and '"step": 1' in saved
    client = MlflowClient(uri)
    assert [m.value for m in client.get_metric_history(logger.run_id, "train/loss")] == [1.5]


@pytest.fixture
def ctrl_c_raises():
    """SIGINT handled as Python's default (KeyboardInterrupt), whatever the suite inherited."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def test_a_ctrl_c_during_a_store_write_is_raised_once_the_write_is_done(workdir, ctrl_c_raises):
    # raised inside SQLAlchemy, the KeyboardInterrupt left the sqlite store locked by the process
    # itself: its KILLED status then waited out the whole store wait
    logger = IntentlabMLFlowLogger(experiment_name="ctrl-c", run_name="r")
    logger.log_metrics({"train/loss": 1.5}, step=0)
    real_write, done = logger._raw_client.log_batch, []

    def write_pressed_once(*args, **kwargs):
        signal.raise_signal(signal.SIGINT)  # Ctrl-C arrives mid-write
        real_write(*args, **kwargs)
        done.append(1)

    logger._raw_client.log_batch = write_pressed_once
    with pytest.raises(KeyboardInterrupt):
        logger.log_metrics({"train/loss": 0.5}, step=1)
    assert done == [1] and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    logger._raw_client.log_batch = real_write
    logger.interrupted = True
    logger.finalize("failed")
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    assert [m.value for m in client.get_metric_history(logger.run_id, "train/loss")] == [1.5, 0.5]
    assert client.get_run(logger.run_id).info.status == "KILLED"


def test_a_second_ctrl_c_during_a_write_is_not_held(ctrl_c_raises):
    reached = []
    with pytest.raises(KeyboardInterrupt), sigint_deferred():
        signal.raise_signal(signal.SIGINT)
        reached.append("first held")
        signal.raise_signal(signal.SIGINT)
        reached.append("second held")
    assert reached == ["first held"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with sigint_deferred():  # a block without Ctrl-C raises nothing and restores the handler
        pass
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.slow
def test_a_store_locked_for_25_s_during_training_does_not_stop_it(workdir):
    # MLflow's sqlite sessions wait 20 s for a lock; a longer one (30 s) made the fit fail before
    args = [
        "fit",
        *goal_configs("ids"),
        *TINY_GOAL,
        "--trainer.max_epochs",
        "6",
        "--trainer.callbacks+=crash_callback.LockStoreAtEpoch",
        "--trainer.callbacks.lock_at_epoch=1",
        "--trainer.callbacks.seconds=25",
    ]
    proc = run_cli(args, workdir, env=CALLBACKS_ENV)
    assert "is unavailable" in proc.stderr and "available again" in proc.stderr
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    (run,) = client.search_runs([client.get_experiment_by_name("isnn-goal").experiment_id])
    assert run.info.status == "FINISHED"
    steps = [m.step for m in client.get_metric_history(run.info.run_id, "val/min_dist")]
    assert len(steps) == 6 and len(set(steps)) == 6


@pytest.mark.slow
def test_ctrl_c_ends_a_fit_killed_not_failed(workdir):
    args = ["fit", *goal_configs("ids"), *TINY_GOAL, "--trainer.max_epochs", "1000"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "intentlab", *args],
        cwd=workdir,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=default_sigint,
    )
    try:
        last = workdir / "checkpoints" / "isnn-goal" / "goal-ids" / "last.ckpt"
        deadline = time.time() + 300
        while not last.is_file() and time.time() < deadline:  # training: the first epoch is done
            time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    (run,) = client.search_runs([client.get_experiment_by_name("isnn-goal").experiment_id])
    assert run.info.status == "KILLED"
