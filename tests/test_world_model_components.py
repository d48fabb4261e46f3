"""Components and objectives of the video world models: shapes, slot equivariance, GECO steps,
the asymmetric mixture likelihood, and BMR's gradient through the best rollout only."""

import math

import pytest
import torch
from conftest import SMALL_SSM

from lightning_modules.components.broadcast_decoder import SpatialBroadcastDecoder, widened_state
from lightning_modules.components.interaction_network import InteractionNetwork
from lightning_modules.components.refinement_network import RefinementNetwork, refinement_inputs
from lightning_modules.components.variance import softplus_std
from lightning_modules.conditional_vrnn import ConditionalVRNN
from lightning_modules.object_centric_ssm import ObjectCentricSSM
from lightning_modules.objectives.geco import GECO
from lightning_modules.objectives.image_likelihood import (
    gaussian_mixture_nll,
    gaussian_nll,
    slot_log_sigmas,
)
from lightning_modules.objectives.schedule import check_schedule, schedule_value

TINY = dict(**SMALL_SSM, refinement_steps=(2, 2), eval_rollouts=3)


def test_broadcast_decoder_shapes_ranges_and_first_layer_identity():
    torch.manual_seed(0)
    decoder = SpatialBroadcastDecoder(latent_dim=6, image_size=16, channels=8, kernel_size=5)
    z = torch.randn(4, 6)
    rgb, logits = decoder(z)
    assert rgb.shape == (4, 3, 16, 16) and logits.shape == (4, 1, 16, 16)
    assert rgb.min() > 0 and rgb.max() < 1
    # the factorised first layer equals a valid convolution of the tiled latent + coordinates
    from lightning_modules.components.broadcast_decoder import coordinate_grid

    size = decoder.grid_size
    weight = torch.cat(
        [
            decoder.latent_part.weight[:, :, None, None].expand(-1, -1, 5, 5) / 25,
            decoder.coordinate_part.weight,
        ],
        dim=1,
    )
    tiled = torch.cat(
        [
            z[:, :, None, None].expand(4, 6, size, size),
            coordinate_grid(size, size).expand(4, 2, size, size),
        ],
        1,
    )
    direct = torch.nn.functional.conv2d(tiled, weight, decoder.coordinate_part.bias)
    grid = coordinate_grid(size, size).unsqueeze(0)
    factorised = decoder.coordinate_part(grid) + decoder.latent_part(z)[:, :, None, None]
    assert torch.allclose(direct, factorised, atol=1e-5)


def test_tiled_first_layer_is_the_factorised_function_with_k2_separate_taps():
    torch.manual_seed(0)
    tiled = SpatialBroadcastDecoder(6, 16, channels=8, kernel_size=3, first_layer="tiled")
    factorised = SpatialBroadcastDecoder(6, 16, channels=8, kernel_size=3)
    factorised.net.load_state_dict(tiled.net.state_dict())
    with torch.no_grad():  # the tiled kernel's z taps summed over space, its coordinate taps as is
        factorised.latent_part.weight.copy_(tiled.first.weight[:, :6].sum(dim=(2, 3)))
        factorised.coordinate_part.weight.copy_(tiled.first.weight[:, 6:])
        factorised.coordinate_part.bias.copy_(tiled.first.bias)
    z = torch.randn(5, 6)
    for a, b in zip(tiled(z), factorised(z)):
        assert torch.allclose(a, b, atol=1e-5)
    # the two parametrisations hold different numbers of z weights: 9 taps against their sum
    assert tiled.first.weight[:, :6].numel() == 9 * factorised.latent_part.weight.numel()
    with pytest.raises(ValueError, match="first_layer"):
        SpatialBroadcastDecoder(6, 16, first_layer="dense")


@pytest.mark.parametrize("first_layer", ["factorised", "tiled"])
def test_a_widened_decoder_draws_the_narrow_ones_image_inside_the_border_ring(first_layer):
    torch.manual_seed(0)
    narrow = SpatialBroadcastDecoder(
        6, 16, channels=8, layers=4, kernel_size=3, first_layer=first_layer
    )
    wide = SpatialBroadcastDecoder(
        6, 16, channels=8, layers=4, kernel_size=5, first_layer=first_layer
    )
    wide.load_state_dict(widened_state(narrow.state_dict(), 3, wide))
    z = torch.randn(5, 6)
    (rgb_n, mask_n), (rgb_w, mask_w) = narrow(z), wide(z)
    ring = narrow.layers - 1  # pixels whose later layers reached the narrow decoder's padding
    inner = (..., slice(ring, -ring), slice(ring, -ring))
    torch.testing.assert_close(rgb_w[inner], rgb_n[inner])
    torch.testing.assert_close(mask_w[inner], mask_n[inner])
    # the border ring does differ: the narrow decoder saw zeros there, the wide one its grid
    assert (rgb_w - rgb_n).abs().max() > 1e-3
    # without the coordinates' rescale the interior would move too
    unscaled = {
        k: torch.nn.functional.pad(v, (1, 1, 1, 1)) if v.dim() == 4 and v.shape[-1] == 3 else v
        for k, v in narrow.state_dict().items()
    }
    wide.load_state_dict(unscaled)
    assert (wide(z)[0][inner] - rgb_n[inner]).abs().max() > 1e-4
    with pytest.raises(ValueError, match="kernel_size 5: odd and narrower than the decoder's 5"):
        widened_state(wide.state_dict(), 5, wide)


