"""The fit's checkpoint callback (intentlab/model_checkpoint.py): with ``save_last=True``,
``last.ckpt`` is the state at every validation and at the end of training, also when the
monitor did not improve (Lightning 2.6's own callback then leaves it a copy of the best)."""

import errno

import pytest
from lightning.pytorch.callbacks import ModelCheckpoint as LightningModelCheckpoint
from tiny_fit import Spy, Tiny, quiet_fit, step_of

from intentlab.best_checkpoint import best_checkpoint, link_best
from intentlab.model_checkpoint import ModelCheckpoint
from intentlab.periodic_checkpoint import PeriodicCheckpoint


class Worsening(Tiny):
    """A validation loss that grows with the step: the first validation stays the best."""

    def validation_step(self, batch, batch_idx):
        self.log("val_loss", float(self.global_step))


def fit(folder, callbacks, max_steps, ckpt_path=None, validate=True):
    return quiet_fit(
        Worsening(),
        folder,
        callbacks,
        ckpt_path,
        max_steps=max_steps,
        val_check_interval=5,
        limit_val_batches=1.0 if validate else 0,
        num_sanity_val_steps=1,
    )


@pytest.mark.parametrize("cls, last_at", [(LightningModelCheckpoint, 5), (ModelCheckpoint, 10)])
def test_last_is_the_latest_validation_also_without_a_new_best(tmp_path, cls, last_at):
    callback = cls(dirpath=tmp_path, monitor="val_loss", save_last=True)
    with pytest.raises(RuntimeError, match="machine stopped"):  # after step 10's validation
        fit(tmp_path, [callback, Spy([0.0], crash_at=11)], max_steps=20)
    assert step_of(tmp_path / "epoch=0-step=5.ckpt") == 5  # the best, by val_loss
    assert step_of(tmp_path / "last.ckpt") == last_at  # Lightning's alone: a copy of the best
    names = {"epoch=0-step=5.ckpt", "last.ckpt"} | (
        {"best.ckpt"} if cls is ModelCheckpoint else set()
    )
    assert {p.name for p in tmp_path.glob("*.ckpt")} == names


@pytest.mark.parametrize("cls, last_at", [(LightningModelCheckpoint, 5), (ModelCheckpoint, 12)])
def test_last_is_the_end_of_training(tmp_path, cls, last_at):
    fit(tmp_path, [cls(dirpath=tmp_path, monitor="val_loss", save_last=True)], max_steps=12)
    assert step_of(tmp_path / "last.ckpt") == last_at  # validations at 5 and 10; the end at 12


@pytest.mark.parametrize("cls, last_at", [(LightningModelCheckpoint, None), (ModelCheckpoint, 16)])
def test_without_validation_last_is_each_epochs_end(tmp_path, cls, last_at):
    callback = cls(dirpath=tmp_path, monitor="val_loss", save_last=True)  # never logged
    with pytest.raises(RuntimeError, match="machine stopped"):
        fit(tmp_path, [callback, Spy([0.0], crash_at=17)], max_steps=40, validate=False)
    last = tmp_path / "last.ckpt"  # an epoch is 16 batches
    assert (step_of(last) if last.exists() else None) == last_at


def test_state_from_lightnings_own_callback_is_restored(tmp_path):
    first = LightningModelCheckpoint(dirpath=tmp_path, monitor="val_loss", save_last=True)
    fit(tmp_path, [first], max_steps=6)
    callback = ModelCheckpoint(dirpath=tmp_path, monitor="val_loss", save_last=True)
    fit(tmp_path, [callback], max_steps=10, ckpt_path=tmp_path / "last.ckpt")
    # the best (step 5, val_loss 5) came through the resume: step 10's 10 did not replace it
    assert callback.best_model_score == 5.0
    assert callback.best_model_path.endswith("epoch=0-step=5.ckpt")
    assert step_of(tmp_path / "last.ckpt") == 10


def test_the_resume_point_stays_until_the_last_last_ckpt_is_written(tmp_path):
    spy = Spy([0.0])
    callback = ModelCheckpoint(dirpath=tmp_path, monitor="val_loss", save_last=True)
    # resume.ckpt after every optimizer step but 5 and 10, which a validation follows
    fit(tmp_path, [PeriodicCheckpoint(every_s=0), callback, spy], max_steps=12)
    assert spy.saved_at[-3:] == [11, 12, 12]  # resume.ckpt at 11, 12; the end's last.ckpt
    assert spy.resume_point_there[-1]  # a stop while last.ckpt is written resumes at step 12
    assert not (tmp_path / "resume.ckpt").exists()  # gone once the fit ended
    assert step_of(tmp_path / "last.ckpt") == 12


