"""The mixed continuous / categorical latent of the MA-AIRL extension."""

import math

import pytest
import torch

from lightning_modules.components.mixed_latent import MixedLatent, sample_prior


def test_the_kl_matches_the_closed_forms_by_hand():
    loc, scale = torch.tensor([[0.5, -1.0]]), torch.tensor([[2.0, 0.5]])
    probs = torch.tensor([[0.7, 0.2, 0.1]])
    q = MixedLatent(loc, scale, probs.log() + 3.0, temperature=0.5)  # logits up to a constant
    prior = torch.tensor([0.5, 0.25, 0.25])
    kl = q.kl_terms(prior.log())
    # Gaussian: log(1 / s) + (s^2 + m^2) / 2 - 1/2 per dimension
    gauss = [math.log(1 / s) + (s * s + m * m) / 2 - 0.5 for m, s in ((0.5, 2.0), (-1.0, 0.5))]
    cat = sum(p * math.log(p / r) for p, r in zip((0.7, 0.2, 0.1), (0.5, 0.25, 0.25)))
    torch.testing.assert_close(kl, torch.tensor([[*gauss, cat]]))
    # against the uniform prior the categorical KL is log C - H(q)
    entropy = -sum(p * math.log(p) for p in (0.7, 0.2, 0.1))
    uniform = q.kl_terms(torch.zeros(3))[0, -1]
    assert float(uniform) == pytest.approx(math.log(3) - entropy, abs=1e-6)


def test_mode_and_loc_hold_the_gaussian_mean_and_the_class_part():
    q = MixedLatent(torch.tensor([[1.0]]), torch.tensor([[0.1]]), torch.tensor([[0.0, 2.0, 1.0]]))
    torch.testing.assert_close(q.mode, torch.tensor([[1.0, 0.0, 1.0, 0.0]]))
    torch.testing.assert_close(q.loc[0, 1:], torch.tensor([0.0, 2.0, 1.0]).softmax(-1))
    assert q.loc.shape == (1, 4)


def test_rsample_is_one_hot_forward_and_passes_a_gradient_to_the_logits():
    torch.manual_seed(0)
    logits = torch.tensor([[0.0, 1.0, -1.0]] * 4000, requires_grad=True)
    q = MixedLatent(torch.zeros(4000, 2), torch.ones(4000, 2), logits)
    z = q.rsample()
    onehot = z[:, 2:]
    assert set(onehot.unique().tolist()) == {0.0, 1.0} and (onehot.sum(-1) == 1).all()
    # Gumbel-max: the class frequencies are softmax(logits)
    torch.testing.assert_close(onehot.mean(0), logits[0].detach().softmax(-1), atol=0.02, rtol=0)
    (onehot * torch.tensor([1.0, 2.0, 3.0])).sum().backward()
    assert logits.grad.abs().sum() > 0


def test_prior_samples_follow_the_prior_logits_and_are_gaussian_beside():
    torch.manual_seed(0)
    prior = torch.tensor([0.6, 0.3, 0.1]).log()
    z = sample_prior((200, 50), 2, prior)
    assert z.shape == (200, 50, 5)
    torch.testing.assert_close(z[..., 2:].mean((0, 1)), prior.exp(), atol=0.01, rtol=0)
    assert abs(float(z[..., :2].std()) - 1.0) < 0.02
    assert sample_prior((3, 4), 2, torch.zeros(0)).shape == (3, 4, 2)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="batch shape"):
        MixedLatent(torch.zeros(2, 1), torch.ones(2, 1), torch.zeros(3, 3))
    with pytest.raises(ValueError, match="temperature"):
        MixedLatent(torch.zeros(2, 1), torch.ones(2, 1), torch.zeros(2, 3), temperature=0.0)
