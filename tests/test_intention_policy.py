"""The I-SNN LightningModule: objectives, the trunk-once head, CVAE gradients, checkpoint round trip."""

import lightning.pytorch as pl
import pytest
import torch

from lightning_modules.intention_policy import IntentionPolicy

TINY_NET = dict(
    trunk_channels=(4,),
    trunk_kernel_sizes=(3,),
    trunk_strides=(2,),
    attention_hidden=(8,),
    control_hidden=(8,),
    buffer_size=16,
)


def batch(b=6, t=1, size=12, k=3):
    torch.manual_seed(0)
    targets = torch.rand(b, k, 2)
    return {
        "image": torch.rand(b, t, 3, size, size),
        "action": targets[:, :1].expand(b, t, 2).clone(),
        "targets": targets,
    }


def module(**kw):
    m = IntentionPolicy(**{**TINY_NET, **kw})
    m.log_dict = lambda *a, **k: None
    m.log = lambda *a, **k: None
    return m


def save_checkpoint(m, path):
    """A Lightning checkpoint of ``m`` as fit would write it, without training."""
    trainer = pl.Trainer(
        logger=False, enable_checkpointing=False, enable_progress_bar=False, max_epochs=0
    )
    trainer.strategy.connect(m)
    trainer.save_checkpoint(path)
    return path


def test_trunk_runs_once_per_batch_whatever_n(monkeypatch):
    m = module(objective="ids", num_samples=7)
    calls = []
    original = m.net.trunk.forward
    monkeypatch.setattr(m.net.trunk, "forward", lambda x: calls.append(x.shape) or original(x))
    m.training_step(batch(b=6, t=2), 0)
    assert calls == [torch.Size([12, 3, 12, 12])]  # B * T frames, a single call


def test_ids_training_pushes_the_best_z_of_each_window_into_the_buffer():
    m = module(objective="ids", num_samples=5, intention_prior="multinomial")
    torch.manual_seed(3)
    m.training_step(batch(b=6), 0)
    assert len(m.buffer) == 6
    assert set(m.buffer.values[:6].unique().tolist()) <= {0.0, 1.0, 2.0, 3.0, 4.0}


@pytest.mark.parametrize("objective", ["ids", "snn", "mc", "deterministic", "cvae"])
def test_every_objective_trains_and_gives_gradients(objective):
    extra = {"test_sampling": "prior"} if objective == "cvae" else {}
    m = module(objective=objective, **extra)
    loss = m.training_step(batch(), 0)
    loss.backward()
    assert torch.isfinite(loss)
    assert m.net.trunk.layers[0].weight.grad.abs().sum() > 0
    if objective == "cvae":
        assert m.recognition.net[0].weight.grad.abs().sum() > 0
        assert m.conditional_prior.net[0].weight.grad.abs().sum() > 0
    preds = m.predict_actions(batch(), 4)
    assert preds.shape == (6, 4, 1, 2)
    if objective == "deterministic":
        torch.testing.assert_close(preds[:, 0], preds[:, 3])


def test_cvae_kl_weight_is_annealed_linearly():
    m = module(objective="cvae", test_sampling="prior", kl_weight=0.5, kl_anneal_steps=100)
    logged = {}
    m.log_dict = lambda d, **k: logged.update(d)
    m.training_step(batch(), 0)  # global_step 0 without a trainer
    assert logged["train/kl_weight"] == 0.0


def test_cvae_requires_prior_test_sampling():
    with pytest.raises(ValueError, match="test_sampling"):
        IntentionPolicy(objective="cvae", test_sampling="optimistic")


def test_optimistic_buffer_survives_a_checkpoint_round_trip(tmp_path):
    m = module(objective="ids", intention_prior="normal")
    m.buffer.push(torch.randn(10, 5))
    path = save_checkpoint(m, tmp_path / "m.ckpt")
    reloaded = IntentionPolicy.load_from_checkpoint(path)
    torch.testing.assert_close(reloaded.buffer.values, m.buffer.values)
    assert len(reloaded.buffer) == 10
    m.eval(), reloaded.eval()
    torch.manual_seed(7)
    a = m.predict_actions(batch(), 6)
    torch.manual_seed(7)
    b = reloaded.predict_actions(batch(), 6)
    torch.testing.assert_close(a, b)  # same buffer, same draws: the same predictions
    keypoints = reloaded.net.encode(batch()["image"])
    drawn = reloaded.sample_test_intentions(keypoints, None, 50).reshape(-1, 5)
    stored = m.buffer.values[:10]
    # every test z comes from the buffer
    assert all((row == stored).all(dim=1).any() for row in drawn)


class _Windows(torch.utils.data.Dataset):
    def __len__(self):
        return 8

    def __getitem__(self, i):
        return {k: v[i % 6] for k, v in batch().items()}


def test_cosine_schedule_ends_at_the_final_fraction_and_constant_stays():
    """Lightning steps the scheduler every batch: after the last of 4 x 2 steps the rate is
    lr_final_fraction * lr; half-way it is the cosine's midpoint."""
    rates = {}
    for schedule in ("constant", "cosine"):
        m = IntentionPolicy(
            objective="deterministic",
            lr=0.01,
            lr_schedule=schedule,
            lr_final_fraction=0.2,
            **TINY_NET,
        )
        seen = []
        m.on_train_batch_start = lambda *a, m=m, seen=seen: seen.append(
            m.optimizers().param_groups[0]["lr"]
        )
        trainer = pl.Trainer(
            logger=False,
            enable_checkpointing=False,
            enable_progress_bar=False,
            max_epochs=4,
            limit_val_batches=0,
            enable_model_summary=False,
        )
        trainer.fit(m, torch.utils.data.DataLoader(_Windows(), batch_size=4))
        rates[schedule] = seen + [m.optimizers().param_groups[0]["lr"]]
    assert rates["constant"] == [0.01] * 9
    cosine = rates["cosine"]
    assert cosine[0] == pytest.approx(0.01) and cosine[-1] == pytest.approx(0.002)
    assert cosine[4] == pytest.approx(0.002 + 0.008 * 0.5)  # step 4 of 8: cos(pi / 2) = 0
    assert all(b < a for a, b in zip(cosine, cosine[1:]))


