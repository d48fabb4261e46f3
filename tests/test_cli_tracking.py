"""End-to-end runs through the real ``intentlab`` CLI, read back from MLflow."""

import signal

import pytest
import yaml
from conftest import TINY_GOAL, goal_configs, run_cli, run_here
from mlflow import MlflowClient

from lightning_modules.checkpoint_file import read_checkpoint

pytestmark = pytest.mark.slow  # end-to-end runs through the real CLI


def client(workdir):
    return MlflowClient(f"sqlite:///{workdir}/mlruns/mlflow.db")


def only_run(workdir, experiment="isnn-goal"):
    c = client(workdir)
    exp = c.get_experiment_by_name(experiment)
    runs = c.search_runs([exp.experiment_id])
    assert len(runs) == 1, [r.info.run_name for r in runs]
    return c, runs[0]


def test_fit_writes_an_mlflow_run_with_params_metrics_config_and_figure(workdir):
    run_here(
        [
            "fit",
            *goal_configs("ids"),
            *TINY_GOAL,
            "--model.init_args.alpha",
            "0.4",
            "--trainer.logger.init_args.log_model",
            "true",
        ],
        workdir,
    )
    c, run = only_run(workdir)
    assert run.info.status == "FINISHED" and run.info.run_name == "goal-ids"
    params = run.data.params
    assert params["model.objective"] == "ids" and params["model.alpha"] == "0.4"
    assert params["model.num_samples"] == "5" and params["data.num_targets"] == "5"
    # ${...} was resolved
    assert params["model.hit_radius"] == params["data.target_radius"] == "0.07"
    for key in (
        "train/loss_epoch",
        "val/min_dist",
        "val/coverage",
        "test/min_dist",
        "test/coverage",
    ):
        assert key in run.data.metrics, key
    assert 0.0 <= run.data.metrics["test/coverage"] <= 1.0
    assert run.data.tags["data_fingerprint"] and run.data.tags["git_commit"]
    artifacts = {a.path for a in c.list_artifacts(run.info.run_id)}
    assert "config.yaml" in artifacts
    config = yaml.safe_load(
        open(c.download_artifacts(run.info.run_id, "config.yaml", str(workdir)))
    )
    assert (
        config["model"]["init_args"]["objective"] == "ids"
        and config["model"]["init_args"]["alpha"] == 0.4
    )
    assert config["model"]["init_args"]["hit_radius"] == 0.07
    assert {a.path for a in c.list_artifacts(run.info.run_id, "figures")} == {
        "figures/predict_the_goal.png"
    }
    assert (workdir / "checkpoints" / "isnn-goal" / "goal-ids" / "last.ckpt").is_file()
    logged = [
        a.path
        for a in c.list_artifacts(run.info.run_id)
        if a.is_dir and a.path.startswith("epoch=")
    ]
    assert logged, "log_model=true should log the best checkpoint"
    assert any(f.path.endswith(".ckpt") for f in c.list_artifacts(run.info.run_id, logged[0]))


def test_print_config_shows_the_resolved_config(workdir):
    out = run_here(
        ["fit", *goal_configs("snn"), *TINY_GOAL, "--data.num_targets", "3", "--print_config"],
        workdir,
    ).stdout
    config = yaml.safe_load(out)
    assert config["model"]["init_args"]["objective"] == "snn"
    # the short form of --data.init_args.num_targets
    assert config["data"]["init_args"]["num_targets"] == 3
    assert config["model"]["init_args"]["hit_radius"] == 0.07


def test_killed_fit_resumes_the_same_mlflow_run_with_one_value_per_step(workdir):
    # 4 steps an epoch, every step logged; SIGKILLed before step 6 (a hard crash), after steps 4
    # and 5 were logged and epoch 0's checkpoint was written: the resume replays steps 4 and 5
    killer = [
        "--trainer.callbacks+=crash_callback.KillAtStep",
        "--trainer.callbacks.kill_at_step=6",
    ]
    env = {"PYTHONPATH": str(__import__("pathlib").Path(__file__).parent)}
    args = [
        "fit",
        *goal_configs("ids"),
        *TINY_GOAL,
        "--trainer.max_epochs",
        "3",
        "--trainer.log_every_n_steps",
        "1",
    ]
    first = run_cli([*args, *killer], workdir, check=False, env=env)
    assert first.returncode == -signal.SIGKILL, first.stderr[-2000:]
    c, run = only_run(workdir)
    assert run.info.status == "RUNNING"  # killed: nobody could close it
    # resuming on other data (another generation seed: another fingerprint) is refused
    other = run_here(
        [*args, "--ckpt_path", "last", "--data.init_args.seed", "7"], workdir, check=False
    )
    assert other.returncode != 0 and "was trained on data" in other.stderr, other.stderr[-2000:]
    # the training time so far is in the checkpoint and on the run
    last = next(workdir.glob("checkpoints/**/last.ckpt"))
    before = read_checkpoint(last)["callbacks"]["TrainingClock"]["seconds"]
    assert 0 < before == pytest.approx(float(run.data.tags["train_time_s"]), abs=0.1)
    run_here([*args, "--ckpt_path", "last"], workdir)
    c, resumed = only_run(workdir)  # still exactly one run
    assert float(resumed.data.tags["train_time_s"]) > before  # the attempts' times add up
    assert resumed.info.run_id == run.info.run_id and resumed.info.status == "FINISHED"
    # no gap: epoch 0 was logged before the kill, epochs 1 and 2 after the resume
    for key in ("train/loss_epoch", "val/min_dist"):
        steps = [m.step for m in c.get_metric_history(run.info.run_id, key)]
        assert len(steps) == 3 and steps == sorted(set(steps)), (key, steps)
    # one value per step: the replayed steps 4 and 5 are not logged twice, and none is missing
    steps = sorted(m.step for m in c.get_metric_history(run.info.run_id, "train/loss_step"))
    assert steps == list(range(12)), steps
    assert "test/min_dist" in resumed.data.metrics


