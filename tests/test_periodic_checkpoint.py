"""A resume point every few minutes of training (intentlab/periodic_checkpoint.py): written to
``resume.ckpt`` at optimizer steps, never on a batch a validation follows, removed when the fit
ends; ``--ckpt_path last`` takes the newer of it and ``last.ckpt`` (intentlab/resume_point.py),
so a crash between two validations resumes from the newest save and loses no validation."""

import os

import pytest
from tiny_fit import Spy, Tiny, quiet_fit, step_of

from intentlab.model_checkpoint import ModelCheckpoint
from intentlab.periodic_checkpoint import PeriodicCheckpoint
from intentlab.resume_point import newest_resume_point


def fit(folder, periodic, spy, max_steps=20, accumulate=1, ckpt_path=None, validate=True, every=10):
    checkpoint = ModelCheckpoint(dirpath=folder, monitor="val_loss", save_last=True)
    return quiet_fit(
        Tiny(),
        folder,
        [checkpoint, periodic, spy],
        ckpt_path,
        max_steps=max_steps,
        val_check_interval=every,
        accumulate_grad_batches=accumulate,
        limit_val_batches=1.0 if validate else 0,
        num_sanity_val_steps=0,
    )


@pytest.fixture
def now(monkeypatch):
    now = [0.0]
    monkeypatch.setattr("intentlab.periodic_checkpoint.time.monotonic", lambda: now[0])
    return now


def test_saves_every_interval_and_a_crash_resumes_from_the_newest_then_the_file_goes(tmp_path, now):
    spy = Spy(now, crash_at=15)
    with pytest.raises(RuntimeError, match="machine stopped"):
        fit(tmp_path, PeriodicCheckpoint(every_s=3), spy)
    # resume.ckpt at steps 3, 6, 9, 12, 15; validation's own saves (best, last) at step 10
    assert spy.saved_at == [3, 6, 9, 10, 10, 12, 15] and spy.validated_at == [10]
    assert step_of(tmp_path / "last.ckpt") == 10  # the checkpoint callback's file, untouched
    newest = newest_resume_point(tmp_path)
    assert newest == tmp_path / "resume.ckpt" and step_of(newest) == 15
    resumed = Spy(now)
    trainer = fit(tmp_path, PeriodicCheckpoint(every_s=3), resumed, ckpt_path=newest)
    assert trainer.global_step == 20 and resumed.validated_at == []  # the next is at step 26
    assert resumed.saved_at == [18, 20]  # 3 s after the resume; the end's last.ckpt
    # finished: the resume point is gone and last.ckpt is the end of training
    names = sorted(p.name for p in tmp_path.glob("*.ckpt"))
    assert names == ["best.ckpt", "epoch=0-step=10.ckpt", "last.ckpt"]
    assert newest_resume_point(tmp_path) == tmp_path / "last.ckpt"
    assert step_of(tmp_path / "last.ckpt") == 20


def test_a_stop_inside_a_validation_resumes_before_it_and_runs_it(tmp_path, now):
    spy = Spy(now, crash_at=10, in_validation=True)
    with pytest.raises(RuntimeError):
        fit(tmp_path, PeriodicCheckpoint(every_s=0), spy)
    # every optimizer step but the one the validation follows (step 10)
    assert spy.saved_at == list(range(1, 10)) and spy.validated_at == []
    newest = newest_resume_point(tmp_path)
    assert newest.name == "resume.ckpt" and step_of(newest) == 9
    resumed = Spy(now)
    fit(tmp_path, PeriodicCheckpoint(every_s=1000), resumed, ckpt_path=newest)
    assert resumed.validated_at == [10]  # the interrupted validation runs, none is skipped
    reference = Spy(now)
    fit(tmp_path / "uninterrupted", PeriodicCheckpoint(every_s=1000), reference, max_steps=30)
    assert reference.validated_at == [10, 26]
    again = Spy(now)
    fit(tmp_path, PeriodicCheckpoint(every_s=1000), again, max_steps=30, ckpt_path="last")
    assert spy.validated_at + resumed.validated_at + again.validated_at == reference.validated_at


def test_with_a_time_as_val_check_interval_no_save_on_a_batch_a_validation_follows(tmp_path, now):
    spy = Spy(now, crash_at=5, in_validation=True)
    with pytest.raises(RuntimeError):  # validation every 5 s of (fake) time: after step 5
        fit(tmp_path, PeriodicCheckpoint(every_s=0), spy, every="00:00:00:05")
    assert spy.saved_at == [1, 2, 3, 4] and spy.validated_at == []
    assert step_of(newest_resume_point(tmp_path)) == 4


def test_a_validations_last_ckpt_supersedes_an_older_resume_point(tmp_path, now):
    spy = Spy(now, crash_at=11)
    with pytest.raises(RuntimeError):
        fit(tmp_path, PeriodicCheckpoint(every_s=3), spy)
    assert spy.saved_at == [3, 6, 9, 10, 10]  # the next resume point would be at step 12
    assert not (tmp_path / "resume.ckpt").exists()  # step 9's, removed after step 10's last
    assert newest_resume_point(tmp_path) == tmp_path / "last.ckpt"


def test_a_resume_named_by_a_relative_path_keeps_its_point_until_the_next_save(
    tmp_path, now, monkeypatch
):
    # the sweep runner and `intentlab fit --ckpt_path` name the file relative to the working
    # folder, while the checkpoint callback resolves its folder: the same file in two spellings
    monkeypatch.chdir(tmp_path)
    spy = Spy(now, crash_at=15)
    with pytest.raises(RuntimeError):
        fit("run", PeriodicCheckpoint(every_s=3), spy)
    assert step_of(tmp_path / "run" / "resume.ckpt") == 15
    again = Spy(now, crash_at=16)  # stopped again before the next resume point (step 18)
    with pytest.raises(RuntimeError):
        fit(
            "run",
            PeriodicCheckpoint(every_s=3),
            again,
            ckpt_path=os.path.join("run", "resume.ckpt"),
        )
    assert again.saved_at == []
    assert newest_resume_point(tmp_path / "run") == tmp_path / "run" / "resume.ckpt"
    assert step_of(tmp_path / "run" / "resume.ckpt") == 15  # not last.ckpt's step 10