def test_interaction_network_is_slot_equivariant():
    torch.manual_seed(0)
    net = InteractionNetwork(
        latent_dim=8, action_dim=4, hidden=16, action_hidden=8, pair_hidden=16, combine_hidden=16
    )
    z, a = torch.randn(2, 5, 8), torch.randn(2, 4)
    state = torch.randn(2, 5, 16)
    perm = torch.tensor([3, 0, 4, 1, 2])
    mean, raw, new_state = net(z, a, state)
    mean_p, raw_p, state_p = net(z[:, perm], a, state[:, perm])
    assert mean.shape == (2, 5, 8) and new_state.shape == (2, 5, 16)
    assert torch.allclose(mean[:, perm], mean_p, atol=1e-5)
    assert torch.allclose(raw[:, perm], raw_p, atol=1e-5)
    assert torch.allclose(new_state[:, perm], state_p, atol=1e-5)
    # the pairwise term matters: moving another slot changes slot 0's prediction
    z2 = z.clone()
    z2[:, 1] += 1.0
    assert not torch.allclose(net(z2, a, state)[0][:, 0], mean[:, 0])


def test_refinement_inputs_have_13_channels_stopped_gradients_and_layer_norm():
    torch.manual_seed(0)
    b, k, d, h = 2, 3, 4, 8
    lam = torch.randn(b, k, 2 * d, requires_grad=True)
    means = torch.sigmoid(torch.randn(b, k, 3, h, h) + lam[..., :1, None, None])
    logp = torch.log_softmax(torch.randn(b, k, 1, h, h) + lam[..., 1:2, None, None], dim=1)
    images = torch.rand(b, 3, h, h)
    loss = gaussian_mixture_nll(images, means, logp, slot_log_sigmas(k)).mean() + lam.pow(2).sum()
    image_in, vector_in = refinement_inputs(
        images, means, logp.exp(), lam, loss, logp, create_graph=True
    )
    assert image_in.shape == (b * k, 13, h, h) and vector_in.shape == (b * k, 4 * d)
    grads = image_in[:, 7:11]  # d means (3) and d mask (1): stopped and layer-normed per slot
    (through_grads,) = torch.autograd.grad(
        grads.sum() + vector_in[:, 2 * d :].sum(), lam, allow_unused=True, retain_graph=True
    )
    assert through_grads is None or through_grads.abs().max() == 0
    (through_means,) = torch.autograd.grad(image_in[:, 3:6].sum(), lam, retain_graph=True)
    assert through_means.abs().max() > 0  # the means themselves are not stopped
    d_means = image_in[:, 7:10]
    assert torch.allclose(d_means.mean(dim=(1, 2, 3)), torch.zeros(b * k), atol=1e-5)
    assert torch.allclose(d_means.var(dim=(1, 2, 3), unbiased=False), torch.ones(b * k), atol=1e-3)
    net = RefinementNetwork(latent_dim=d, image_size=h, channels=8, hidden=16)
    delta, (hh, cc) = net(image_in, vector_in, net.initial_state(b * k))
    assert delta.shape == (b * k, 2 * d) and hh.shape == (b * k, 16)


def test_asymmetric_mixture_likelihood_against_hand_computation():
    sig = slot_log_sigmas(2, 0.09, 0.11)
    assert torch.allclose(sig.exp(), torch.tensor([0.09, 0.11]))
    image = torch.full((1, 3, 1, 1), 0.5)
    # [1, 2, 3, 1, 1]
    means = torch.stack([torch.full((3, 1, 1), 0.45), torch.full((3, 1, 1), 0.7)]).unsqueeze(0)
    pi = torch.tensor([0.3, 0.7])
    logp = pi.log().view(1, 2, 1, 1, 1)
    expected = 0.0
    for _ in range(3):
        p = sum(
            pi[k] / s * math.exp(-0.5 * (0.5 - m) ** 2 / s**2)
            for k, (s, m) in enumerate([(0.09, 0.45), (0.11, 0.7)])
        )
        expected -= math.log(p)
    assert gaussian_mixture_nll(image, means, logp, sig).item() == pytest.approx(expected, rel=1e-5)
    # swapping the slots changes the likelihood (the sigmas are per slot), symmetric sigmas do not
    swapped = gaussian_mixture_nll(image, means.flip(1), logp.flip(1), sig).item()
    assert swapped != pytest.approx(expected, rel=1e-3)
    same = slot_log_sigmas(2, 0.1, 0.1)
    assert gaussian_mixture_nll(image, means.flip(1), logp.flip(1), same).item() == pytest.approx(
        gaussian_mixture_nll(image, means, logp, same).item(), rel=1e-6
    )
    assert gaussian_nll(image[0:1], torch.zeros(1, 3, 1, 1), 0.3).item() == pytest.approx(
        3 * (math.log(0.3) + 0.5 * 0.25 / 0.09), rel=1e-6
    )


