"""Two runners of one sweep, and a store holding repeated children: each (variant, seed) counts once."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import GOAL
from mlflow import MlflowClient
from test_sweep import children, write_sweep

from intentlab.report import collect
from intentlab.sweep_lock import SweepAlreadyRunning, SweepLock, lock_path


def wait_for_lock(path, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if path.is_file() and path.read_text().strip():
            return json.loads(path.read_text())
        time.sleep(0.2)
    raise AssertionError(f"no runner took {path} within {timeout} s")


def test_a_second_lock_holder_is_refused_naming_the_first_and_a_killed_holder_frees_it(workdir):
    path = lock_path("locked", os.environ["MLFLOW_TRACKING_URI"])
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            (
                "import sys, time; from intentlab.sweep_lock import SweepLock\n"
                f"lock = SweepLock({str(path)!r}, 'locked'); lock.acquire(); print('held', flush=True); time.sleep(600)"
            ),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(
            SweepAlreadyRunning, match=rf"'locked' is already being run by pid {holder.pid} on "
        ):
            SweepLock(path, "locked").acquire()
    finally:
        holder.send_signal(signal.SIGKILL)  # a crash: the operating system drops the lock
        holder.wait(timeout=30)
    with SweepLock(path, "locked"):
        assert json.loads(path.read_text())["pid"] == os.getpid()


@pytest.mark.slow
def test_two_runners_of_one_sweep_on_a_fresh_store_run_each_child_once(workdir):
    sweep = write_sweep(workdir, "twice", {"nn": {"configs": [str(GOAL / "nn.yaml")]}}, seeds=(0,))
    command = [
        sys.executable,
        "-m",
        "intentlab",
        "sweep",
        str(sweep),
        "--workers",
        "1",
        "--no-report",
    ]
    first = subprocess.Popen(
        command, cwd=workdir, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        wait_for_lock(lock_path("twice", os.environ["MLFLOW_TRACKING_URI"]))
        second = subprocess.run(command, cwd=workdir, capture_output=True, text=True, timeout=300)
        assert second.returncode != 0
        assert f"sweep 'twice' is already being run by pid {first.pid}" in second.stderr
        out, _ = first.communicate(timeout=600)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 0, out[-3000:]
    runs = children(MlflowClient(os.environ["MLFLOW_TRACKING_URI"]), "twice")
    assert [r.info.run_name for r in runs] == ["nn-seed0"]  # once, not once per runner


def test_the_report_counts_each_variant_and_seed_once_whatever_the_store_holds(workdir, capsys):
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    exp = client.create_experiment("dup")
    parent = client.create_run(exp, tags={"sweep_parent": "dup"}).info.run_id
    # seed 0 ran twice (two runners at once)
    for seed, value in (
        ("0", 1.0),
        ("0", 3.0),
        ("1", 2.0),
    ):
        run = client.create_run(
            exp, tags={"mlflow.parentRunId": parent, "variant": "ids", "seed": seed}
        )
        client.log_metric(run.info.run_id, "test/x", value)
        client.set_terminated(run.info.run_id, "FINISHED")
        time.sleep(0.01)  # distinct end times: the second seed-0 run is the newest
    _, _, _, rows = collect("dup", ["test/x"])
    (row,) = rows
    assert sorted(row.seeds) == ["0", "1"]
    assert sorted(row.values["test/x"]) == [2.0, 3.0]
    assert "2 finished runs of ids seed 0" in capsys.readouterr().out


def test_processes_opening_a_fresh_store_together_all_find_its_schema(tmp_path):
    """Without the schema lock, two of these would run MLflow's migrations at once and one fail
    with "duplicate column name" (checked: it does)."""
    uri = f"sqlite:///{tmp_path}/mlruns/mlflow.db"
    code = (
        "import sys; from intentlab.tracking_store import ensure_store; ensure_store(sys.argv[1]);"
        "from mlflow import MlflowClient; c = MlflowClient(sys.argv[1]);"
        "c.create_run(c.create_experiment(sys.argv[2])); print('ok')"
    )
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, uri, f"exp{i}"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(4)
    ]
    results = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, [err[-500:] for _, err in results]
    names = {e.name for e in MlflowClient(uri).search_experiments()}
    assert {f"exp{i}" for i in range(4)} <= names
