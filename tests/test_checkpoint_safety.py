"""Checkpoints a user hands in: never run code from them, refuse another family's, survive a new store."""

import os

import pytest
import torch
from conftest import REPO, TINY_GOAL, goal_configs, run_here
from mlflow import MlflowClient

from intentlab.cli import IntentlabCLI
from lightning_modules.checkpoint_file import UnsafeCheckpointError, read_checkpoint


class _RunsShell:
    """Pickles to ``os.system(command)``: what a crafted checkpoint would run on a plain unpickle."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self):
        return (os.system, (self.command,))


def crafted_checkpoint(folder, marker):
    path = folder / "crafted.ckpt"
    torch.save(
        {"state_dict": {}, "mlflow_run_id": "x", "payload": _RunsShell(f"touch {marker}")}, path
    )
    return path


def test_reading_a_crafted_checkpoint_refuses_it_and_runs_nothing(tmp_path):
    marker = tmp_path / "pwned"
    path = crafted_checkpoint(tmp_path, marker)
    with pytest.raises(
        UnsafeCheckpointError, match=r"ckpt_path=.*crafted.ckpt: refused to load.*posix.system"
    ):
        read_checkpoint(path)
    assert not marker.exists()


def test_ckpt_path_with_a_crafted_checkpoint_fails_before_anything_runs(workdir):
    marker = workdir / "pwned"
    path = crafted_checkpoint(workdir, marker)
    with pytest.raises(UnsafeCheckpointError, match="refused to load"):
        IntentlabCLI(args=["fit", *goal_configs("ids"), *TINY_GOAL, "--ckpt_path", str(path)])
    assert not marker.exists()
    assert not (workdir / "data").exists()  # nothing was generated


def test_init_trunk_from_a_crafted_checkpoint_is_refused(workdir):
    from lightning_modules.intention_policy import IntentionPolicy

    marker = workdir / "pwned"
    path = crafted_checkpoint(workdir, marker)
    policy = IntentionPolicy(objective="ids", num_samples=2)
    with pytest.raises(
        UnsafeCheckpointError, match=r"model.init_args.init_trunk_from=.*refused to load"
    ):
        policy.load_part(str(path))
    assert not marker.exists()


def test_a_sweep_does_not_run_code_from_a_crafted_last_ckpt(workdir):
    from intentlab.sweep_runner import SweepRunner

    marker = workdir / "pwned"
    path = crafted_checkpoint(workdir, marker)
    runner = SweepRunner.__new__(SweepRunner)  # only the checkpoint check is exercised
    runner.parent_id = "none"
    assert runner.resumable(path) is False
    assert not marker.exists()


@pytest.fixture
def goal_checkpoint(workdir):
    """A finished tiny goal run and its last checkpoint."""
    run_here(["fit", *goal_configs("ids"), *TINY_GOAL], workdir)
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    (run,) = client.search_runs([client.get_experiment_by_name("isnn-goal").experiment_id])
    assert run.info.status == "FINISHED"
    return workdir / "checkpoints" / "isnn-goal" / "goal-ids" / "last.ckpt", client, run


@pytest.mark.slow
def test_a_checkpoint_of_another_family_is_refused_before_its_run_is_touched(
    goal_checkpoint, workdir
):
    ckpt, client, run = goal_checkpoint
    maairl = REPO / "configs" / "maairl"
    with pytest.raises(
        ValueError,
        match=r"written by model class lightning_modules.intention_policy.IntentionPolicy, "
        r"but the config's model is lightning_modules.latent_ma_airl.LatentMultiAgentAIRL",
    ):
        IntentlabCLI(
            args=[
                "fit",
                "--config",
                str(maairl / "base.yaml"),
                "--config",
                str(maairl / "w_latent.yaml"),
                "--ckpt_path",
                str(ckpt),
            ]
        )
    after = client.get_run(run.info.run_id)
    assert after.info.status == "FINISHED" and after.info.end_time == run.info.end_time
    assert after.data.metrics == run.data.metrics


@pytest.mark.slow
def test_a_checkpoint_whose_run_is_not_in_the_store_resumes_into_a_new_run(
    goal_checkpoint, workdir, monkeypatch
):
    ckpt, _, old_run = goal_checkpoint
    other_store = f"sqlite:///{workdir}/elsewhere/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", other_store)
    proc = run_here(
        [
            "fit",
            *goal_configs("ids"),
            *TINY_GOAL,
            "--trainer.max_epochs",
            "2",
            "--ckpt_path",
            str(ckpt),
        ],
        workdir,
    )
    assert f"belongs to MLflow run {old_run.info.run_id}, which is not in the store" in proc.stderr
    client = MlflowClient(other_store)
    (run,) = client.search_runs([client.get_experiment_by_name("isnn-goal").experiment_id])
    assert run.info.run_id != old_run.info.run_id and run.info.status == "FINISHED"
    assert run.data.tags["resumed_from_run_id"] == old_run.info.run_id
    # the training state was resumed: only epoch 1 was trained here
    assert len(client.get_metric_history(run.info.run_id, "train/loss_epoch")) == 1


@pytest.mark.slow
def test_a_fit_on_into_another_experiment_is_a_new_run_and_leaves_the_first(
    goal_checkpoint, workdir
):
    ckpt, client, old_run = goal_checkpoint
    more = ["--trainer.max_epochs", "2", "--trainer.logger.init_args.experiment_name", "more"]
    proc = run_here(
        ["fit", *goal_configs("ids"), *TINY_GOAL, *more, "--ckpt_path", str(ckpt)], workdir
    )
    assert f"belongs to MLflow run {old_run.info.run_id} of experiment isnn-goal" in proc.stderr
    (run,) = client.search_runs([client.get_experiment_by_name("more").experiment_id])
    assert run.info.run_id != old_run.info.run_id and run.info.status == "FINISHED"
    assert run.data.tags["resumed_from_run_id"] == old_run.info.run_id
    assert len(client.get_metric_history(run.info.run_id, "train/loss_epoch")) == 1  # epoch 1
    left = client.get_run(old_run.info.run_id)
    assert left.info.end_time == old_run.info.end_time and left.data.metrics == old_run.data.metrics
    assert (workdir / "checkpoints" / "more" / "goal-ids" / "last.ckpt").is_file()


@pytest.mark.parametrize("variant", ["ids_pretrained", "snn_pretrained"])
def test_a_pretrained_variant_without_its_checkpoint_stops_before_any_data(workdir, variant):
    reach = REPO / "configs" / "isnn" / "reach"
    args = ["fit", "--config", str(reach / "base.yaml"), "--config", str(reach / f"{variant}.yaml")]
    with pytest.raises(FileNotFoundError, match=r"model.init_args.init_trunk_from=required-set"):
        IntentlabCLI(args=[*args, "--data.init_args.cache_dir", str(workdir / "data")])
    assert not (workdir / "data").exists()  # nothing was generated