def test_save_last_link_is_warned_about(tmp_path):
    with pytest.warns(UserWarning, match="checkpoint.save_last = 'link'"):
        ModelCheckpoint(dirpath=tmp_path, monitor="val_loss", save_last="link")


class Improving(Tiny):
    """A validation loss that falls to step 10, then rises: step 10's validation is the best."""

    def validation_step(self, batch, batch_idx):
        self.log("val_loss", float(abs(self.global_step - 10)))


def test_best_ckpt_follows_the_best_top_k_file(tmp_path):
    callback = ModelCheckpoint(dirpath=tmp_path, monitor="val_loss", save_last=True)
    spy = Spy([0.0], crash_at=8)
    with pytest.raises(RuntimeError, match="machine stopped"):
        quiet_fit(Improving(), tmp_path, [callback, spy], max_steps=20, val_check_interval=5)
    assert (tmp_path / "best.ckpt").samefile(tmp_path / "epoch=0-step=5.ckpt")
    callback = ModelCheckpoint(dirpath=tmp_path, monitor="val_loss", save_last=True)
    quiet_fit(
        Improving(),
        tmp_path,
        [callback],
        ckpt_path=tmp_path / "last.ckpt",
        max_steps=15,
        val_check_interval=5,
    )  # resumed at 5: 10 is better, 15 worse
    assert callback.best_model_path.endswith("epoch=0-step=10.ckpt")
    assert (tmp_path / "best.ckpt").samefile(callback.best_model_path)
    assert step_of(tmp_path / "best.ckpt") == 10 and step_of(tmp_path / "last.ckpt") == 15
    assert not (tmp_path / "epoch=0-step=5.ckpt").exists()  # the old best went, its link moved
    assert not list(tmp_path.glob(".*partial"))


def test_best_checkpoint_of_a_folder_without_best_ckpt(tmp_path):
    for name in ["last.ckpt", "last-v1.ckpt", "resume.ckpt", "epoch=3-step=40.ckpt"]:
        (tmp_path / name).write_bytes(name.encode())
    best = best_checkpoint(tmp_path)  # the one top-k file
    assert best == tmp_path / "best.ckpt" and best.read_bytes() == b"epoch=3-step=40.ckpt"
    assert best_checkpoint(tmp_path) == best  # kept from now on
    (tmp_path / "epoch=4-step=50.ckpt").write_bytes(b"x")
    best.unlink()
    with pytest.raises(FileNotFoundError, match=r"2 top-k checkpoints \(epoch=3-step=40.ckpt, ep"):
        best_checkpoint(tmp_path)


def test_best_ckpt_stays_on_the_best_of_several_top_k_files(tmp_path):
    callback = ModelCheckpoint(dirpath=tmp_path, monitor="val_loss", save_top_k=2)
    quiet_fit(Worsening(), tmp_path, [callback], max_steps=15, val_check_interval=5)
    assert {p.name for p in tmp_path.glob("epoch=*.ckpt")} == {
        "epoch=0-step=5.ckpt",
        "epoch=0-step=10.ckpt",  # 15 was no top-2 file
    }
    assert (tmp_path / "best.ckpt").samefile(tmp_path / "epoch=0-step=5.ckpt")


def test_best_ckpt_is_a_copy_where_hard_links_fail(tmp_path, monkeypatch):
    def no_links(*args):
        raise OSError(errno.EXDEV, "no hard links here")

    monkeypatch.setattr("intentlab.best_checkpoint.os.link", no_links)
    callback = ModelCheckpoint(dirpath=tmp_path, monitor="val_loss")
    quiet_fit(Improving(), tmp_path, [callback], max_steps=15, val_check_interval=5)
    best = tmp_path / "best.ckpt"
    assert not best.samefile(tmp_path / "epoch=0-step=10.ckpt")
    assert best.read_bytes() == (tmp_path / "epoch=0-step=10.ckpt").read_bytes()
    copied = best.stat().st_ino
    assert link_best(tmp_path / "epoch=0-step=10.ckpt") == best
    assert best.stat().st_ino == copied  # an up-to-date copy is not written again

    def other_error(*args):
        raise OSError(errno.EACCES, "permission denied")

    monkeypatch.setattr("intentlab.best_checkpoint.os.link", other_error)
    best.unlink()
    with pytest.raises(PermissionError):  # not taken for a file system without links
        best_checkpoint(tmp_path)