def test_pixel_mixture_against_hand_computation_and_the_palette_it_refuses():
    sig = slot_log_sigmas(2, 0.1, 0.1)
    # a red pixel; slot 0 is right in red only, slot 1 in green and blue only: the "palette"
    image = torch.tensor([0.9, 0.1, 0.1]).view(1, 3, 1, 1)
    means = torch.tensor([[0.9, 0.5, 0.5], [0.5, 0.1, 0.1]]).view(1, 2, 3, 1, 1)
    logp = torch.tensor([0.5, 0.5]).log().view(1, 2, 1, 1, 1)

    def log_normal(x, m):
        return -math.log(0.1) - 0.5 * (x - m) ** 2 / 0.01

    per_slot = [
        sum(log_normal(x, m) for x, m in zip((0.9, 0.1, 0.1), row))
        for row in ((0.9, 0.5, 0.5), (0.5, 0.1, 0.1))
    ]
    pixel = -math.log(0.5 * math.exp(per_slot[0]) + 0.5 * math.exp(per_slot[1]))
    got = gaussian_mixture_nll(image, means, logp, sig, mixture="pixel").item()
    assert got == pytest.approx(pixel, rel=1e-5)
    channel = -sum(
        math.log(0.5 * math.exp(log_normal(x, a)) + 0.5 * math.exp(log_normal(x, b)))
        for x, a, b in zip((0.9, 0.1, 0.1), (0.9, 0.5, 0.5), (0.5, 0.1, 0.1))
    )
    assert gaussian_mixture_nll(image, means, logp, sig).item() == pytest.approx(channel, rel=1e-5)
    assert pixel - channel > 6  # per channel the two wrong slots explain the pixel together
    # with one-hot masks the two mixtures are the same likelihood
    hard = torch.tensor([0.0, -1e9]).view(1, 2, 1, 1, 1)
    assert gaussian_mixture_nll(image, means, hard, sig, mixture="pixel").item() == pytest.approx(
        gaussian_mixture_nll(image, means, hard, sig).item(), rel=1e-6
    )
    with pytest.raises(ValueError, match="mixture"):
        gaussian_mixture_nll(image, means, logp, sig, mixture="slot")


def test_geco_update_matches_hand_computed_steps():
    geco = GECO(target=-100.0, ema=0.99, step_size=0.01, warm_start=2)
    nll = torch.tensor(-50.0, requires_grad=True)
    assert geco.reconstruction_term(nll, step=1) is nll  # warm start: plain NLL
    geco.update(-50.0, step=1)
    assert float(geco.zeta) == pytest.approx(0.55) and float(geco.c_ema) == 0.0
    geco.update(-50.0, step=2)  # initialises C_EMA = C - NLL = -50
    assert float(geco.c_ema) == pytest.approx(-50.0)
    assert float(geco.zeta) == pytest.approx(0.55 + 0.5)
    geco.update(-80.0, step=3)  # C_EMA = 0.99 * -50 + 0.01 * -20 = -49.7
    assert float(geco.c_ema) == pytest.approx(-49.7)
    assert float(geco.zeta) == pytest.approx(1.05 + 0.497)
    term = geco.reconstruction_term(nll, step=3)
    weight = math.log1p(math.exp(1.547))
    assert term.item() == pytest.approx(weight * 49.7, rel=1e-5)  # value from C_EMA
    term.backward()
    assert nll.grad.item() == pytest.approx(weight, rel=1e-5)  # gradient of softplus(zeta) * NLL
    assert geco.nll_weight(1) == 1.0 and float(geco.nll_weight(3)) == pytest.approx(weight)
    for _ in range(2000):  # reconstruction better than C: zeta falls to the floor, weight 1
        geco.update(-200.0, step=4)
    assert float(geco.zeta) == pytest.approx(0.55) and float(geco.weight) == pytest.approx(
        math.log1p(math.exp(0.55))
    )
    assert float(geco.weight) >= 1.0


def test_schedules_validate_and_step():
    sched = check_schedule([[0, 5], [10, 10]], "model.train_rollouts")
    assert [schedule_value(sched, s) for s in (0, 9, 10, 99)] == [5, 5, 10, 10]
    with pytest.raises(ValueError, match="model.train_rollouts"):
        check_schedule([[5, 1]], "model.train_rollouts")
    with pytest.raises(ValueError, match="model.geco_target"):
        ObjectCentricSSM(**{**TINY, "geco_target": [[0, 1.0], [0, 2.0]]})