def test_a_fresh_fit_removes_an_abandoned_runs_resume_point(tmp_path, now):
    (tmp_path / "resume.ckpt").write_bytes(b"an abandoned run's")
    spy = Spy(now, crash_at=2)
    with pytest.raises(RuntimeError):
        fit(tmp_path, PeriodicCheckpoint(every_s=1000), spy)
    assert newest_resume_point(tmp_path) is None  # killed before any save: nothing to resume


def test_only_at_optimizer_steps_when_gradients_accumulate(tmp_path, now):
    spy = Spy(now)
    fit(tmp_path, PeriodicCheckpoint(every_s=0), spy, 6, accumulate=2, validate=False)
    # once per optimizer step (every second batch), none after a micro-batch alone (validation
    # is off, so no batch is skipped for it); the last 6 is the checkpoint callback's own save
    assert spy.saved_at[:6] == [1, 2, 3, 4, 5, 6] and set(spy.saved_at) == {1, 2, 3, 4, 5, 6}
    assert not (tmp_path / "resume.ckpt").exists()


def test_no_save_when_not_due(tmp_path, now):
    spy = Spy(now, crash_at=8)
    with pytest.raises(RuntimeError):
        fit(tmp_path, PeriodicCheckpoint(every_s=1000), spy)
    assert spy.saved_at == [] and newest_resume_point(tmp_path) is None


def test_the_newest_of_last_and_resume_is_the_resume_point(tmp_path):
    assert newest_resume_point(tmp_path) is None
    (tmp_path / "last.ckpt").write_bytes(b"")
    assert newest_resume_point(tmp_path) == tmp_path / "last.ckpt"
    (tmp_path / "resume.ckpt").write_bytes(b"")
    os.utime(tmp_path / "resume.ckpt", ns=(1, 2_000_000_000))
    os.utime(tmp_path / "last.ckpt", ns=(1, 3_000_000_000))
    assert newest_resume_point(tmp_path) == tmp_path / "last.ckpt"
    os.utime(tmp_path / "resume.ckpt", ns=(1, 4_000_000_000))
    assert newest_resume_point(tmp_path) == tmp_path / "resume.ckpt"


def test_a_versioned_last_file_counts_and_a_tie_goes_to_last(tmp_path):
    for name, seconds in [("last.ckpt", 1), ("last-v1.ckpt", 3), ("resume.ckpt", 2)]:
        (tmp_path / name).write_bytes(b"")
        os.utime(tmp_path / name, ns=(1, seconds * 1_000_000_000))
    assert newest_resume_point(tmp_path) == tmp_path / "last-v1.ckpt"  # a fresh fit's last
    os.utime(tmp_path / "resume.ckpt", ns=(1, 3_000_000_000))
    assert newest_resume_point(tmp_path) == tmp_path / "last-v1.ckpt"


@pytest.mark.parametrize(
    "every_n_epochs, epoch, last_batch, batch_idx, expected",
    [
        (1, 0, False, 9, True),  # the 10th batch: val_check_interval
        (1, 0, False, 8, False),
        (1, 0, True, 15, True),  # an epoch's end
        (2, 0, True, 15, False),  # not an epoch it validates in
        (2, 0, False, 9, False),
        (2, 1, False, 9, True),
        (None, 3, False, 4, True),  # every 10 batches over epochs: total batch 49
    ],
)
def test_validation_follows_as_lightning_decides(
    every_n_epochs, epoch, last_batch, batch_idx, expected
):
    from types import SimpleNamespace

    from intentlab.periodic_checkpoint import validation_follows

    loop = SimpleNamespace(
        batch_progress=SimpleNamespace(is_last_batch=last_batch),
        total_batch_idx=epoch * 15 + batch_idx,  # 15 batches an epoch for the None row
    )
    trainer = SimpleNamespace(
        check_val_every_n_epoch=every_n_epochs,
        enable_validation=True,
        current_epoch=epoch,
        should_stop=False,
        val_check_batch=10,
        fit_loop=SimpleNamespace(epoch_loop=loop),
    )
    assert validation_follows(trainer, batch_idx) is expected
    trainer.enable_validation = False
    assert validation_follows(trainer, batch_idx) is False


@pytest.mark.parametrize("bad", [-1.0, float("nan")])
def test_a_negative_interval_is_refused(bad):
    with pytest.raises(ValueError, match="every_s"):
        PeriodicCheckpoint(every_s=bad)


def test_intentlab_fit_always_has_one_and_a_configs_own_replaces_it(workdir):
    from conftest import TINY_GOAL, goal_configs

    from intentlab.cli import IntentlabCLI

    def trainer(extra):
        return IntentlabCLI([*goal_configs("ids"), *TINY_GOAL, *extra], run=False).trainer

    def periodic(trainer):
        return [c.every_s for c in trainer.callbacks if isinstance(c, PeriodicCheckpoint)]

    default = trainer([])
    assert periodic(default) == [600.0]
    assert type(default.checkpoint_callback) is ModelCheckpoint  # last.ckpt each validation
    own = "--trainer.callbacks+=intentlab.periodic_checkpoint.PeriodicCheckpoint"
    assert periodic(trainer([own, "--trainer.callbacks.every_s=30"])) == [30.0]
