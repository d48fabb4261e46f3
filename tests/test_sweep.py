"""Sweeps through the real CLI: parallel children, kill and rerun, failures, report, dashboard."""

import csv
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import time
import urllib.request

import pytest
import yaml
from conftest import GOAL, default_sigint, run_here
from mlflow import MlflowClient

from intentlab.sweep import main as sweep_main

pytestmark = pytest.mark.slow  # end-to-end runs through the real CLI

TINY = {
    "data.init_args.num_train": 96,
    "data.init_args.num_val": 32,
    "data.init_args.num_test": 32,
    "data.init_args.image_size": 16,
    "data.init_args.batch_size": 32,
    "data.init_args.cache_dir": "data",
    "trainer.max_epochs": 1,
    "trainer.enable_model_summary": False,
}


def write_sweep(folder, name, variants, seeds=(0, 1), keep_order=False):
    spec = {
        "name": name,
        "base": [str(GOAL / "base.yaml")],
        "variants": variants,
        "seeds": list(seeds),
        "metrics": ["test/min_dist", "test/coverage"],
        "overrides": TINY,
    }
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=not keep_order))
    return path


def children(client, name):
    exp = client.get_experiment_by_name(name)
    runs = client.search_runs([exp.experiment_id], max_results=1000)
    return [r for r in runs if "sweep_parent" not in r.data.tags]


def test_children_come_seed_major_so_a_stopped_sweep_leaves_whole_seeds(workdir):
    from intentlab.sweep import Sweep

    path = write_sweep(
        workdir,
        "order",
        {"nn": {"configs": [str(GOAL / "nn.yaml")]}, "ids": {"configs": [str(GOAL / "ids.yaml")]}},
        seeds=(0, 1),
        keep_order=True,
    )
    order = [(c.name, c.seed) for c in Sweep.load(path).children()]
    assert order == [("nn-seed0", 0), ("ids-seed0", 0), ("nn-seed1", 1), ("ids-seed1", 1)]


def test_seed_in_a_string_override_names_each_child_s_own_file(workdir):
    from intentlab.sweep import Sweep

    spec = {
        "name": "per-seed",
        "base": [str(GOAL / "base.yaml")],
        "variants": {
            "nn": {
                "configs": [str(GOAL / "nn.yaml")],
                "overrides": {"model.init_args.init_trunk_from": "states/nn-seed{seed}.ckpt"},
            }
        },
        "seeds": [3, 7],
        "metrics": ["test/coverage"],
        "overrides": {"data.init_args.cache_dir": "data/{seed}/{seed}", "trainer.max_epochs": 2},
    }
    path = workdir / "per-seed.yaml"
    path.write_text(yaml.safe_dump(spec))
    rows = [
        (
            c.seed,
            c.overrides["model.init_args.init_trunk_from"],
            c.overrides["data.init_args.cache_dir"],
            c.overrides["trainer.max_epochs"],
        )
        for c in Sweep.load(path).children()
    ]
    assert rows == [
        (3, "states/nn-seed3.ckpt", "data/3/3", 2),
        (7, "states/nn-seed7.ckpt", "data/7/7", 2),
    ]


def test_dry_run_lists_children_and_a_typo_fails_before_anything_runs(workdir, capsys):
    path = write_sweep(
        workdir,
        "dry",
        {"nn": {"configs": [str(GOAL / "nn.yaml")]}, "ids": {"configs": [str(GOAL / "ids.yaml")]}},
    )
    sweep_main([str(path), "--dry-run"])
    out = capsys.readouterr().out
    assert "nn-seed0" in out and "ids-seed1" in out and "4 children, all configs valid" in out
    bad = write_sweep(
        workdir,
        "typo",
        {
            "ids": {
                "configs": [str(GOAL / "ids.yaml")],
                "overrides": {"model.init_args.num_sampels": 3},
            }
        },
    )
    started = time.time()
    with pytest.raises(SystemExit, match="num_sampels"):
        sweep_main([str(bad)])
    assert time.time() - started < 30
    assert not (workdir / "mlruns" / "mlflow.db").exists() or not MlflowClient(
        os.environ["MLFLOW_TRACKING_URI"]
    ).get_experiment_by_name("typo")