@pytest.mark.parametrize(
    "schedule, rules, message",
    [
        ([[0, 0.5]], {"minimum": 1}, ">= 1"),
        ([[0, 1], [9, 4]], {"maximum": 3}, "<= 3"),
        ([[0, 2], [9, 1]], {"non_decreasing": True}, "must not decrease"),
        ([[0, 1], [9, 1], [5, 2]], {}, "start at 0 and increase"),
        ([[0, 1, 2]], {}, "pairs"),
    ],
)
def test_schedule_rules_name_the_setting(schedule, rules, message):
    with pytest.raises(ValueError, match=f"data.curriculum.*{message}"):
        check_schedule(schedule, "data.curriculum", **rules)


def test_integer_schedule_casts_values_and_keeps_equal_ones():
    sched = check_schedule([[0, 1.0], [4, 1.0], [8, 3.0]], "x", non_decreasing=True, integer=True)
    assert sched == [(0, 1), (4, 1), (8, 3)] and all(isinstance(v, int) for _, v in sched)


@pytest.mark.parametrize("objective", ["best", "mean"])
def test_bmr_gradient_flows_through_the_best_rollout_only(objective, monkeypatch):
    torch.manual_seed(0)
    model = ObjectCentricSSM(
        **{
            **TINY,
            "rollout_objective": objective,
            "train_rollouts": [[0, 4]],
            "geco_warm_start": 10,
        }
    )
    model.train()
    captured = {}
    original = model.roll_out

    def spy(*args, **kwargs):
        out = original(*args, **kwargs)
        out["nll"].retain_grad()
        captured["nll"] = out["nll"]
        return out

    monkeypatch.setattr(model, "roll_out", spy)
    images, actions = torch.rand(2, 5, 3, 16, 16), torch.randn(2, 5, 4)
    out = model.loss(images, actions, horizon=3, step=0)
    out["loss"].backward()
    nll, grad = captured["nll"], captured["nll"].grad  # [B, J, H]
    assert nll.shape == (2, 4, 3)
    best = nll.sum(dim=2).argmin(dim=1)
    for b in range(2):
        for j in range(4):
            expected = (1.0 if j == best[b] else 0.0) if objective == "best" else 0.25
            assert torch.allclose(grad[b, j], torch.full((3,), expected / 2)), (b, j, grad[b, j])


def test_ssm_variants_losses_rollouts_and_decomposition():
    torch.manual_seed(0)
    images, actions = torch.rand(2, 5, 3, 16, 16), torch.randn(2, 5, 4)
    for prior in ("static", "dynamics"):
        model = ObjectCentricSSM(**{**TINY, "discovery_prior": prior})
        out = model.loss(images, actions, horizon=3, step=0)
        out["loss"].backward()
        assert torch.isfinite(out["loss"])
        assert model.dynamics.raw_variance.weight.grad.abs().sum() > 0

        def frame1_kl(model=model):
            torch.manual_seed(1)
            frames, _ = model.infer_context(images, actions, step=0)
            return frames[1]["kl"].detach()

        before = frame1_kl()
        with torch.no_grad():
            model.dynamics.raw_variance.bias += 1.0
        # the dynamics variance enters discovery (prior and guess at t > 0) only in the OP3 style
        assert torch.allclose(before, frame1_kl()) == (prior == "static")
    model.eval()
    rollouts = model.sample_rollouts(images, actions, horizon=3, samples=4)
    assert rollouts.shape == (2, 4, 3, 3, 16, 16)
    assert not torch.allclose(rollouts[:, 0], rollouts[:, 1])  # stochastic futures
    recon, masks, slots = model.decompose(images[:1], actions[:1])
    assert (
        recon.shape == (5, 3, 16, 16)
        and masks.shape == (5, 3, 1, 16, 16)
        and slots.shape == (5, 3, 3, 16, 16)
    )
    assert torch.allclose(masks.sum(dim=1), torch.ones(5, 1, 16, 16), atol=1e-5)
    # filtering: every frame seen; the context frames are discovery's own, drawn the same way
    torch.manual_seed(3)
    filtered = model.filtered_frames(images, actions)
    torch.manual_seed(3)
    with torch.enable_grad():
        context, _ = model.infer_context(images, actions, step=0)
    assert filtered.shape == (2, 5, 3, 16, 16) and 0.0 <= filtered.min() <= filtered.max() <= 1.0
    drawn = model.compose(context[1]["rgb"], context[1]["mask_logprobs"]).detach().clamp(0, 1)
    assert len(context) == model.hparams.context and torch.allclose(
        filtered[:, 1], drawn, atol=1e-6
    )


