"""Latent MA-AIRL pieces: the permutation-invariant encoder, the traffic statistics against hand
computations, style recovery, and a tiny Algorithm 1 run."""

import math

import pytest
import torch

from lightning_modules.components.social_encoder import SocialEncoder
from lightning_modules.latent_ma_airl import LatentMultiAgentAIRL
from lightning_modules.metrics.style_recovery import style_r2
from lightning_modules.metrics.traffic import collisions, headways, lane_index, off_road

MARKINGS = torch.tensor([0.0, 4.0, 8.0, 12.0])


def random_scene(n=6, t=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    state = torch.stack([torch.rand(t, n, generator=g) * 300, torch.rand(t, n, generator=g) * 12,
                         25 + torch.randn(t, n, generator=g), 0.3 * torch.randn(t, n, generator=g)], -1)
    size = torch.stack([4 + torch.rand(n, generator=g), 1.8 + 0.2 * torch.rand(n, generator=g)], -1).expand(t, n, 2)
    return state, size


def test_encoder_is_permutation_equivariant_and_ignores_masked_agents():
    torch.manual_seed(0)
    encoder = SocialEncoder(context_dim=4, hidden=16)
    state, size = random_scene()
    alive = torch.ones(3, 6, dtype=torch.bool)
    alive[:, 5] = False
    context = MARKINGS.expand(3, 4)
    out = encoder(state, state, alive, size, size, context)
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    permuted = encoder(state[:, perm], state[:, perm], alive[:, perm], size[:, perm], size[:, perm], context)
    torch.testing.assert_close(permuted, out[:, perm], atol=1e-5, rtol=1e-5)  # each agent's encoding follows it
    moved = state.clone()
    moved[:, 5] = torch.tensor([1e4, 1e4, 1e4, 1e4])  # the masked agent's state is irrelevant
    again = encoder(moved, moved, alive, size, size, context)
    torch.testing.assert_close(again[:, :5], out[:, :5])
    alone = torch.zeros(3, 6, dtype=torch.bool)
    alone[:, 0] = True
    solo = encoder(state, state, alone, size, size, context)
    assert torch.isfinite(solo).all() and (solo[:, 0, :16] == 0).all()  # nobody else: empty social embedding


def test_headways_ttc_collisions_and_off_road_match_hand_computed_values():
    # three cars in lane 1 (y = 6) at x = 0, 30, 100 (length 4), one car in lane 0 at x = 10
    state = torch.tensor([[0.0, 6.0, 30.0, 0.0], [30.0, 6.0, 25.0, 0.0], [100.0, 6.0, 35.0, 0.0], [10.0, 2.0, 20.0, 0.0]])
    alive = torch.tensor([True, True, True, True])
    length = torch.full((4,), 4.0)
    dhw, ttc, preceding = headways(state, alive, length, MARKINGS)
    assert preceding.tolist() == [1, 2, -1, -1]
    torch.testing.assert_close(dhw[:2], torch.tensor([26.0, 66.0]))
    assert math.isnan(dhw[2]) and math.isnan(dhw[3])
    torch.testing.assert_close(ttc[0], torch.tensor(26.0 / 5.0))  # closing at 5 m/s
    assert math.isnan(ttc[1])  # the car ahead is faster: never collides
    alive[1] = False  # a dead preceding vehicle does not count
    dhw, _, preceding = headways(state, alive, length, MARKINGS)
    assert preceding[0] == 2 and dhw[0] == pytest.approx(96.0)
    assert lane_index(torch.tensor([-1.0, 1.0, 5.0, 11.0, 13.0]), MARKINGS).tolist() == [-1, 0, 1, 2, 3]
    boxes = torch.tensor([[0.0, 6.0, 0, 0], [3.0, 6.5, 0, 0], [20.0, 6.0, 0, 0]])
    size = torch.tensor([[4.0, 2.0]] * 3)
    assert collisions(boxes, torch.ones(3, dtype=torch.bool), size).tolist() == [True, True, False]
    assert off_road(torch.tensor([[0.0, -0.5, 0, 0], [0.0, 6.0, 0, 0]]), MARKINGS).tolist() == [True, False]


def test_style_r2_is_one_for_a_linear_code_and_near_zero_for_noise():
    g = torch.Generator().manual_seed(0)
    z = torch.randn(500, 3, generator=g)
    style = torch.stack([2 * z[:, 0] - z[:, 2] + 1, torch.randn(500, generator=g)], -1)
    r2 = style_r2(z, style)
    assert r2[0] == pytest.approx(1.0, abs=1e-6) and abs(float(r2[1])) < 0.02


@pytest.fixture(scope="module")
def tiny_traffic(tmp_path_factory):
    from datamodules.traffic import TrafficDataModule

    dm = TrafficDataModule(recordings=3, duration=12.0, section_length=200.0, flow=1.0, steps=6, frame_step=5,
                           scene_stride=2, batch_size=4, cache_dir=str(tmp_path_factory.mktemp("traffic")))
    dm.prepare_data()
    dm.setup()
    return dm


def test_rollout_moves_only_the_generated_agents_and_follows_the_transition(tiny_traffic):
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=16)
    model.action_scale.copy_(tiny_traffic.action_scale)
    batch = next(iter(tiny_traffic.train_dataloader()))
    states, actions = model.rollout(batch, model.prior_sample(batch), noise=0.0)
    ego = batch["train"]
    others = ~ego[:, None, :].expand_as(batch["alive"]) & batch["alive"]
    torch.testing.assert_close(states[others], batch["state"][others])  # held at their expert states
    step = states[:, 1:] - states[:, :-1]
    e = ego[:, None, :].expand(-1, step.shape[1], -1)
    torch.testing.assert_close(step[e], (actions * model.action_scale)[e])  # s_t+1 = s_t + a_t (section 6.1)
    assert states.requires_grad  # differentiable rollouts


