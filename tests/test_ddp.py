"""Two-process CPU DDP (gloo) through the real CLI: one MLflow run, identical optimistic buffers."""

import json
from pathlib import Path

import pytest
from conftest import TINY_GOAL, goal_configs, run_cli
from mlflow import MlflowClient

pytestmark = pytest.mark.slow  # end-to-end runs through the real CLI


def test_two_process_ddp_keeps_ranks_consistent(workdir):
    env = {"PYTHONPATH": str(Path(__file__).parent), "OMP_NUM_THREADS": "1"}
    run_cli(
        [
            "fit",
            *goal_configs("ids"),
            *TINY_GOAL,
            "--trainer.strategy",
            "ddp",
            "--trainer.devices",
            "2",
            "--trainer.accelerator",
            "cpu",
            "--trainer.max_epochs",
            "2",
            "--model.init_args.buffer_size",
            "1000",
            "--trainer.callbacks+=ddp_probe.BufferProbe",
            "--trainer.callbacks.output=probe.json",
        ],
        workdir,
        env=env,
    )
    probe = json.loads((workdir / "probe.json").read_text())
    assert probe["world_size"] == 2
    assert probe["identical"], "optimistic buffers diverged across ranks"
    # 128 training images, batch 32 per rank -> 2 steps per epoch per rank, 2 epochs; each step
    # pushes the best z of both ranks' windows (2 x 32); without the all-gather DDP's buffer
    # broadcast leaves rank 0's 4 x 32 only
    assert probe["steps"] == 4 and probe["sizes"] == [4 * 64, 4 * 64]
    client = MlflowClient(f"sqlite:///{workdir}/mlruns/mlflow.db")
    runs = client.search_runs([client.get_experiment_by_name("isnn-goal").experiment_id])
    assert len(runs) == 1 and runs[0].info.status == "FINISHED"  # rank 1 logs nothing of its own
    assert {"val/min_dist", "test/min_dist", "test/coverage"} <= set(runs[0].data.metrics)
