"""The fit's checkpoint callback (intentlab/model_checkpoint.py): with ``save_last=True``,
``last.ckpt`` is the state at every validation and at the end of training, also when the
monitor did not improve (Lightning 2.6's own callback then leaves it a copy of the best)."""

import pytest
from lightning.pytorch import Trainer
from lightning.pytorch.callbacks import ModelCheckpoint as LightningModelCheckpoint
from tiny_fit import Tiny

from intentlab.model_checkpoint import ModelCheckpoint
from lightning_modules.checkpoint_file import read_checkpoint


class Worsening(Tiny):
    """A validation loss that grows with the step: the first validation stays the best."""

    def validation_step(self, batch, batch_idx):
        self.log("val_loss", float(self.global_step))


def fit(folder, callback, max_steps, ckpt_path=None, validate=True):
    trainer = Trainer(
        max_steps=max_steps,
        val_check_interval=5,
        limit_val_batches=1.0 if validate else 0,
        num_sanity_val_steps=1,
        logger=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=folder,
        callbacks=[callback],
    )
    trainer.fit(Worsening(), ckpt_path=ckpt_path)
    return trainer


def step_of(path):
    return read_checkpoint(path)["global_step"]


@pytest.mark.parametrize("cls, last_at", [(LightningModelCheckpoint, 5), (ModelCheckpoint, 12)])
def test_last_is_the_latest_validation_and_the_end_of_training(tmp_path, cls, last_at):
    callback = cls(dirpath=tmp_path, monitor="val_loss", save_last=True)
    fit(tmp_path, callback, max_steps=12)  # validations at steps 5 and 10; the end at 12
    assert step_of(tmp_path / "epoch=0-step=5.ckpt") == 5  # the best, by val_loss
    assert step_of(tmp_path / "last.ckpt") == last_at  # Lightning's alone: a copy of the best


def test_last_after_a_validation_that_did_not_improve(tmp_path):
    fit(tmp_path, ModelCheckpoint(dirpath=tmp_path, monitor="val_loss", save_last=True), 10)
    assert step_of(tmp_path / "last.ckpt") == 10
    assert sorted(p.name for p in tmp_path.glob("*.ckpt")) == ["epoch=0-step=5.ckpt", "last.ckpt"]


def test_without_validation_last_is_each_epochs_end_and_the_end(tmp_path):
    fit(tmp_path, ModelCheckpoint(dirpath=tmp_path, save_last=True), 20, validate=False)
    assert step_of(tmp_path / "last.ckpt") == 20  # epoch 0 ends at 16, training at 20


def test_state_from_lightnings_own_callback_is_restored(tmp_path):
    fit(tmp_path, LightningModelCheckpoint(dirpath=tmp_path, monitor="val_loss", save_last=True), 6)
    callback = ModelCheckpoint(dirpath=tmp_path, monitor="val_loss", save_last=True)
    fit(tmp_path, callback, max_steps=10, ckpt_path=tmp_path / "last.ckpt")
    # the best (step 5, val_loss 5) came through the resume: step 10's 10 did not replace it
    assert callback.best_model_score == 5.0
    assert callback.best_model_path.endswith("epoch=0-step=5.ckpt")
    assert step_of(tmp_path / "last.ckpt") == 10


def test_save_last_off_writes_no_last(tmp_path):
    fit(tmp_path, ModelCheckpoint(dirpath=tmp_path, monitor="val_loss", save_last=False), 12)
    assert not (tmp_path / "last.ckpt").exists()