def test_a_tiny_algorithm_1_run_decreases_the_kl_and_moves_the_discriminator(tiny_traffic):
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=16, lr=3e-3, disc_lr=3e-3)
    model.action_scale.copy_(tiny_traffic.action_scale)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    optimizers = model.configure_optimizers()
    history = []
    for _ in range(25):
        out = model.update(batch, optimizers)
        history.append(tuple(float(out[k].detach()) for k in ("loss_d", "loss_q", "d_expert", "d_generated")))
    first, last = history[0], history[-1]
    assert last[0] < first[0]  # D learns to tell expert from generated
    assert last[2] > last[3]  # and scores the expert higher
    assert min(h[1] for h in history[-5:]) < history[0][1] or history[0][1] < 1e-3  # L_Q goes down


def test_ablation_configs_build_the_paper_variants():
    no_latent = LatentMultiAgentAIRL(latent_dim=0)
    assert no_latent.inference is None and no_latent.policy.lstm is not None
    flat = LatentMultiAgentAIRL(latent_dim=0, recurrent=False)
    assert flat.policy.lstm is None and len(flat.configure_optimizers()) == 2
    assert len(LatentMultiAgentAIRL(latent_dim=4).configure_optimizers()) == 3


def test_label_smoothing_lowers_the_expert_target_by_eps(tiny_traffic):
    """With logits l the expert term of L_D is BCE(l, 1 - eps): the difference between eps and 0
    is eps * mean(l) over the ego agents (BCE(l, y) = softplus(l) - y * l)."""
    torch.manual_seed(0)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    plain = LatentMultiAgentAIRL(latent_dim=2, hidden=16)
    plain.action_scale.copy_(tiny_traffic.action_scale)
    smooth = LatentMultiAgentAIRL(latent_dim=2, hidden=16, label_smoothing=0.2)
    smooth.load_state_dict(plain.state_dict())
    with torch.no_grad():
        gen = plain.generate(batch)
        logits = plain.discriminator_logits(batch["state"], plain.expert_actions(batch), batch, gen["z_e"])
        difference = smooth.discriminator_loss(batch, gen)["loss_d"] - plain.discriminator_loss(batch, gen)["loss_d"]
    assert float(difference) == pytest.approx(0.2 * float(plain.masked_mean(logits, batch["train"])), rel=1e-4, abs=1e-6)


