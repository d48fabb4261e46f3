"""``last.ckpt`` every few minutes of training (intentlab/periodic_checkpoint.py): written at
optimizer steps only, through the checkpoint callback's own file, so a crash between two
validations resumes from the newest save and the callback's best and last saves are unchanged."""

import pytest
import torch
from lightning.pytorch import LightningModule, Trainer
from lightning.pytorch.callbacks import Callback, ModelCheckpoint
from torch.utils.data import DataLoader

from intentlab.periodic_checkpoint import PeriodicLastCheckpoint
from lightning_modules.checkpoint_file import read_checkpoint


class Tiny(LightningModule):
    def __init__(self):
        super().__init__()
        self.layer = torch.nn.Linear(2, 1)

    def training_step(self, batch, batch_idx):
        return self.layer(batch).pow(2).mean()

    def validation_step(self, batch, batch_idx):
        self.log("val_loss", self.layer(batch).pow(2).mean())

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)

    def train_dataloader(self):
        return DataLoader(
            torch.randn(64, 2, generator=torch.Generator().manual_seed(0)), batch_size=4
        )

    def val_dataloader(self):
        return DataLoader(
            torch.randn(8, 2, generator=torch.Generator().manual_seed(1)), batch_size=4
        )


class Clock(Callback):
    """One second of fake time a batch; records the global step of every checkpoint saved; raises
    after batch ``crash_at`` (a machine that stops)."""

    def __init__(self, now, crash_at=None):
        self.now, self.crash_at, self.saved_at = now, crash_at, []

    def on_train_batch_start(self, *args):
        self.now[0] += 1.0

    def on_save_checkpoint(self, trainer, pl_module, checkpoint):
        self.saved_at.append(trainer.global_step)

    def on_train_batch_end(self, trainer, *args):
        if self.crash_at is not None and trainer.global_step == self.crash_at:
            raise RuntimeError("the machine stopped")


def fit(folder, periodic, clock, max_steps=20, accumulate=1, ckpt_path=None, validate=True):
    checkpoint = ModelCheckpoint(dirpath=folder, monitor="val_loss", save_last=True)
    trainer = Trainer(
        max_steps=max_steps,
        val_check_interval=10,
        accumulate_grad_batches=accumulate,
        limit_val_batches=1.0 if validate else 0,
        logger=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=folder,
        callbacks=[checkpoint, periodic, clock],
    )
    trainer.fit(Tiny(), ckpt_path=ckpt_path)
    return trainer, checkpoint


@pytest.fixture
def now(monkeypatch):
    now = [0.0]
    monkeypatch.setattr("intentlab.periodic_checkpoint.time.monotonic", lambda: now[0])
    return now


def test_saves_every_interval_and_any_save_restarts_it_then_a_crash_resumes_from_the_newest(
    tmp_path, now
):
    clock = Clock(now, crash_at=15)
    with pytest.raises(RuntimeError, match="machine stopped"):
        fit(tmp_path, PeriodicLastCheckpoint(every_s=3), clock)
    # steps 3, 6, 9; validation's saves at step 10 (best, then last) restart the interval: 13
    assert clock.saved_at == [3, 6, 9, 10, 10, 13]
    assert sorted(p.name for p in tmp_path.glob("*.ckpt")) == ["epoch=0-step=10.ckpt", "last.ckpt"]
    assert read_checkpoint(tmp_path / "last.ckpt")["global_step"] == 13
    resumed = Clock(now)
    trainer, checkpoint = fit(
        tmp_path, PeriodicLastCheckpoint(every_s=3), resumed, ckpt_path=tmp_path / "last.ckpt"
    )
    assert trainer.global_step == 20 and resumed.saved_at[0] == 16  # 3 s after the resume
    assert checkpoint.last_model_path == str(tmp_path / "last.ckpt")
    assert read_checkpoint(tmp_path / "last.ckpt")["global_step"] == 20
    assert not list(tmp_path.glob("last-v*.ckpt"))  # one last file, never a versioned copy


def test_a_save_due_before_the_first_validation_is_the_callbacks_last_file(tmp_path, now):
    clock = Clock(now, crash_at=4)
    with pytest.raises(RuntimeError):
        fit(tmp_path, PeriodicLastCheckpoint(every_s=2), clock)
    assert [p.name for p in tmp_path.glob("*.ckpt")] == ["last.ckpt"]
    assert read_checkpoint(tmp_path / "last.ckpt")["global_step"] == 4
    clock = Clock(now)
    fit(tmp_path, PeriodicLastCheckpoint(every_s=1000), clock, ckpt_path=tmp_path / "last.ckpt")
    assert sorted(p.name for p in tmp_path.glob("*.ckpt")) == [
        "epoch=0-step=10.ckpt",
        "last.ckpt",
    ]  # validation's last overwrote the periodic one instead of writing last-v1.ckpt


def test_only_at_optimizer_steps_when_gradients_accumulate(tmp_path, now):
    clock = Clock(now)
    fit(tmp_path, PeriodicLastCheckpoint(every_s=0), clock, 6, accumulate=2, validate=False)
    # once per optimizer step (every second batch), none after a micro-batch alone
    assert clock.saved_at[:6] == [1, 2, 3, 4, 5, 6] and set(clock.saved_at) == {1, 2, 3, 4, 5, 6}


def test_no_save_when_not_due(tmp_path, now):
    clock = Clock(now, crash_at=8)
    with pytest.raises(RuntimeError):
        fit(tmp_path, PeriodicLastCheckpoint(every_s=1000), clock)
    assert clock.saved_at == [] and not list(tmp_path.glob("*.ckpt"))


@pytest.mark.parametrize("bad", [-1.0, float("nan")])
def test_a_negative_interval_is_refused(bad):
    with pytest.raises(ValueError, match="every_s"):
        PeriodicLastCheckpoint(every_s=bad)


def test_intentlab_fit_always_has_one_and_a_configs_own_replaces_it(workdir):
    from conftest import TINY_GOAL, goal_configs

    from intentlab.cli import IntentlabCLI

    def periodic(extra):
        cli = IntentlabCLI([*goal_configs("ids"), *TINY_GOAL, *extra], run=False)
        found = [c for c in cli.trainer.callbacks if isinstance(c, PeriodicLastCheckpoint)]
        return [c.every_s for c in found]

    assert periodic([]) == [600.0]
    own = "--trainer.callbacks+=intentlab.periodic_checkpoint.PeriodicLastCheckpoint"
    assert periodic([own, "--trainer.callbacks.every_s=30"]) == [30.0]
