"""``intentlab sweep FILE --retest CHILD``: a finished child's best.ckpt tested again under its own
configuration, into ``<sweep>-retest``, tagged with the child's run (what ``report --retests``
reads); unknown or unfinished children and options that would change what is tested are refused
before anything runs."""

import os

import pytest
from conftest import GOAL, run_here
from mlflow import MlflowClient
from test_sweep import children, write_sweep

from intentlab.tracking_store import TESTED_FROM_TAG

pytestmark = pytest.mark.slow  # end-to-end runs through the real CLI


def test_a_finished_child_is_tested_again_under_its_own_configuration(workdir):
    path = write_sweep(workdir, "retested", {"nn": {"configs": [str(GOAL / "nn.yaml")]}}, seeds=[0])
    early = run_here(["sweep", str(path), "--retest", "nn-seed0"], workdir, check=False)
    assert early.returncode != 0 and "no best.ckpt for nn-seed0" in early.stderr, early.stderr
    assert run_here(["sweep", str(path), "--no-report"], workdir, check=False).returncode == 0
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    (child,) = children(client, "retested")

    for args, message in [
        (["--retest", "nn-seed1"], "no such child in retested (its children: nn-seed0)"),
        (["--retest", "nn-seed0", "--ckpt_path", "x.ckpt"], "--ckpt_path cannot be changed"),
        (["--retest", "nn-seed0", "--data.init_args.num_test"], "must be --KEY VALUE pairs"),
        (["--data.init_args.num_test", "16"], "unrecognized arguments: --data.init_args.num_test"),
    ]:
        refused = run_here(["sweep", str(path), *args], workdir, check=False)
        assert refused.returncode != 0 and message in refused.stderr, refused.stderr[-2000:]
    assert client.get_experiment_by_name("retested-retest") is None  # nothing ran

    done = run_here(
        ["sweep", str(path), "--retest", "nn-seed0", "--data.init_args.num_test", "16"], workdir
    )
    assert "retested 1 of 1" in done.stdout
    (retest,) = client.search_runs([client.get_experiment_by_name("retested-retest").experiment_id])
    assert retest.info.status == "FINISHED" and retest.info.run_name == "nn-seed0"
    assert retest.data.tags[TESTED_FROM_TAG] == child.info.run_id
    assert retest.data.params["ckpt_path"].endswith("best.ckpt")
    assert retest.data.params["data.num_test"] == "16"  # the option passed on
    for key in ("model.class_path", "seed_everything", "data.image_size"):
        assert retest.data.params[key] == child.data.params[key]  # the child's own settings
    assert "test/min_dist" in retest.data.metrics
    assert (workdir / "logs" / "retested-retest" / "nn-seed0.log").is_file()