@pytest.mark.parametrize("where", ["expert", "generated"])
def test_r1_and_r2_penalties_are_the_squared_reward_gradient_and_train_the_reward(tiny_traffic, where):
    torch.manual_seed(0)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    key = "gradient_penalty" if where == "expert" else "gradient_penalty_generated"
    other = "gradient_penalty_generated" if where == "expert" else "gradient_penalty"
    model = LatentMultiAgentAIRL(latent_dim=0, hidden=16, **{key: 10.0})
    model.action_scale.copy_(tiny_traffic.action_scale)
    gen = model.generate(batch)
    out = model.discriminator_loss(batch, gen)
    assert other not in out  # each penalty only where it is turned on
    states = (batch["state"] if where == "expert" else gen["tau"]).detach().requires_grad_(True)
    reward = model.reward(model.encodings(model.reward.encoder, states, batch), None)
    ego = batch["train"][:, None, :].expand_as(reward)
    (grad,) = torch.autograd.grad(reward[ego].sum(), states)
    by_hand = model.masked_mean(grad.square().sum(-1), batch["train"])
    assert float(out[key].detach()) == pytest.approx(float(by_hand), rel=1e-5) and float(by_hand) > 0
    penalty_grads = torch.autograd.grad(out[key], list(model.reward.head.parameters()), allow_unused=True)
    assert any(g is not None and g.abs().sum() > 0 for g in penalty_grads)  # the penalty reaches the reward
    with torch.no_grad():
        assert key not in model.discriminator_loss(batch, gen)  # validation: no double backward


def test_free_bits_stop_the_kl_pushing_q_below_lambda(tiny_traffic):
    """Below lambda nats per dimension L_Q is constant (no gradient to q); above, it is the KL."""
    torch.manual_seed(0)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    for free_bits, expect_gradient in ((0.0, True), (50.0, False)):
        model = LatentMultiAgentAIRL(latent_dim=2, hidden=16, kl_free_bits=free_bits)
        model.action_scale.copy_(tiny_traffic.action_scale)
        out = model.generator_loss(batch, model.generate(batch))
        assert float(out["loss_q"]) == pytest.approx(max(float(out["kl"]), 2 * free_bits) if free_bits else float(out["kl"]), rel=1e-5)
        grads = torch.autograd.grad(out["loss_q"], list(model.inference.parameters()), allow_unused=True)
        moved = any(g is not None and g.abs().sum() > 0 for g in grads)
        assert moved == expect_gradient


def test_reward_bound_squashes_the_reward_to_b_tanh_of_the_raw_reward(tiny_traffic):
    torch.manual_seed(0)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    model = LatentMultiAgentAIRL(latent_dim=0, hidden=16, reward_bound=2.0)
    model.action_scale.copy_(tiny_traffic.action_scale)
    with torch.no_grad():
        model.reward.head[-1].bias.fill_(5.0)  # raw rewards far above the bound
        raw = model.reward(model.encodings(model.reward.encoder, batch["state"], batch), None)
        bounded = model.reward_of(batch["state"], batch, None)
    torch.testing.assert_close(bounded, 2.0 * torch.tanh(raw / 2.0))
    assert float(raw.max()) > 2.0 and float(bounded.abs().max()) < 2.0


def test_discriminator_every_n_steps_the_reward_on_every_nth_iteration_only(tiny_traffic):
    torch.manual_seed(0)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    model = LatentMultiAgentAIRL(latent_dim=0, hidden=16, discriminator_every=2)
    model.action_scale.copy_(tiny_traffic.action_scale)
    optimizers = model.configure_optimizers()
    moved = []
    for _ in range(4):
        reward_before = [p.detach().clone() for p in model.reward.parameters()]
        policy_before = [p.detach().clone() for p in model.policy.parameters()]
        out = model.update(batch, optimizers)
        moved.append(any(not torch.equal(a, p) for a, p in zip(reward_before, model.reward.parameters())))
        assert any(not torch.equal(a, p) for a, p in zip(policy_before, model.policy.parameters()))  # G: every time
        assert ("loss_d" in out) == moved[-1]  # L_D is computed (and logged) only when D steps
    assert moved == [True, False, True, False]


def test_stabiliser_settings_are_checked():
    with pytest.raises(ValueError, match="label_smoothing"):
        LatentMultiAgentAIRL(label_smoothing=0.7)
    with pytest.raises(ValueError, match="kl_free_bits"):
        LatentMultiAgentAIRL(kl_free_bits=-1.0)
    with pytest.raises(ValueError, match="gradient_penalty_generated"):
        LatentMultiAgentAIRL(gradient_penalty_generated=-1.0)
    with pytest.raises(ValueError, match="reward_bound"):
        LatentMultiAgentAIRL(reward_bound=-1.0)
