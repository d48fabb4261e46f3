"""scripts/context_frames.py: each context frame's fg-ARI, and the swaps of the later frames'
start (narrower std, the dynamics' variance, the previous sample as the prediction)."""

import sys
from pathlib import Path

import pytest
import torch
from conftest import SMALL_SSM

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

from context_frames import frame_scores, swap_later_prior  # noqa: E402

from lightning_modules.components.variance import raw_for_std, softplus_std  # noqa: E402
from lightning_modules.object_centric_ssm import ObjectCentricSSM  # noqa: E402


def test_each_frame_is_scored_apart_and_the_second_also_discovered_afresh(monkeypatch):
    model, k = ObjectCentricSSM(**SMALL_SSM), SMALL_SSM["slots"]
    truth = torch.zeros(2, 4, 16, 16, dtype=torch.long)
    truth[:, :, 4:, :8], truth[:, :, 4:, 8:] = 1, 2
    right = torch.zeros(2, k, 16, 16)
    right[:, 1, :, :8], right[:, 2, :, 8:] = 1.0, 1.0  # an object a slot: ARI 1
    merged = torch.zeros(2, k, 16, 16)
    merged[:, 0] = 1.0  # everything in one slot: ARI 0
    masks = {"sample": torch.stack([right, merged], 1), "mean": torch.stack([right, right], 1)}
    monkeypatch.setattr(model, "context_masks", lambda images, actions: masks)
    monkeypatch.setattr(model, "masks_of_means", lambda lam: merged)
    logits = torch.where(right > 0, 0.0, -30.0)[:, :, None]  # the prediction decodes to `right`

    def decode(z):  # every latent decodes to `right`, so any draw BMR keeps scores ARI 1
        n = z.shape[0]
        return torch.rand(n, k, 3, 16, 16), logits.repeat(n // 2, 1, 1, 1, 1)

    monkeypatch.setattr(model, "decode", decode)
    d = SMALL_SSM["latent_dim"]
    monkeypatch.setattr(model, "discover", lambda *args: {"lam": torch.zeros(2, k, 2 * d)})
    state = model.dynamics.initial_state(2, k, "cpu", torch.float32)
    inferred = [({"z": torch.zeros(2, k, d)},), state]
    monkeypatch.setattr(model, "infer_context", lambda images, actions, step, count: inferred)
    batch = {"image": torch.rand(2, 4, 3, 16, 16), "action": torch.zeros(2, 4, 4), "mask": truth}
    scores = frame_scores(model, [batch, batch], samples=3)
    assert scores == pytest.approx(
        {
            "sample_t0": 1.0,
            "sample_t1": 0.0,
            "mean_t0": 1.0,
            "mean_t1": 1.0,
            "discovered_t1": 0.0,
            "predicted_t1": 1.0,
            "predicted_best_of_3_t1": 1.0,
        }
    )


def test_the_swaps_change_the_later_frames_start_and_leave_the_first_as_trained():
    torch.manual_seed(0)
    model = ObjectCentricSSM(**SMALL_SSM)
    trained = model.discovery_raw_variance.detach().clone()
    swap_later_prior(model, "still", 0.1)
    z, state = torch.randn(2, 3, 8), model.dynamics.initial_state(2, 3, "cpu", torch.float32)
    mean, _, _ = model.dynamics(z, torch.zeros(2, 4), state)
    assert torch.equal(mean, z)  # the previous sample as the prediction
    assert torch.allclose(softplus_std(model.discovery_raw_variance), torch.tensor(0.1))
    prior, guess = model.first_frame_prior(2)
    assert torch.equal(guess[..., 8:], trained.expand(2, 3, 8))  # the first frame as trained
    assert guess.requires_grad  # refinement differentiates through the guess
    assert model.discovery_raw_variance.detach()[0] == pytest.approx(raw_for_std(0.1))
    other = ObjectCentricSSM(**SMALL_SSM)
    swap_later_prior(other, "dynamics", None)
    assert other.hparams.discovery_prior == "dynamics"