def test_ssm_decoding_and_rollouts_are_slot_equivariant(monkeypatch):
    """Permuting the slots permutes every slot's decoding and the dynamics' outputs; the mixture's
    image and likelihood are unchanged unless slot 1 (the one with sigma 0.09) moves."""
    torch.manual_seed(0)
    model = ObjectCentricSSM(**{**TINY, "slots": 4})
    b, k, d = 2, 4, TINY["latent_dim"]
    z = torch.randn(b, k, d)
    perm = torch.tensor([0, 3, 1, 2])  # keeps slot 1 in place
    rgb, logp = model.decode(z)
    rgb_p, logp_p = model.decode(z[:, perm])
    assert torch.allclose(rgb[:, perm], rgb_p, atol=1e-6) and torch.allclose(
        logp[:, perm], logp_p, atol=1e-5
    )
    monkeypatch.setattr(torch, "randn_like", torch.zeros_like)  # rollouts at the dynamics' means
    state = torch.randn(b, k, TINY["hidden"])
    actions, targets = torch.randn(b, 4, 4), torch.rand(b, 2, 3, 16, 16)

    def roll(order):
        with torch.no_grad():
            return model.roll_out(z[:, order], state[:, order], actions, 2, 2, 3, targets=targets)[
                "nll"
            ]

    nll = roll(torch.arange(k))
    assert nll.shape == (b, 3, 2)
    assert torch.allclose(roll(perm), nll, rtol=0, atol=1e-3)
    assert (roll(torch.tensor([1, 0, 2, 3])) - nll).abs().max() > 1e-2  # the asymmetric slot moved
    with torch.no_grad():
        images = model.roll_out(z, state, actions, 2, 2, 1)["images"]
        images_p = model.roll_out(z[:, perm], state[:, perm], actions, 2, 2, 1)["images"]
    assert torch.allclose(images, images_p, atol=1e-5)


def tiny_vrnn() -> ConditionalVRNN:
    return ConditionalVRNN(
        latent_dim=8, hidden=16, image_size=16, decoder_channels=8, geco_target=[[0, -100.0]]
    )


def test_vrnn_loss_and_rollouts():
    torch.manual_seed(0)
    model = tiny_vrnn()
    images, actions = torch.rand(2, 5, 3, 16, 16), torch.randn(2, 5, 4)
    out = model.loss(images, actions, horizon=3, step=0)
    out["loss"].backward()
    assert model.prior_net[0].weight.grad.abs().sum() > 0  # the prior learns through the KL
    rollouts = model.sample_rollouts(images, actions, horizon=3, samples=4)
    assert rollouts.shape == (2, 4, 3, 3, 16, 16)
    assert not torch.allclose(rollouts[:, 0], rollouts[:, 1])
    torch.manual_seed(5)
    filtered = model.filtered_frames(images, actions)
    torch.manual_seed(5)
    with torch.no_grad():  # frame 0 by hand: the posterior given the frame, decoded
        first, _, _, _ = model.step(
            model.encoder(images[:, 0]), torch.zeros(2, 4), model.initial_state(2, None, None)
        )
    assert filtered.shape == (2, 5, 3, 16, 16)
    assert torch.allclose(filtered[:, 0], first.clamp(0, 1), atol=1e-6)


def test_vrnn_logs_its_encoders_spread_over_clips_and_it_reads_0_when_the_elus_saturate():
    torch.manual_seed(0)
    model = tiny_vrnn()
    images, actions = torch.rand(3, 4, 3, 16, 16), torch.randn(3, 4, 4)
    out = model.loss(images, actions, horizon=2, step=0)
    with torch.no_grad():  # by hand: each frame's features, their std over the 3 clips
        features = torch.stack([model.encoder(images[:, t]) for t in range(4)])
    by_hand = features.std(dim=1, unbiased=True).mean()
    assert by_hand > 1e-3  # random frames through a fresh encoder: small, not 0
    torch.testing.assert_close(out["encoder_spread"], by_hand)
    with torch.no_grad():  # the state of the collapsed run: every output ELU at -1
        model.encoder.net[-2].bias.fill_(-60.0)
    collapsed = model.loss(images, actions, horizon=2, step=0)
    assert collapsed["encoder_spread"] < 1e-6
    assert "encoder_spread" not in model.loss(images[:1], actions[:1], horizon=2, step=0)


def test_missing_i3d_weights_fail_at_construction(tmp_path):
    with pytest.raises(FileNotFoundError, match="model.i3d_path"):
        ObjectCentricSSM(**{**TINY, "i3d_path": str(tmp_path / "i3d_torchscript.pt")})