def test_a_fit_killed_between_validations_resumes_from_its_resume_point(workdir):
    # 4 steps an epoch, validated at each epoch's end (last.ckpt); a resume point after every
    # step but those before a validation (resume.ckpt): SIGKILLed before step 8, it resumes after
    # step 7, not step 4
    args = ["fit", *goal_configs("ids"), *TINY_GOAL, "--trainer.max_epochs", "3"]
    args += ["--trainer.log_every_n_steps", "1"]
    periodic = [
        "--trainer.callbacks+=intentlab.periodic_checkpoint.PeriodicCheckpoint",
        "--trainer.callbacks.every_s=0",
    ]
    killer = [
        "--trainer.callbacks+=crash_callback.KillAtStep",
        "--trainer.callbacks.kill_at_step=7",
    ]
    env = {"PYTHONPATH": str(__import__("pathlib").Path(__file__).parent)}
    first = run_cli([*args, *periodic, *killer], workdir, check=False, env=env)
    assert first.returncode == -signal.SIGKILL, first.stderr[-2000:]
    folder = next(workdir.glob("checkpoints/**/last.ckpt")).parent
    assert read_checkpoint(folder / "last.ckpt")["global_step"] == 4
    assert read_checkpoint(folder / "resume.ckpt")["global_step"] == 7
    run_here([*args, *periodic, "--ckpt_path", "last"], workdir)
    c, run = only_run(workdir)  # the same run, finished
    assert run.info.status == "FINISHED" and "train_time_s" in run.data.tags
    # steps 0-6 logged before the kill, 7-11 after: nothing replayed, nothing missing
    steps = sorted(m.step for m in c.get_metric_history(run.info.run_id, "train/loss_step"))
    assert steps == list(range(12)), steps
    assert not (folder / "resume.ckpt").exists()  # finished: last.ckpt is the end
    assert read_checkpoint(folder / "last.ckpt")["global_step"] == 12


@pytest.mark.parametrize("ckpt", ["file", "last"])
def test_a_test_with_other_model_options_uses_them_and_a_run_of_its_own(workdir, ckpt):
    """Lightning puts a checkpoint's hyper-parameters over the command line; for ``test`` an
    explicit model option wins, and its metrics go to a new run, not into the trained one."""
    args = ["fit", *goal_configs("ids"), *TINY_GOAL, "--trainer.max_epochs", "1"]
    run_here(args, workdir)
    c, trained = only_run(workdir)
    before = dict(trained.data.metrics)
    path = workdir / "checkpoints" / "isnn-goal" / "goal-ids" / "last.ckpt"
    out = run_here(
        [
            "test",
            *goal_configs("ids"),
            *TINY_GOAL,
            "--ckpt_path",
            str(path) if ckpt == "file" else "last",  # "last": the run's folder's newest
            "--model.init_args.test_sampling",
            "prior",
        ],
        workdir,
    )
    assert "model.init_args.test_sampling" in out.stderr, out.stderr[-2000:]
    exp = c.get_experiment_by_name("isnn-goal")
    runs = {r.info.run_id: r for r in c.search_runs([exp.experiment_id])}
    assert len(runs) == 2
    trained_after = runs.pop(trained.info.run_id)
    (tested,) = runs.values()
    assert tested.data.tags["tested_from_run_id"] == trained.info.run_id
    assert tested.data.params["model.test_sampling"] == "prior"
    assert "test/coverage" in tested.data.metrics
    # the trained run's own test numbers are untouched
    for key, value in before.items():
        if key.startswith("test/"):
            assert trained_after.data.metrics[key] == value, key


@pytest.mark.parametrize("test_after_fit", [True, False])
def test_a_fit_run_is_finished_only_after_its_final_test(workdir, monkeypatch, test_after_fit):
    """While the fit's final test runs, the MLflow run must still be RUNNING: a reader (the sweep
    runner, the report) must not take it for finished without its test metrics."""
    import lightning.pytorch as pl

    from intentlab.cli import IntentlabCLI

    seen = []
    original = pl.Trainer.test

    def test_and_record(trainer, *args, **kwargs):
        logger = trainer.logger
        seen.append(client(workdir).get_run(logger.run_id).info.status)
        return original(trainer, *args, **kwargs)

    monkeypatch.setattr(pl.Trainer, "test", test_and_record)
    IntentlabCLI(
        args=[
            "fit",
            *goal_configs("ids"),
            *TINY_GOAL,
            "--test_after_fit",
            str(test_after_fit).lower(),
        ]
    )
    c, run = only_run(workdir)
    assert seen == (["RUNNING"] if test_after_fit else [])
    assert run.info.status == "FINISHED"
    assert ("test/coverage" in run.data.metrics) == test_after_fit