@pytest.fixture(scope="module")
def killed_and_rerun_sweep(tmp_path_factory):
    """A 2 variants x 2 seeds sweep with 2 workers, interrupted after its first child finished,
    then run again to the end."""
    folder = tmp_path_factory.mktemp("sweep")
    uri = f"sqlite:///{folder}/mlruns/mlflow.db"
    env = {**os.environ, "MLFLOW_TRACKING_URI": uri}
    path = write_sweep(
        folder,
        "tiny",
        {"nn": {"configs": [str(GOAL / "nn.yaml")]}, "ids": {"configs": [str(GOAL / "ids.yaml")]}},
    )
    cmd = [sys.executable, "-m", "intentlab", "sweep", str(path), "--workers", "2"]
    proc = subprocess.Popen(
        cmd,
        cwd=folder,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=default_sigint,
    )
    client = MlflowClient(uri)
    deadline = time.time() + 300
    finished_before = []
    while time.time() < deadline and proc.poll() is None:
        time.sleep(1)
        if client.get_experiment_by_name("tiny") is None:
            continue
        finished_before = [
            r
            for r in children(client, "tiny")
            if r.info.status == "FINISHED" and "wall_time_s" in r.data.tags
        ]
        if finished_before:
            break
    assert finished_before, "no child finished in time"
    proc.send_signal(signal.SIGINT)  # Ctrl-C
    first_out, _ = proc.communicate(timeout=180)
    after_kill = children(client, "tiny")
    with pytest.MonkeyPatch.context() as patch:  # the rerun's own process is not under test
        patch.setenv("MLFLOW_TRACKING_URI", uri)
        rerun = run_here(cmd[3:], folder, check=False)
    assert rerun.returncode == 0, rerun.stdout[-3000:] + rerun.stderr[-3000:]
    return {
        "folder": folder,
        "uri": uri,
        "client": client,
        "finished_before": finished_before,
        "after_kill": after_kill,
        "first_out": first_out,
        "rerun_out": rerun.stdout + rerun.stderr,
    }


def test_interrupt_leaves_nothing_running_and_rerun_completes_only_the_missing(
    killed_and_rerun_sweep,
):
    s = killed_and_rerun_sweep
    # Ctrl-C: the children in flight end KILLED (as the README says), none RUNNING or FAILED
    assert all(r.info.status in ("FINISHED", "KILLED") for r in s["after_kill"]), [
        (r.info.run_name, r.info.status) for r in s["after_kill"]
    ]
    runs = children(s["client"], "tiny")
    finished = [r for r in runs if r.info.status == "FINISHED"]
    keys = sorted((r.data.tags["variant"], r.data.tags["seed"]) for r in finished)
    assert keys == [("ids", "0"), ("ids", "1"), ("nn", "0"), ("nn", "1")]  # all four, none twice
    # every child finished before the interrupt is kept, not run again (with 2 workers a second
    # child may finish between the poll that saw the first one and the Ctrl-C)
    before = {r.info.run_id for r in s["after_kill"] if r.info.status == "FINISHED"}
    assert (
        {r.info.run_id for r in s["finished_before"]} <= before <= {r.info.run_id for r in finished}
    )
    assert 1 <= len(before) < 4
    assert f"{len(before)} already finished" in s["rerun_out"]
    for r in finished:
        assert r.data.tags["sweep"] == "tiny" and len(r.data.tags["config_hash"]) == 16
        assert r.data.params["seed_everything"] == r.data.tags["seed"]
        logs = [a.path for a in s["client"].list_artifacts(r.info.run_id, "logs")]
        assert logs == [f"logs/{r.info.run_name}.log"]
    parents = [
        p
        for p in s["client"].search_runs([finished[0].info.experiment_id])
        if "sweep_parent" in p.data.tags
    ]
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    assert {r.data.tags["mlflow.parentRunId"] for r in runs} == {parents[0].info.run_id}