def test_small_xavier_init_matches_the_reference_scale_and_starts_from_grey_uniform_slots():
    from lightning_modules.components.weight_init import xavier_normal_small

    torch.manual_seed(0)
    model = ObjectCentricSSM(**{**TINY, "decoder_channels": 32, "weight_init": "xavier_small"})
    decoder = model.decoder
    linear = model.refinement.delta  # Linear(hidden 16 -> 2 x 8)
    assert linear.bias.abs().max() == 0
    assert linear.weight.std().item() == pytest.approx(0.02 * math.sqrt(2 / (16 + 16)), rel=0.25)
    conv_std = 0.02 * math.sqrt(2 / ((8 + 2) * 25 + 32 * 25))  # the 5 x 5 convolution it stands for
    assert decoder.coordinate_part.weight.std().item() == pytest.approx(conv_std, rel=0.15)
    assert decoder.latent_part.weight.std().item() == pytest.approx(5 * conv_std, rel=0.25)
    rgb, logp = model.decode(torch.randn(2, 3, 8))
    assert (rgb - 0.5).abs().max() < 1e-3  # grey
    assert (logp.exp() - 1 / 3).abs().max() < 1e-3  # uniform masks
    with pytest.raises(ValueError, match="model.weight_init"):
        ObjectCentricSSM(**{**TINY, "weight_init": "glorot"})
    default = ObjectCentricSSM(**TINY)
    assert default.refinement.delta.weight.std() > 5 * model.refinement.delta.weight.std()
    xavier_normal_small(default.refinement, gain=1.0)
    assert default.refinement.delta.weight.std().item() == pytest.approx(
        math.sqrt(2 / 32), rel=0.25
    )


def test_the_gpu_benchmark_script_runs_as_a_tiny_smoke_run(capsys):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import world_model_gpu

    world_model_gpu.main(
        ["--device", "cpu", "--tiny", "--steps", "1", "--warmup", "0", "--batch", "2"]
    )
    out = capsys.readouterr().out
    assert "tiny scale" in out and out.count("s/step") == 4 and "J = 5 / J = 1 =" in out


@pytest.mark.parametrize("first_layer", ["factorised", "tiled"])
def test_channels_last_gives_the_same_loss_and_gradients(first_layer):
    images, actions = torch.rand(2, 4, 3, 16, 16), torch.randn(2, 4, 4)
    results = []
    for channels_last in (False, True):
        torch.manual_seed(0)
        model = ObjectCentricSSM(
            **TINY, channels_last=channels_last, decoder_first_layer=first_layer
        )
        convs = [m for m in model.modules() if isinstance(m, torch.nn.Conv2d)]
        assert len(convs) > 5 and all(
            c.weight.is_contiguous(memory_format=torch.channels_last) == channels_last
            for c in convs
            if c.weight.shape[-1] > 1  # a 1 x 1 kernel is both layouts at once
        )
        torch.manual_seed(1)
        out = model.loss(images, actions, horizon=2, step=0)
        out["loss"].backward()
        grads = {n: p.grad for n, p in model.named_parameters() if p.grad is not None}
        results.append((out["loss"].detach(), out["nll_per_frame"].detach(), grads))
    (loss_a, nll_a, grad_a), (loss_b, nll_b, grad_b) = results
    assert torch.allclose(loss_a, loss_b, rtol=1e-5) and torch.allclose(nll_a, nll_b, rtol=1e-5)
    assert grad_a.keys() == grad_b.keys() and len(grad_a) > 10
    assert sum(g.abs().sum() for g in grad_a.values()) > 0
    for (
        name,
        grad,
    ) in grad_a.items():  # summation order differs: equal to 1e-3 of each tensor's scale
        scale = grad.abs().max()
        assert (grad - grad_b[name]).abs().max() <= 1e-3 * scale, name


def test_the_model_scores_frames_with_the_mixture_it_is_given():
    torch.manual_seed(0)
    image = torch.rand(2, 3, 16, 16)
    rgb = torch.rand(2, 3, 3, 16, 16)
    logp = torch.log_softmax(torch.randn(2, 3, 1, 16, 16), dim=1)
    for mixture in ("channel", "pixel"):
        model = ObjectCentricSSM(**TINY, mixture=mixture)
        expected = gaussian_mixture_nll(image, rgb, logp, slot_log_sigmas(3), mixture=mixture)
        assert torch.allclose(model.image_nll(image, rgb, logp), expected)
    with pytest.raises(ValueError, match="model.mixture"):
        ObjectCentricSSM(**TINY, mixture="slot")


def test_slot_sigmas_set_the_likelihood_and_are_checked():
    model = ObjectCentricSSM(**TINY, slot_sigmas=(0.11, 0.11))
    assert model.log_sigmas.exp().tolist() == pytest.approx([0.11] * 3)
    assert ObjectCentricSSM(**TINY).log_sigmas.exp().tolist() == pytest.approx([0.09, 0.11, 0.11])
    with pytest.raises(
        ValueError, match=r"model.slot_sigmas must be .* both > 0, got \(0.0, 0.11\)"
    ):
        ObjectCentricSSM(**TINY, slot_sigmas=(0.0, 0.11))