def test_lr_final_fraction_is_checked():
    with pytest.raises(ValueError, match="lr_final_fraction"):
        IntentionPolicy(lr_schedule="cosine", lr_final_fraction=1.5)


@pytest.mark.parametrize("objective", ["ids", "cvae"])
def test_allocation_codes_are_the_same_for_every_input_and_their_counts_are_logged(objective):
    extra = {"test_sampling": "prior"} if objective == "cvae" else {}
    m = module(objective=objective, allocation_codes=5, **extra)
    logged = {}
    m.log_dict = lambda values, **k: logged.update(values)
    m.training_step(batch(), 0)  # fills the buffer (ids: optimistic codes)
    b = batch()
    keypoints = m.net.encode(b["image"])
    z = m.allocation_intentions(keypoints, None, 5)
    assert z.shape == (6, 5, m.hparams.intention_dim)
    torch.testing.assert_close(z, m.allocation_intentions(keypoints, None, 5))  # fixed codes
    if objective == "ids":  # buffer entries, the same for every image
        torch.testing.assert_close(z[0], z[5])
        assert all((row == m.buffer.values[:6]).all(-1).any() for row in z[0])
    else:  # the same noise through each image's p(z | x)
        p = m.conditional_prior(m.conditioning(keypoints, None))
        noise = (z - p.loc.unsqueeze(1)) / p.scale.unsqueeze(1)
        torch.testing.assert_close(noise[0], noise[5])
    with torch.no_grad():
        m.update_allocation(b, "val", keypoints)
        m.update_allocation(b, "val", keypoints)
    assert m._allocation["val"].counts.sum() == 2 * 6 * 5  # every (image, code) counted once
    logged.clear()  # the training step's values
    m.on_validation_epoch_end()
    assert set(logged) == {
        "val/codes_reaching_none",
        "val/objects_without_code",
        "val/code_purity",
        "val/codes_per_object_min",
        "val/codes_per_object_max",
    }
    assert "val" not in m._allocation  # reset for the next epoch


def test_best_loss_prior_scores_every_method_with_prior_z():
    m = module(objective="ids", test_sampling="optimistic")
    m.training_step(batch(), 0)  # fills the optimistic buffer
    logged, samplings = {}, []
    m.log = lambda name, value, **k: logged.update({name: value})
    original = m.predict_actions
    m.predict_actions = lambda b, count, sampling=None, **kw: (
        samplings.append(sampling) or original(b, count, sampling, **kw)
    )
    m._evaluate(batch(), "val")
    assert samplings == [None, "prior"]  # its own (optimistic) z, then the prior's
    assert {"val/best_loss", "val/best_loss_prior"} <= set(logged)
    snn = module(objective="snn", test_sampling="prior")
    snn.log = lambda name, value, **k: logged.update({name: value})
    snn.predict_actions = lambda b, count, sampling=None, **kw: (
        samplings.append(sampling) or (torch.zeros(b["image"].shape[0], count, 1, 2))
    )
    samplings.clear()
    snn._evaluate(batch(), "val")
    assert samplings == [None]  # prior z already: one pass, the same number twice
    assert float(logged["val/best_loss"]) == float(logged["val/best_loss_prior"])


def test_loss_units_data_weights_each_axis_by_the_data_scale_and_survives_a_checkpoint(tmp_path):
    """L in the data's units: |err_i| * std_i summed (hand-computed), kept through a checkpoint;
    data without a standardizer is refused, naming the field."""
    from types import SimpleNamespace

    from datamodules.reach import Standardizer

    m = module(objective="snn", action_dim=3, loss_units="data")
    std = torch.tensor([0.01, 0.02, 0.5])
    dm = SimpleNamespace(action_standardizer=Standardizer(torch.zeros(3), std))
    m.set_loss_units(dm)
    predictions = torch.tensor([[[[1.0, -2.0, 0.5]]]])  # [B=1, N=1, T=1, D=3]
    actions = torch.zeros(1, 1, 3)
    expected = 1.0 * 0.01 + 2.0 * 0.02 + 0.5 * 0.5
    torch.testing.assert_close(m.window_losses(predictions, actions), torch.tensor([[expected]]))
    assert module(objective="snn", action_dim=3).window_losses(predictions, actions).item() == 3.5
    save_checkpoint(m, tmp_path / "m.ckpt")
    reloaded = IntentionPolicy.load_from_checkpoint(tmp_path / "m.ckpt")
    torch.testing.assert_close(reloaded.loss_axis_weight, std)
    with pytest.raises(ValueError, match="loss_units"):
        m.set_loss_units(SimpleNamespace())


def test_checkpoints_without_loss_axis_weight_load_with_unit_weights(tmp_path):
    m = module(objective="ids")
    save_checkpoint(m, tmp_path / "m.ckpt")
    ckpt = torch.load(tmp_path / "m.ckpt", weights_only=False)
    del ckpt["state_dict"]["loss_axis_weight"]
    torch.save(ckpt, tmp_path / "old.ckpt")
    reloaded = IntentionPolicy.load_from_checkpoint(tmp_path / "old.ckpt")
    torch.testing.assert_close(reloaded.loss_axis_weight, torch.ones(2))