def test_report_numbers_equal_the_mlflow_metrics(killed_and_rerun_sweep):
    s = killed_and_rerun_sweep
    finished = [r for r in children(s["client"], "tiny") if r.info.status == "FINISHED"]
    with open(s["folder"] / "reports" / "tiny" / "report.csv") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], {row[0]: row for row in rows[1:]}
    assert header[:3] == ["variant", "test/min_dist", "test/coverage"]
    for variant in ("nn", "ids"):
        for col, metric in ((1, "test/min_dist"), (2, "test/coverage")):
            values = [r.data.metrics[metric] for r in finished if r.data.tags["variant"] == variant]
            mean, std = statistics.mean(values), statistics.stdev(values)
            assert body[variant][col] == f"{mean:.3f} ± {std:.3f}"
        assert body[variant][3].startswith("2 ")
    parent = [
        p
        for p in s["client"].search_runs([finished[0].info.experiment_id])
        if "sweep_parent" in p.data.tags
    ][0]
    assert {a.path for a in s["client"].list_artifacts(parent.info.run_id, "report")} == {
        "report/report.md",
        "report/report.csv",
        "report/report.png",
    }


def stop_process_group(proc, grace_s=30):
    """SIGTERM ``proc``'s process group, SIGKILL it if it has not exited within ``grace_s`` (a busy
    machine can slow a server's shutdown past any fixed wait); never leaves a process behind."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        pass
    except ProcessLookupError:
        return
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_mlflow_server_serves_the_sweep_over_rest(killed_and_rerun_sweep):
    s = killed_and_rerun_sweep
    port = free_port()
    mlflow_bin = os.path.join(os.path.dirname(sys.executable), "mlflow")
    # its own group: the server and its workers stop together
    server = subprocess.Popen(
        [
            mlflow_bin,
            "server",
            "--backend-store-uri",
            s["uri"],
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--workers",
            "1",
        ],
        cwd=s["folder"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    base = f"http://127.0.0.1:{port}/api/2.0/mlflow"

    def call(path, body=None):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(
            base + path, data=data, headers={"Content-Type": "application/json"}
        )
        with urllib.request.urlopen(req, timeout=10) as resp:
            return json.loads(resp.read())

    try:
        for _ in range(120):
            try:
                exp = call("/experiments/get-by-name?experiment_name=tiny")["experiment"]
                break
            except Exception:
                time.sleep(0.5)
        else:
            pytest.fail("mlflow server did not come up")
        runs = call("/runs/search", {"experiment_ids": [exp["experiment_id"]], "max_results": 100})[
            "runs"
        ]
        tags = [{t["key"]: t["value"] for t in r["data"].get("tags", [])} for r in runs]
        parent = [r for r, t in zip(runs, tags) if "sweep_parent" in t]
        kids = [
            (r, t)
            for r, t in zip(runs, tags)
            if t.get("mlflow.parentRunId") == parent[0]["info"]["run_id"]
        ]
        assert (
            len(parent) == 1 and len([k for k, t in kids if k["info"]["status"] == "FINISHED"]) == 4
        )
        run, _ = next((k, t) for k, t in kids if k["info"]["status"] == "FINISHED")
        params = {p["key"]: p["value"] for p in run["data"]["params"]}
        metrics = {m["key"]: m["value"] for m in run["data"]["metrics"]}
        assert params["model.objective"] in ("ids", "deterministic") and "test/min_dist" in metrics
        files = call(f"/artifacts/list?run_id={run['info']['run_id']}")["files"]
        assert {"config.yaml", "figures", "logs"} <= {f["path"] for f in files}
        report = call(f"/artifacts/list?run_id={parent[0]['info']['run_id']}&path=report")["files"]
        assert "report/report.md" in {f["path"] for f in report}
    finally:
        stop_process_group(server)


def test_failing_variant_is_failed_with_its_error_and_the_others_finish(workdir):
    path = write_sweep(
        workdir,
        "failing",
        {
            "ok": {"configs": [str(GOAL / "nn.yaml")]},
            # valid config, but the data provides 2-D actions: fails in setup, after validation
            "broken": {
                "configs": [str(GOAL / "nn.yaml")],
                "overrides": {"model.init_args.action_dim": 3},
            },
        },
        seeds=[0],
    )
    proc = run_here(["sweep", str(path), "--workers", "2"], workdir, check=False)
    assert proc.returncode == 1
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    status = {r.data.tags["variant"]: r for r in children(client, "failing")}
    assert status["ok"].info.status == "FINISHED"
    assert status["broken"].info.status == "FAILED"
    assert "action_dim" in status["broken"].data.tags["error"]
    # stderr is not a terminal: plain status lines, no bar redrawn with carriage returns (the
    # runner's, unit run/s, nor MLflow's as the report fetches the logged sweep file)
    assert "\r" not in proc.stderr and "run/s" not in proc.stderr
    status_lines = [line for line in proc.stderr.splitlines() if "] failing: " in line]
    assert status_lines[-1].endswith("failing: 1 of 2 done, 1 failed, 0 to run")


@pytest.mark.parametrize("kind", ["local", "debug"])
def test_executors_get_the_requested_time_limit(tmp_path, kind):
    from intentlab.sweep_runner import make_executor

    executor = make_executor(kind, tmp_path, timeout_min=600)
    # submitit's local default would be 2
    assert executor._executor.parameters["timeout_min"] == 600


def test_checkpoints_must_name_an_earlier_variant(workdir):
    path = write_sweep(
        workdir,
        "backwards",
        {
            "ids-from-nn": {
                "configs": [str(GOAL / "ids.yaml")],
                "checkpoints": {"model.init_args.init_trunk_from": "nn"},
            },
            "nn": {"configs": [str(GOAL / "nn.yaml")]},
        },
        seeds=[0],
        keep_order=True,
    )
    with pytest.raises(ValueError, match="not declared before it"):
        from intentlab.sweep import Sweep

        Sweep.load(path)


def test_a_changed_sweep_file_reruns_its_children_afresh_under_the_new_parent(workdir):
    """Adding a seed makes a new parent run; the child whose config is unchanged (seed 0) must train
    again under it, not resume the earlier parent's finished checkpoint into the earlier run."""
    variants = {"nn": {"configs": [str(GOAL / "nn.yaml")]}}
    path = write_sweep(workdir, "grown", variants, seeds=[0])
    assert run_here(["sweep", str(path)], workdir, check=False).returncode == 0
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    (first,) = children(client, "grown")
    write_sweep(workdir, "grown", variants, seeds=[0, 1])
    proc = run_here(["sweep", str(path)], workdir, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    runs = children(client, "grown")
    assert len(runs) == 3 and all(r.info.status == "FINISHED" for r in runs)
    parents = {r.data.tags["mlflow.parentRunId"] for r in runs}
    assert len(parents) == 2
    seed0 = [r for r in runs if r.data.tags["seed"] == "0"]
    assert (
        len(seed0) == 2
        and seed0[0].data.tags["mlflow.parentRunId"] != seed0[1].data.tags["mlflow.parentRunId"]
    )
    unchanged = client.get_run(first.info.run_id)
    assert unchanged.info.end_time == first.info.end_time  # nothing was logged into the earlier run
    new = next(r for r in seed0 if r.info.run_id != first.info.run_id)
    steps = [m.step for m in client.get_metric_history(new.info.run_id, "epoch")]
    # trained from 0
    assert steps == [m.step for m in client.get_metric_history(first.info.run_id, "epoch")]
    superseded = list((workdir / "checkpoints" / "grown").glob("nn-seed0-*.superseded-*"))
    assert len(superseded) == 1 and (superseded[0] / "last.ckpt").is_file()
    assert "starts afresh" in proc.stdout + proc.stderr


def test_only_runs_the_named_variants_with_their_sources_and_the_rest_later(workdir):
    """``--only ids-from-nn`` trains nn (its checkpoint source) and ids-from-nn, not the CVAE; the
    parent stays unfinished (KILLED) until a run without ``--only`` trains the rest under it."""
    path = write_sweep(
        workdir,
        "partial",
        {
            "nn": {"configs": [str(GOAL / "nn.yaml")]},
            "ids-from-nn": {
                "configs": [str(GOAL / "ids.yaml")],
                "checkpoints": {"model.init_args.init_trunk_from": "nn"},
            },
            "cvae": {"configs": [str(GOAL / "cvae.yaml")]},
        },
        seeds=[0],
        keep_order=True,
    )
    bad = run_here(["sweep", str(path), "--only", "ids"], workdir, check=False)
    assert bad.returncode != 0 and "no variant ids in this sweep" in bad.stderr
    proc = run_here(
        ["sweep", str(path), "--only", "ids-from-nn", "--no-report"], workdir, check=False
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    runs = {r.data.tags["variant"]: r for r in children(client, "partial")}
    assert set(runs) == {"nn", "ids-from-nn"}
    assert all(r.info.status == "FINISHED" for r in runs.values())
    exp = client.get_experiment_by_name("partial")
    (parent,) = [
        r for r in client.search_runs([exp.experiment_id]) if "sweep_parent" in r.data.tags
    ]
    assert parent.info.status == "KILLED"
    proc = run_here(["sweep", str(path), "--no-report"], workdir, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    runs = children(client, "partial")
    assert sorted(r.data.tags["variant"] for r in runs) == ["cvae", "ids-from-nn", "nn"]
    assert client.get_run(parent.info.run_id).info.status == "FINISHED"
    assert {r.data.tags["mlflow.parentRunId"] for r in runs} == {parent.info.run_id}


def test_a_variant_starts_only_from_a_known_best_checkpoint_of_its_upstream(workdir):
    """``next_ready``: a finished upstream folder without ``best.ckpt`` (written before the
    callback kept one) gives its one top-k file as ``best.ckpt``; with two the variant fails
    unrun, naming the folder."""
    from collections import deque
    from types import SimpleNamespace

    from tqdm.auto import tqdm

    from intentlab.sweep import Child
    from intentlab.sweep_runner import Counts, SweepRunner

    nn = Child("nn", 0, (), config_hash="a" * 16)
    ids = Child(
        "ids", 0, (), config_hash="b" * 16, needs={"model.init_args.init_trunk_from": "nn-seed0"}
    )
    runner = SweepRunner(SimpleNamespace(name="chain"), [nn, ids], workers=1)
    folder = runner.checkpoint_dir(nn)
    folder.mkdir(parents=True)
    for name in ["last.ckpt", "epoch=0-step=5.ckpt", "epoch=1-step=10.ckpt"]:
        (folder / name).write_bytes(name.encode())
    bar = tqdm(disable=True)
    counts, failed = Counts(total=2), set()
    assert runner.next_ready(deque([ids]), {nn.config_hash}, failed, counts, bar) is None
    assert failed == {"ids-seed0"} and counts.failed == 1
    (folder / "epoch=0-step=5.ckpt").unlink()
    counts, failed = Counts(total=2), set()
    assert runner.next_ready(deque([ids]), {nn.config_hash}, failed, counts, bar) is ids
    assert (folder / "best.ckpt").read_bytes() == b"epoch=1-step=10.ckpt" and not failed