def test_discovery_std_init_sets_sigma_o_and_refuses_the_floor():
    from lightning_modules.components.variance import raw_for_std, softplus_std

    # the authors' start: raw 1, sigma_O = sqrt(softplus(1) + 1e-5) = sqrt(1.31327) = 1.14598
    assert raw_for_std(math.sqrt(math.log1p(math.e) + 1e-5)) == pytest.approx(1.0, abs=1e-6)
    default = ObjectCentricSSM(**TINY)
    assert softplus_std(default.discovery_raw_variance).tolist() == pytest.approx([1.14598] * 8)
    model = ObjectCentricSSM(**TINY, discovery_std_init=0.05)
    prior, guess = model.first_frame_prior(4)
    assert guess.shape == (4, 3, 16)
    assert softplus_std(guess[..., 8:]).flatten().tolist() == pytest.approx([0.05] * 96)
    assert prior.stddev.unique().tolist() == [1.0]  # the t = 0 prior stays N(0, 1)
    assert model.discovery_raw_variance.requires_grad  # still learnt
    with pytest.raises(ValueError, match="model.discovery_std_init must be above 0.0032"):
        ObjectCentricSSM(**TINY, discovery_std_init=0.003)


def test_kl_weight_schedule_scales_the_discovery_kl_and_validates():
    full = ObjectCentricSSM(**TINY)
    warm = ObjectCentricSSM(**TINY, kl_weight=[[0, 0.0], [5, 0.5], [10, 1.0]])
    warm.load_state_dict(full.state_dict())
    images = torch.rand(2, 3, 16, 16)
    prior, guess = full.first_frame_prior(2)

    def loss(model, step):
        torch.manual_seed(1)  # the same posterior sample for both models
        out = model.discover(images, prior, guess, 1, step)
        return out["loss"].item(), out["kl"].mean().item()

    for step, beta in ((0, 0.0), (7, 0.5), (10, 1.0)):
        (with_kl, kl), (weighted, _) = loss(full, step), loss(warm, step)
        assert with_kl - weighted == pytest.approx((1 - beta) * kl, rel=1e-4, abs=1e-4), step
    with pytest.raises(ValueError, match=r"model.kl_weight: every value must be >= 0"):
        ObjectCentricSSM(**TINY, kl_weight=[[0, -0.1]])


def test_context_masks_decode_a_sample_and_the_refined_means_of_one_inference(monkeypatch):
    model, k, d = ObjectCentricSSM(**TINY), TINY["slots"], TINY["latent_dim"]
    merged = torch.full((2, k, 1, 16, 16), -30.0)
    merged[:, 0] = 0.0  # the sample's masks: every pixel in slot 0
    split = torch.full((2, k, 1, 16, 16), -30.0)
    split[:, 0, ..., :8], split[:, 1, ..., 8:] = 0.0, 0.0  # the means': a slot a half
    lam = torch.cat([torch.full((2, k, d), 0.25), torch.zeros(2, k, d)], dim=-1)
    inferred = []

    last = torch.randn(2, k, d)  # the last context frame's sample
    state = model.dynamics.initial_state(2, k, "cpu", torch.float32)

    def infer_context(images, actions, step):
        inferred.append(step)
        return [{"mask_logprobs": merged, "lam": lam, "z": last} for _ in range(3)], state

    decoded = []
    predicted = torch.full((2, k, 1, 16, 16), -30.0)
    predicted[:, 2] = 0.0  # the prediction's masks: every pixel in slot 2

    def decode(z):
        decoded.append(z)
        logits = split.repeat(z.shape[0] // 2, 1, 1, 1, 1) if len(decoded) == 1 else predicted
        return torch.zeros(z.shape[0], k, 3, 16, 16), logits  # no draw: the noise is replayed

    actions = torch.rand(2, 5, model.hparams.action_dim)
    monkeypatch.setattr(model, "infer_context", infer_context)
    monkeypatch.setattr(model, "decode", decode)
    torch.manual_seed(5)
    masks = model.context_masks(torch.rand(2, 5, 3, 16, 16), actions)
    # one inference, then the means of the three frames in one decode, the stds not drawn from
    assert len(inferred) == 1 and len(decoded) == 2
    assert torch.equal(decoded[0], torch.full((6, k, d), 0.25))
    assert masks["sample"].shape == masks["mean"].shape == (2, 3, k, 16, 16)
    assert torch.equal(masks["sample"], merged.exp()[:, None, :, 0].expand(2, 3, k, 16, 16))
    assert torch.equal(masks["mean"], split.exp()[:, None, :, 0].expand(2, 3, k, 16, 16))
    # then one draw of p_D from the last sample under the last context action, decoded
    torch.manual_seed(5)
    torch.rand(2, 5, 3, 16, 16)
    mean, raw, _ = model.dynamics(last, actions[:, model.hparams.context - 1], state)
    assert torch.allclose(decoded[1], mean + softplus_std(raw) * torch.randn_like(mean))
    assert torch.equal(masks["predicted"], predicted.exp()[:, :, 0])


def test_mean_masks_decode_the_posteriors_means_that_the_loss_returns(monkeypatch):
    model, k, d = ObjectCentricSSM(**TINY), TINY["slots"], TINY["latent_dim"]
    images, actions = torch.rand(2, 4, 3, 16, 16), torch.zeros(2, 4, 4)
    torch.manual_seed(3)
    out = model.loss(images, actions, horizon=1, step=0)
    context = model.hparams.context
    assert out["posteriors"].shape == (2, context, k, 2 * d) and not out["posteriors"].requires_grad
    # the refined posteriors of the loss's own inference: the same as context_masks' after the
    # same draws (both infer the context first)
    torch.manual_seed(3)
    assert torch.allclose(model.mean_masks(out), model.context_masks(images, actions)["mean"])
    means = torch.arange(2 * context * k * d, dtype=torch.float32).view(2, context, k, d)
    posteriors = torch.cat([means, torch.full_like(means, -7.0)], dim=-1)
    split = torch.full((2 * context, k, 1, 16, 16), -30.0)
    for n in range(2 * context):  # each clip and frame its own split, to catch a B / T mix-up
        split[n, n % k, ..., : n + 1], split[n, (n + 1) % k, ..., n + 1 :] = 0.0, 0.0
    decoded = []

    def decode(z):
        decoded.append(z)
        return torch.rand(z.shape[0], k, 3, 16, 16), split

    monkeypatch.setattr(model, "decode", decode)
    masks = model.mean_masks({**out, "posteriors": posteriors})
    (z,) = decoded  # the means of every frame in one decode, the stds (-7) not drawn from
    assert torch.equal(z, means.flatten(0, 1))
    assert masks.shape == (2, context, k, 16, 16)
    assert torch.equal(masks, split.exp()[:, :, 0].view(2, context, k, 16, 16))


def test_the_first_frame_s_fg_ari_is_logged_apart_from_the_context_s(monkeypatch):
    model, k = ObjectCentricSSM(**TINY), TINY["slots"]
    truth = torch.zeros(2, 3, 16, 16, dtype=torch.long)  # 3 frames stored, 2 of context scored
    truth[:, :, 4:, :8], truth[:, :, 4:, 8:] = 1, 2  # two objects below a strip of table
    masks = torch.zeros(2, 2, k, 16, 16)
    masks[:, 0, 1, :, :8], masks[:, 0, 2, :, 8:] = 1.0, 1.0  # frame 0: an object a slot
    masks[:, 1, 0] = 1.0  # frame 1: everything in one slot
    logged = {}
    monkeypatch.setattr(model, "log", lambda name, value, **_: logged.update({name: float(value)}))
    model.log_object_discovery("val", masks, {"mask": truth}, suffix="_mean")
    assert logged["val/fg_ari_first_frame_mean"] == pytest.approx(1.0)
    assert logged["val/fg_ari_mean"] == pytest.approx(0.5)  # ARI 1 and 0, averaged


def test_the_dynamics_one_step_prediction_is_scored_on_the_first_future_frame(monkeypatch):
    model, k, context = ObjectCentricSSM(**TINY), TINY["slots"], 2
    images, actions = torch.rand(2, 4, 3, 16, 16), torch.rand(2, 4, model.hparams.action_dim)
    torch.manual_seed(0)
    out = model.loss(images, actions, 2, 0)
    assert out["predicted_masks"].shape == (2, k, 16, 16)
    # the masks of the first rollout step's first sample: the same draws, step by step
    torch.manual_seed(0)
    frames, state = model.infer_context(images, actions, 0)
    z, samples = frames[-1]["z"], int(schedule_value(model.rollout_schedule, 0))
    mean, raw, _ = model.dynamics(z, actions[:, context - 1], state)
    first = mean + softplus_std(raw) * torch.randn(2, samples, k, z.shape[-1])[:, 0]
    assert torch.allclose(out["predicted_masks"], model.decode(first)[1].exp()[:, :, 0], atol=1e-5)
    truth = torch.zeros(2, 4, 16, 16, dtype=torch.long)
    truth[:, context, 4:, :8], truth[:, context, 4:, 8:] = 1, 2  # only the first future frame
    split = torch.zeros(2, k, 16, 16)
    split[:, 1, :, :8], split[:, 2, :, 8:] = 1.0, 1.0
    logged = {}
    monkeypatch.setattr(model, "log", lambda name, value, **_: logged.update({name: float(value)}))
    model.log_predicted_discovery("val", split, {"mask": truth})
    assert logged["val/fg_ari_predicted"] == pytest.approx(1.0)
    model.log_predicted_discovery("val", torch.ones(2, k, 16, 16) / k, {"mask": truth})
    assert logged["val/fg_ari_predicted"] == pytest.approx(0.0)  # one segment: all in slot 0
    logged.clear()
    model.log_predicted_discovery("val", split, {})  # no ground truth: nothing logged
    assert logged == {}
