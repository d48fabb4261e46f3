"""Latent MA-AIRL pieces: the permutation-invariant encoder, the traffic statistics against hand
computations, style recovery, and a tiny Algorithm 1 run."""

import math

import lightning.pytorch as pl
import pytest
import torch

from lightning_modules.components.social_encoder import SocialEncoder
from lightning_modules.latent_ma_airl import LatentMultiAgentAIRL
from lightning_modules.metrics.style_recovery import style_r2
from lightning_modules.metrics.traffic import collisions, headways, lane_index, off_road

MARKINGS = torch.tensor([0.0, 4.0, 8.0, 12.0])


def random_scene(n=6, t=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    state = torch.stack(
        [
            torch.rand(t, n, generator=g) * 300,
            torch.rand(t, n, generator=g) * 12,
            25 + torch.randn(t, n, generator=g),
            0.3 * torch.randn(t, n, generator=g),
        ],
        -1,
    )
    size = torch.stack(
        [4 + torch.rand(n, generator=g), 1.8 + 0.2 * torch.rand(n, generator=g)], -1
    ).expand(t, n, 2)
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
    permuted = encoder(
        state[:, perm], state[:, perm], alive[:, perm], size[:, perm], size[:, perm], context
    )
    # each agent's encoding follows it
    torch.testing.assert_close(permuted, out[:, perm], atol=1e-5, rtol=1e-5)
    moved = state.clone()
    moved[:, 5] = torch.tensor([1e4, 1e4, 1e4, 1e4])  # the masked agent's state is irrelevant
    again = encoder(moved, moved, alive, size, size, context)
    torch.testing.assert_close(again[:, :5], out[:, :5])
    alone = torch.zeros(3, 6, dtype=torch.bool)
    alone[:, 0] = True
    solo = encoder(state, state, alone, size, size, context)
    # nobody else: empty social embedding
    assert torch.isfinite(solo).all() and (solo[:, 0, :16] == 0).all()


@pytest.mark.parametrize("neighbours", [None, 3])
def test_recomputed_encodings_have_the_same_values_and_gradients(neighbours):
    torch.manual_seed(0)
    kept = SocialEncoder(context_dim=4, hidden=16, neighbours=neighbours)
    recomputed = SocialEncoder(context_dim=4, hidden=16, neighbours=neighbours, recompute=True)
    recomputed.load_state_dict(kept.state_dict())
    state, size = random_scene()
    alive = torch.ones(3, 6, dtype=torch.bool)
    context = MARKINGS.expand(3, 4)
    grads = []
    for encoder in (kept, recomputed):
        x = state.clone().requires_grad_()
        out = encoder(x, x, alive, size, size, context)
        (out * torch.linspace(-1, 1, out.shape[-1])).sum().backward()
        grads.append((out.detach(), x.grad, [p.grad.clone() for p in encoder.parameters()]))
    torch.testing.assert_close(grads[0][0], grads[1][0])
    torch.testing.assert_close(grads[0][1], grads[1][1])
    for a, b in zip(grads[0][2], grads[1][2]):
        torch.testing.assert_close(a, b)


@pytest.mark.parametrize("radius", [None, 60.0])
def test_the_k_nearest_encoder_equals_the_dense_one_on_a_scene_of_the_k_nearest(radius):
    torch.manual_seed(0)
    state, size = random_scene(n=12, t=2, seed=3)
    alive = torch.ones(2, 12, dtype=torch.bool)
    alive[:, 7] = False
    context = MARKINGS.expand(2, 4)
    dense = SocialEncoder(context_dim=4, hidden=16)
    near = SocialEncoder(context_dim=4, hidden=16, neighbours=4, radius=radius)
    near.load_state_dict(dense.state_dict())
    out = near(state, state, alive, size, size, context)
    for t in range(2):
        for i in (0, 5, 11):
            distance = (state[t, :, :2] - state[t, i, :2]).norm(dim=-1)
            candidates = alive[t].clone()
            candidates[i] = False
            if radius is not None:
                candidates &= distance <= radius
            order = distance.masked_fill(~candidates, float("inf")).argsort()
            keep = [int(j) for j in order[:4] if candidates[j]]
            only = torch.zeros(12, dtype=torch.bool)
            only[[i, *keep]] = True
            reference = dense(state[t], state[t], only, size[t], size[t], context[t])
            torch.testing.assert_close(out[t, i], reference[i], atol=1e-5, rtol=1e-5)
    # k = every other agent: the dense encoder
    every = SocialEncoder(context_dim=4, hidden=16, neighbours=11)
    every.load_state_dict(dense.state_dict())
    torch.testing.assert_close(
        every(state, state, alive, size, size, context),
        dense(state, state, alive, size, size, context),
    )


def test_headways_ttc_collisions_and_off_road_match_hand_computed_values():
    # three cars in lane 1 (y = 6) at x = 0, 30, 100 (length 4), one car in lane 0 at x = 10
    state = torch.tensor(
        [
            [0.0, 6.0, 30.0, 0.0],
            [30.0, 6.0, 25.0, 0.0],
            [100.0, 6.0, 35.0, 0.0],
            [10.0, 2.0, 20.0, 0.0],
        ]
    )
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
    assert lane_index(torch.tensor([-1.0, 1.0, 5.0, 11.0, 13.0]), MARKINGS).tolist() == [
        -1,
        0,
        1,
        2,
        3,
    ]
    boxes = torch.tensor([[0.0, 6.0, 0, 0], [3.0, 6.5, 0, 0], [20.0, 6.0, 0, 0]])
    size = torch.tensor([[4.0, 2.0]] * 3)
    assert collisions(boxes, torch.ones(3, dtype=torch.bool), size).tolist() == [True, True, False]
    assert off_road(torch.tensor([[0.0, -0.5, 0, 0], [0.0, 6.0, 0, 0]]), MARKINGS).tolist() == [
        True,
        False,
    ]


def test_style_r2_is_one_for_a_linear_code_and_near_zero_for_noise():
    g = torch.Generator().manual_seed(0)
    z = torch.randn(500, 3, generator=g)
    style = torch.stack([2 * z[:, 0] - z[:, 2] + 1, torch.randn(500, generator=g)], -1)
    r2 = style_r2(z, style)
    assert r2[0] == pytest.approx(1.0, abs=1e-6) and abs(float(r2[1])) < 0.02


@pytest.fixture(scope="module")
def tiny_traffic(tmp_path_factory):
    from datamodules.traffic import TrafficDataModule

    dm = TrafficDataModule(
        recordings=3,
        duration=12.0,
        section_length=200.0,
        flow=1.0,
        steps=6,
        frame_step=5,
        scene_stride=2,
        batch_size=4,
        cache_dir=str(tmp_path_factory.mktemp("traffic")),
    )
    dm.prepare_data()
    dm.setup()
    return dm


def test_rollout_moves_only_the_generated_agents_and_follows_the_transition(tiny_traffic):
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=16)
    model.adopt_action_statistics(tiny_traffic)
    batch = next(iter(tiny_traffic.train_dataloader()))
    states, actions, _ = model.rollout(batch, model.prior_sample(batch), sample=False)
    ego = batch["train"]
    others = ~ego[:, None, :].expand_as(batch["alive"]) & batch["alive"]
    # held at their expert states
    torch.testing.assert_close(states[others], batch["state"][others])
    step = states[:, 1:] - states[:, :-1]
    e = ego[:, None, :].expand(-1, step.shape[1], -1)
    # the normalised action, de-normalised
    physical = model.action_mean + actions * model.action_std
    torch.testing.assert_close(step[e], physical[e])  # s_t+1 = s_t + a_t (section 6.1)
    assert states.requires_grad  # differentiable rollouts


def test_a_tiny_algorithm_1_run_trains_both_players(tiny_traffic):
    """On one batch, 25 iterations: D ranks the expert above the generated trajectories on average,
    and the generator (adversarial + reconstruction) moves towards the expert."""
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=16, lr=3e-3, disc_lr=3e-3)
    model.adopt_action_statistics(tiny_traffic)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    optimizers = model.configure_optimizers()
    history = []
    for _ in range(25):
        out = model.update(batch, optimizers)
        history.append(
            {
                k: float(out[k].detach())
                for k in ("loss_d", "d_expert", "d_generated", "reconstruction_m")
            }
        )
    assert all(math.isfinite(v) for h in history for v in h.values())
    assert sum(h["d_expert"] - h["d_generated"] for h in history) > 0  # D tells them apart
    early = sum(h["reconstruction_m"] for h in history[:5]) / 5
    late = sum(h["reconstruction_m"] for h in history[-5:]) / 5
    assert late < early  # tau_hat_E comes closer to tau_E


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
    # the recorded expert: no draw
    plain = LatentMultiAgentAIRL(latent_dim=2, hidden=16, expert_noise=False)
    plain.adopt_action_statistics(tiny_traffic)
    smooth = LatentMultiAgentAIRL(latent_dim=2, hidden=16, label_smoothing=0.2, expert_noise=False)
    smooth.load_state_dict(plain.state_dict())
    with torch.no_grad():
        gen = plain.generate(batch)
        logits = plain.discriminator_logits(
            batch["state"], plain.expert_actions(batch), batch, gen["z_e"]
        )
        difference = (
            smooth.discriminator_loss(batch, gen)["loss_d"]
            - plain.discriminator_loss(batch, gen)["loss_d"]
        )
    assert float(difference) == pytest.approx(
        0.2 * float(plain.masked_mean(logits, batch["train"])), rel=1e-4, abs=1e-6
    )


@pytest.mark.parametrize("where", ["expert", "generated"])
def test_r1_and_r2_penalties_are_the_squared_reward_gradient_and_train_the_reward(
    tiny_traffic, where
):
    torch.manual_seed(0)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    key = "gradient_penalty" if where == "expert" else "gradient_penalty_generated"
    other = "gradient_penalty_generated" if where == "expert" else "gradient_penalty"
    model = LatentMultiAgentAIRL(latent_dim=0, hidden=16, expert_noise=False, **{key: 10.0})
    model.adopt_action_statistics(tiny_traffic)
    gen = model.generate(batch)
    out = model.discriminator_loss(batch, gen)
    assert other not in out  # each penalty only where it is turned on
    states = (batch["state"] if where == "expert" else gen["tau"]).detach().requires_grad_(True)
    reward = model.reward(model.encodings(model.reward.encoder, states, batch), None)
    ego = batch["train"][:, None, :].expand_as(reward)
    (grad,) = torch.autograd.grad(reward[ego].sum(), states)
    by_hand = model.masked_mean(grad.square().sum(-1), batch["train"])
    assert (
        float(out[key].detach()) == pytest.approx(float(by_hand), rel=1e-5) and float(by_hand) > 0
    )
    penalty_grads = torch.autograd.grad(
        out[key], list(model.reward.head.parameters()), allow_unused=True
    )
    # the penalty reaches the reward
    assert any(g is not None and g.abs().sum() > 0 for g in penalty_grads)
    with torch.no_grad():
        assert key not in model.discriminator_loss(batch, gen)  # validation: no double backward


def test_free_bits_stop_the_kl_pushing_q_below_lambda(tiny_traffic):
    """Below lambda nats per dimension L_Q is constant (no gradient to q); above, it is the KL."""
    torch.manual_seed(0)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    for free_bits, expect_gradient in ((0.0, True), (50.0, False)):
        model = LatentMultiAgentAIRL(latent_dim=2, hidden=16, kl_free_bits=free_bits)
        model.adopt_action_statistics(tiny_traffic)
        out = model.generator_loss(batch, model.generate(batch))
        assert float(out["loss_q"]) == pytest.approx(
            max(float(out["kl"]), 2 * free_bits) if free_bits else float(out["kl"]), rel=1e-5
        )
        grads = torch.autograd.grad(
            out["loss_q"], list(model.inference.parameters()), allow_unused=True
        )
        moved = any(g is not None and g.abs().sum() > 0 for g in grads)
        assert moved == expect_gradient


def test_reward_bound_squashes_the_reward_to_b_tanh_of_the_raw_reward(tiny_traffic):
    torch.manual_seed(0)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    model = LatentMultiAgentAIRL(latent_dim=0, hidden=16, reward_bound=2.0)
    model.adopt_action_statistics(tiny_traffic)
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
    model.adopt_action_statistics(tiny_traffic)
    optimizers = model.configure_optimizers()
    moved = []
    for _ in range(4):
        reward_before = [p.detach().clone() for p in model.reward.parameters()]
        policy_before = [p.detach().clone() for p in model.policy.parameters()]
        out = model.update(batch, optimizers)
        moved.append(
            any(not torch.equal(a, p) for a, p in zip(reward_before, model.reward.parameters()))
        )
        # G: every time
        assert any(not torch.equal(a, p) for a, p in zip(policy_before, model.policy.parameters()))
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


@pytest.mark.parametrize("learn", [False, True])
def test_the_discriminators_pi_is_the_density_the_rollouts_sample_from(tiny_traffic, learn):
    """One Gaussian in both places (eq. 11): the first rollout step's actions, drawn many times from
    the same state and z, have the policy's mean and the std inside log pi; log pi is that
    Gaussian's log density; and the adversarial term's gradient reaches the policy mean."""
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=16, policy_std=0.3, learn_policy_std=learn)
    model.adopt_action_statistics(tiny_traffic)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    ego = batch["train"]
    z = model.prior_sample(batch)
    with torch.no_grad():
        # [S, B, N, 4]
        first = torch.stack([model.rollout(batch, z, sample=True)[1][:, 0] for _ in range(300)])
        mean = model.rollout(batch, z, sample=False)[1][:, 0]
    draws = first[:, ego]  # [S, agents, 4]
    torch.testing.assert_close(draws.mean(0), mean[ego], atol=0.3 * 4 / 300**0.5, rtol=0)
    assert draws.std(0).mean() == pytest.approx(0.3, rel=0.06)  # the std D uses, not another one
    states, actions, drawn_log_pi = model.rollout(batch, z, sample=True)
    # [B, T-1, N], the policy run again on the states
    log_pi = model.log_policy(states, actions, batch, z)
    # the rollout's own log pi is the same
    torch.testing.assert_close(drawn_log_pi, log_pi, atol=1e-4, rtol=1e-5)
    teacher = model.policy.sequence(model.encodings(model.policy.encoder, states, batch)[:, :-1], z)
    expected = (
        torch.distributions.Normal(teacher, torch.full_like(teacher, 0.3)).log_prob(actions).sum(-1)
    )
    torch.testing.assert_close(log_pi, expected)
    out = model.generator_loss(batch, model.generate(batch))
    head_bias = model.policy.head[-1].bias
    wrt = [head_bias, model.log_policy_std] if learn else [head_bias]
    grads = torch.autograd.grad(out["adversarial"], wrt)
    assert float(grads[0].abs().sum()) > 0  # reaches the policy mean
    assert model.log_policy_std.requires_grad == learn
    if learn:
        assert float(grads[1].abs().sum()) > 0  # and a learned std


def test_actions_are_centred_and_scaled_by_the_experts_statistics(tiny_traffic):
    model = LatentMultiAgentAIRL(latent_dim=0, hidden=16)
    model.adopt_action_statistics(tiny_traffic)
    seen = []
    for batch in tiny_traffic.train_dataloader():
        normalised = model.expert_actions(batch)
        ego = batch["train"][:, None, :].expand(-1, normalised.shape[1], -1)
        both = batch["alive"][:, 1:] & batch["alive"][:, :-1] & ego
        # exact inverse
        torch.testing.assert_close(model.physical(normalised)[both], batch["action"][both])
        seen.append(normalised[both])
    seen = torch.cat(seen)
    assert seen.mean(0).abs().max() < 0.5  # centred: dx alone sat about 6 std off before
    assert 0.5 < float(seen.std(0).mean()) < 2.0  # and in units of the expert's std


def test_the_papers_reconstruction_is_the_trajectory_norm(tiny_traffic):
    model = LatentMultiAgentAIRL(latent_dim=0, hidden=16)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    shifted = batch["state"] + torch.tensor([1.0, 0.0, 0.0, 0.0])  # every step 1 m ahead
    steps = batch["state"].shape[1]
    # ||(1,..,1)||
    assert float(model.reconstruction_term(shifted, batch)) == pytest.approx(steps**0.5, rel=1e-5)
    mean_position = LatentMultiAgentAIRL(latent_dim=0, hidden=16, reconstruction="mean_position")
    # 1 m / 10
    assert float(mean_position.reconstruction_term(shifted, batch)) == pytest.approx(0.1, rel=1e-5)


def test_behaviour_cloning_warm_start_steps_the_policy_not_the_reward(tiny_traffic):
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=16, bc_warmup_steps=2)
    model.adopt_action_statistics(tiny_traffic)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    optimizers = model.configure_optimizers()
    reward = [p.detach().clone() for p in model.reward.parameters()]
    nll = [float(model.update(batch, optimizers)["bc_nll"]) for _ in range(2)]
    assert all(torch.equal(a, p) for a, p in zip(reward, model.reward.parameters()))  # D untouched
    assert nll[1] < nll[0]  # cloning the expert's actions
    assert "loss_d" in model.update(batch, optimizers)  # then Algorithm 1


class OraclePolicy(torch.nn.Module):
    """A generator whose mean action is the expert's own (normalised) action at every step."""

    def __init__(self, encoder) -> None:
        super().__init__()
        self.encoder = encoder
        self.actions = None  # [B, T-1, N, 4], set per batch

    def step(self, encoding, z, memory=None):
        t = 0 if memory is None else memory
        return self.actions[:, t], t + 1

    def sequence(self, encodings, z):
        return self.actions[:, : encodings.shape[1]]


def oracle_discriminator(dm, expert_noise: bool, iterations: int = 120) -> tuple[float, float]:
    """Train D alone against the oracle generator (expert actions + the generator's noise) on the
    training scenes; mean D(expert), D(oracle) on the held-out (validation and test) scenes."""
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(
        latent_dim=0, hidden=16, policy_std=0.1, disc_lr=3e-3, expert_noise=expert_noise
    )
    model.adopt_action_statistics(dm)
    model.policy = OraclePolicy(model.policy.encoder)
    opt = torch.optim.Adam(model.reward.parameters(), lr=3e-3)
    train = [b for b in dm.train_dataloader() if b["train"].any()]
    for i in range(iterations):
        batch = train[i % len(train)]
        model.policy.actions = model.expert_actions(batch)
        out = model.discriminator_loss(batch, model.generate(batch))
        opt.zero_grad()
        out["loss_d"].backward()
        opt.step()
    held = [
        b
        for loader in (dm.val_dataloader(), dm.test_dataloader())
        for b in loader
        if b["train"].any()
    ]
    scores = []
    with torch.no_grad():
        for batch in held:
            model.policy.actions = model.expert_actions(batch)
            out = model.discriminator_loss(batch, model.generate(batch))
            scores.append((float(out["d_expert"]), float(out["d_generated"])))
    return sum(s[0] for s in scores) / len(scores), sum(s[1] for s in scores) / len(scores)


def test_an_oracle_generator_leaves_a_trained_discriminator_unable_to_separate(tiny_traffic):
    d_expert, d_oracle = oracle_discriminator(tiny_traffic, expert_noise=True)
    assert abs(d_expert - d_oracle) < 0.05, (d_expert, d_oracle)
    # L_D weighs one expert set against two generated ones (eqs. 12-14): on indistinguishable sets
    # its optimum is D = 1/3 everywhere, not 1/2
    assert abs(d_expert - 1 / 3) < 0.1 and abs(d_oracle - 1 / 3) < 0.1, (d_expert, d_oracle)
    # without instance noise the noise-free expert sits at the mode of pi and is ranked below the oracle
    d_expert, d_oracle = oracle_discriminator(tiny_traffic, expert_noise=False)
    assert d_oracle - d_expert > 0.15, (d_expert, d_oracle)


def test_the_lane_contrast_is_positive_for_a_reward_that_peaks_on_lane_centres(tiny_traffic):
    from lightning_modules.plots.traffic import reward_lane_contrast

    model = LatentMultiAgentAIRL(latent_dim=0, hidden=16)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    markings = batch["context"][0]
    centres = (markings[1:] + markings[:-1]) / 2

    def lane_reward(states, sub, z):  # -(distance of the next y to the nearest lane centre)
        y = states[:, 1:, :, 1:2]
        return -(y - centres).abs().min(-1).values

    model.reward_of = lane_reward
    lane_width = float(markings[1] - markings[0])
    scene = int(torch.nonzero(batch["train"].any(-1))[0, 0])
    # 0 on centres, -w/2 on markings
    assert reward_lane_contrast(model, batch, scene) == pytest.approx(lane_width / 2)
    model.reward_of = lambda states, sub, z: -lane_reward(states, sub, z)
    assert reward_lane_contrast(model, batch, scene) == pytest.approx(-lane_width / 2)


def quiet_trainer(root) -> pl.Trainer:
    """A Trainer for ``trainer.test`` in the tests: no logger, checkpoints, bars or summary."""
    return pl.Trainer(
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=root,
    )


def test_trainer_test_returns_the_table_1_metrics_under_names_without_k(tiny_traffic, tmp_path):
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=16, eval_samples=3)
    model.adopt_action_statistics(tiny_traffic)
    trainer = quiet_trainer(tmp_path)
    (results,) = trainer.test(model, datamodule=tiny_traffic)
    for key in (
        "test/ade_min",
        "test/fde_min",
        "test/expert_speed_min",
        "test/style_r2_desired_speed",
        "test/style_r2_trajectory_desired_speed",
        "test/style_r2_initial_desired_speed",
    ):
        assert key in results and math.isfinite(results[key]), key
    assert "test/lane_change_auc" in results and "test/lane_change_auc_initial" in results
    assert 0 <= results["test/lane_change_rate_posterior"] <= 1
    assert not any(k.endswith("min3") for k in results)
    assert (tmp_path / "figures" / "traffic_rollouts.png").is_file()


def test_the_test_reports_what_each_class_of_z_does(tiny_traffic, tmp_path):
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=1, hidden=16, eval_samples=2, discrete_classes=3)
    model.adopt_action_statistics(tiny_traffic)
    trainer = quiet_trainer(tmp_path)
    (results,) = trainer.test(model, datamodule=tiny_traffic)
    assert results["test/class0_prior"] == pytest.approx(1 / 3)  # uniform
    # q's likeliest class and the recorded lane changes, driver by driver, by hand
    model.eval()
    with torch.no_grad():
        batches = [b for b in tiny_traffic.test_dataloader() if b["train"].any()]
        chosen = torch.cat([model.infer(b).logits.argmax(-1)[b["train"]] for b in batches])
    changed = torch.cat([b["lane_change"][b["train"]] for b in batches]).float()
    assert chosen.unique().numel() >= 2  # the check below can tell the classes apart
    for c in range(3):
        mine = chosen == c
        assert results[f"test/class{c}_share"] == pytest.approx(float(mine.float().mean()))
        if mine.any():
            rate = results[f"test/expert_lane_change_rate_class{c}"]
            assert rate == pytest.approx(float(changed[mine].mean()))
    for c in range(3):
        assert 0 <= results[f"test/lane_change_rate_class{c}"] <= 1
    assert (tmp_path / "figures" / "traffic_rollouts_by_class.png").is_file()


def test_a_checkpoint_of_an_earlier_version_loads(tmp_path):
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=16)
    model.action_std.copy_(torch.tensor([0.7, 0.2, 0.2, 0.4]))
    state = dict(model.state_dict())
    state["action_scale"] = state.pop("action_std")
    del state["style_mean"], state["style_std"]  # written before the oracle latent existed
    del state["prior_logits"]  # and before z had a categorical part
    checkpoint = {"state_dict": state}
    fresh = LatentMultiAgentAIRL(latent_dim=2, hidden=16)
    fresh.on_load_checkpoint(checkpoint)
    fresh.load_state_dict(checkpoint["state_dict"])
    torch.testing.assert_close(fresh.action_std, torch.tensor([0.7, 0.2, 0.2, 0.4]))


def hand_scene():
    """One scene, two steps: agent 0 (trained) with agent 1 12 m ahead in its lane; agent 2
    (trained) alone in the next lane. Lane markings at y = 0, 4, 8."""
    state = torch.tensor(
        [
            [[0.0, 2.0, 20.0, 0.0], [12.0, 2.1, 18.0, 0.0], [5.0, 6.0, 20.0, 0.0]],
            [[4.0, 2.0, 20.0, 0.0], [15.6, 2.1, 18.0, 0.0], [9.0, 6.0, 20.0, 0.0]],
        ]
    )[None]
    return {
        "state": state,
        "alive": torch.ones(1, 2, 3, dtype=torch.bool),
        "train": torch.tensor([[True, False, True]]),
        "context": torch.tensor([[0.0, 4.0, 8.0]]),
        "size": torch.tensor([[[4.5, 2.0], [5.0, 2.0], [4.0, 2.0]]]),
    }


def test_close_leaders_are_the_nearest_vehicle_ahead_in_the_lane():
    from lightning_modules.plots.traffic import close_leaders

    batch = hand_scene()
    assert close_leaders(batch, 0) == [(0, 1)]
    assert close_leaders(batch, 0, within=10.0) == []  # 12 m ahead is not within 10 m


def test_the_leader_contrast_is_the_rewards_drop_from_behind_to_in_front_of_the_leader():
    from lightning_modules.plots.traffic import reward_leader_contrast

    model = LatentMultiAgentAIRL(latent_dim=0, hidden=16)
    model.reward_of = lambda states, sub, z: -states[:, 1:, :, 0]  # r = -(next x)
    # behind: 15.6 - 5.0 - 1; in front: 15.6 + 4.5 + 1; r_behind - r_front = 5.0 + 4.5 + 2
    assert reward_leader_contrast(model, hand_scene(), 0) == pytest.approx(11.5)
    model.reward_of = lambda states, sub, z: states[:, 1:, :, 0]
    assert reward_leader_contrast(model, hand_scene(), 0) == pytest.approx(-11.5)
    alone = hand_scene()
    alone["train"] = torch.tensor([[False, False, True]])
    assert reward_leader_contrast(model, alone, 0) is None


def test_lane_change_statistics_of_k_futures_match_a_hand_count():
    model = LatentMultiAgentAIRL(latent_dim=0, hidden=16)
    batch = hand_scene()
    futures = batch["state"].unsqueeze(0).repeat(2, 1, 1, 1, 1)  # [K=2, B, T, N, 4]
    futures[0, 0, 1, 0, 1] = 6.0  # future 0: agent 0 ends in the next lane; future 1 keeps it
    stats = model.emergent(futures, batch)
    # trained agents 0 and 2 in both futures: only agent 0 in future 0 changed lane
    assert sorted(stats["lane_change"].tolist()) == [0.0, 0.0, 0.0, 1.0]
    assert stats["lane_change_modes"].tolist() == [1.0, 0.0]  # agent 0 has both modes, agent 2 not
    assert "lane_change_modes" not in model.emergent(futures[:1], batch)  # one future: no modes


def test_the_oracle_latent_is_the_standardised_true_style(tiny_traffic):
    import numpy as np

    model = LatentMultiAgentAIRL(latent_dim=4, hidden=16, latent_source="oracle")
    model.adopt_action_statistics(tiny_traffic)
    styles = np.concatenate([s.style[s.train] for s in tiny_traffic.scenes["train"]])
    torch.testing.assert_close(model.style_mean, torch.from_numpy(styles.mean(0)).float())
    torch.testing.assert_close(model.style_std, torch.from_numpy(styles.std(0)).float())
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    z = model.expert_latent(batch, model.infer(batch))
    ego = batch["train"]
    expected = (batch["style"][ego] - model.style_mean) / model.style_std
    torch.testing.assert_close(z[ego], expected)
    torch.testing.assert_close(model.posterior_latent(batch), z)
    with pytest.raises(ValueError, match="latent_source=oracle.*latent_dim=2"):
        LatentMultiAgentAIRL(latent_dim=2, latent_source="oracle").adopt_action_statistics(
            tiny_traffic
        )


def test_trajectory_features_summarise_each_agents_alive_steps_and_initial_features_its_first_state():
    from lightning_modules.metrics.style_recovery import initial_features, trajectory_features

    states = torch.zeros(1, 4, 2, 4)
    states[0, :, 0, 2] = torch.tensor([20.0, 21.0, 23.0, 22.0])  # vx of agent 0
    states[0, :, 0, 3] = torch.tensor([0.0, -1.0, 1.0, 0.0])  # vy
    states[0, :, 0, 1] = torch.tensor([2.0, 2.5, 3.0, 6.0])  # y
    states[0, :, 1, 2] = torch.tensor([9.0, 30.0, 31.0, 9.0])  # agent 1, alive at t = 1, 2 only
    alive = torch.tensor([[[True, False], [True, True], [True, True], [True, False]]])
    f = trajectory_features(states, alive)
    assert f[0, 0].tolist() == pytest.approx([21.5, 2.0, 23.0, 20.0, 0.5, 4.0])
    assert f[0, 1, :4].tolist() == pytest.approx([30.5, 1.0, 31.0, 30.0])
    assert torch.isnan(trajectory_features(states, torch.zeros_like(alive))).all()
    assert initial_features(states)[0, 0].tolist() == [20.0, 0.0]


def test_inference_from_states_and_actions_reads_the_normalised_actions(tiny_traffic):
    torch.manual_seed(0)
    batch = next(iter(tiny_traffic.train_dataloader()))
    states_only = LatentMultiAgentAIRL(latent_dim=2, hidden=16)
    with_actions = LatentMultiAgentAIRL(latent_dim=2, hidden=16, inference_input="states_actions")
    e = states_only.inference.encoder.out_dim
    assert states_only.inference.lstm.input_size == e
    assert with_actions.inference.lstm.input_size == e + 4
    with_actions.adopt_action_statistics(tiny_traffic)
    action = batch["action"].clone().requires_grad_(True)
    q = with_actions.infer({**batch, "action": action})
    q.loc[batch["train"]].sum().backward()
    alive = batch["alive"][:, 1:] & batch["alive"][:, :-1]
    grad = action.grad.abs().sum(-1)
    # q reads every alive step's action, and nothing where the agent is not alive (null action)
    assert (grad[alive & batch["train"][:, None, :]] > 0).float().mean() > 0.9
    assert (grad[~alive] == 0).all()
    assert q.loc.shape == (*batch["train"].shape, 2)


def test_linear_auc_is_one_for_a_separating_feature_and_half_for_noise():
    from lightning_modules.metrics.style_recovery import linear_auc

    g = torch.Generator().manual_seed(0)
    label = torch.arange(2000) % 2
    separating = torch.stack([label * 2.0 - 1 + 0.1 * torch.randn(2000, generator=g)], -1)
    noise = torch.randn(2000, 4, generator=g)
    assert float(linear_auc(separating, label)) == pytest.approx(1.0)
    # held-out scoring: four noise features do not separate (in-sample they would look better)
    assert abs(float(linear_auc(noise, label)) - 0.5) < 0.05
    assert math.isnan(float(linear_auc(noise, torch.zeros(2000))))  # one class only


def test_the_manoeuvre_oracle_is_the_lanes_moved_and_the_crossing_time():
    model = LatentMultiAgentAIRL(latent_dim=3, hidden=16, latent_source="manoeuvre")
    t, n = 5, 3
    state = torch.zeros(1, t, n, 4)
    state[0, :, 0, 1] = torch.tensor(
        [2.0, 2.5, 3.5, 4.5, 6.0]
    )  # lane 0 -> 1, crosses y = 4 at t = 3
    state[0, :, 1, 1] = torch.tensor([10.0, 10.0, 9.0, 7.0, 6.0])  # lane 2 -> 1 at t = 3
    state[0, :, 2, 1] = 6.0  # keeps lane 1
    alive = torch.ones(1, t, n, dtype=torch.bool)
    alive[0, 4, 1] = False  # agent 1 gone at the last step: its last alive step counts
    state[0, 4, 1, 1] = 1e4  # (a null state far from the road)
    batch = {"state": state, "alive": alive, "context": torch.tensor([[0.0, 4.0, 8.0, 12.0]])}
    z = model.manoeuvre_latent(batch)
    assert z.shape == (1, 3, 3)
    assert z[0, :, 0].tolist() == [1.0, -1.0, 0.0]
    # crossing at t = 3 of T - 1 = 4: 2 * 3 / 4 - 1 = 0.5; a lane keeper: 1
    assert z[0, :, 1].tolist() == [0.5, 0.5, 1.0]
    assert z[0, :, 2].abs().sum() == 0
    torch.testing.assert_close(model.expert_latent(batch, None), z)
    torch.testing.assert_close(model.posterior_latent(batch), z)
    with pytest.raises(ValueError, match="latent_source=manoeuvre.*latent_dim >= 2"):
        LatentMultiAgentAIRL(latent_dim=1, latent_source="manoeuvre")


def test_the_warm_start_objective_is_the_trajectory_elbo(tiny_traffic):
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=16, bc_warmup_steps=1)
    model.adopt_action_statistics(tiny_traffic)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    out = model.behaviour_cloning_loss(batch)
    ego = batch["train"]
    steps = (batch["alive"][:, 1:] & batch["alive"][:, :-1] & ego[:, None]).sum()
    # the sum over each agent's steps, averaged over agents = per-step mean x steps per agent
    expected = out["bc_nll"] * steps / ego.sum()
    torch.testing.assert_close(out["loss_g"], expected)
    assert steps > ego.sum()  # more than one step per agent: the two differ


def test_bc_weight_adds_the_teacher_forced_likelihood_to_l_g_and_reaches_q(tiny_traffic):
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=16, bc_weight=0.5)
    model.adopt_action_statistics(tiny_traffic)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    gen = model.generate(batch)
    with_bc = model.generator_loss(batch, gen)
    model.hparams.bc_weight = 0.0
    without = model.generator_loss(batch, gen)
    trajectory_nll, per_step = model.cloning_nll(batch, gen["z_e"])
    torch.testing.assert_close(with_bc["loss_g"] - without["loss_g"], 0.5 * trajectory_nll)
    torch.testing.assert_close(with_bc["bc_nll"], per_step)
    assert "bc_nll" not in without
    q_params = list(model.inference.parameters())
    grads = torch.autograd.grad(trajectory_nll, q_params, allow_unused=True)
    assert any(g is not None and g.abs().sum() > 0 for g in grads)  # through z_E's rsample
    with pytest.raises(ValueError, match="bc_weight"):
        LatentMultiAgentAIRL(bc_weight=-1.0)


def test_the_policy_density_probe_separates_the_log_pi_gap_from_the_reward(tiny_traffic):
    """scripts/policy_density_probe.py: the generator's draws score the Gaussian's own entropy
    term, and a policy whose mean is the expert's action leaves the expert's replay the same."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from policy_density_probe import measure

    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=16, policy_std=0.2)
    model.adopt_action_statistics(tiny_traffic)
    floor = 4 * (math.log(0.2) + 0.5 * math.log(2 * math.pi) + 0.5)
    untrained = measure(model, tiny_traffic.test_dataloader())
    assert untrained["nll_of_a_draw_nats"] == pytest.approx(floor, abs=0.01)
    assert untrained["nll_generated_nats"] == pytest.approx(floor, abs=0.3)  # 4-D, noise only
    # an untrained mean misses the expert's normalised actions by more than sigma
    assert untrained["nll_expert_nats"] > floor + 5
    assert min(untrained["rms_error_sigmas_per_axis"]) > 1

    # the expert's own action as the teacher-forced mean: no error, and the replay's noise only
    def expert_mean(batch):
        return lambda encodings, z: model.expert_actions(batch)[:, : encodings.shape[1]]

    loader = list(tiny_traffic.test_dataloader())
    sequence = model.policy.sequence
    rms, nll = [], []
    for batch in loader:
        if batch["train"].any():
            model.policy.sequence = expert_mean(batch)
            out = measure(model, [batch])
            rms.append(max(out["rms_error_sigmas_per_axis"]))
            nll.append(out["nll_expert_nats"])
    model.policy.sequence = sequence
    assert max(rms) < 1e-4
    assert sum(nll) / len(nll) == pytest.approx(floor, abs=0.3)


def test_a_categorical_part_of_z_reaches_pi_r_and_q_and_its_learned_prior_follows_q(tiny_traffic):
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(
        latent_dim=2, hidden=16, discrete_classes=3, discrete_prior="learned", kl_free_bits=0.5
    )
    model.adopt_action_statistics(tiny_traffic)
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    z = model.prior_sample(batch)
    assert z.shape == (*batch["train"].shape, 5)
    assert (z[..., 2:].sum(-1) == 1).all()  # one-hot class beside the Gaussian part
    q = model.infer(batch)
    ego = batch["train"]
    out = model.latent_loss(q, ego)
    by_hand = q.kl_terms(model.prior_logits)[ego].mean(0)
    torch.testing.assert_close(out["kl"], by_hand.sum())
    torch.testing.assert_close(out["kl_discrete"], by_hand[-1])
    # free bits per dimension; p(c)'s own term adds a gradient, not a value
    torch.testing.assert_close(out["loss_q"], by_hand.clamp(min=0.5).sum())
    # pi's action depends on the class: swapping it changes the rollout
    swapped = z.clone()
    swapped[..., 2:] = swapped[..., 2:].roll(1, -1)
    a = model.rollout(batch, z, sample=False)[1]
    b = model.rollout(batch, swapped, sample=False)[1]
    alive = batch["alive"][:, :-1] & ego[:, None]
    assert (a[alive] - b[alive]).abs().max() > 0
    # the learned prior is trained with q, towards q's mean class probabilities, even while
    # the categorical KL is below the free bits (0.5 nats)
    assert by_hand[-1] < 0.5
    optimizers = model.configure_optimizers()
    assert any(p is model.prior_logits for g in optimizers[2].param_groups for p in g["params"])
    target = q.probs[ego].mean(0).detach()
    gap = (model.prior_logits.softmax(-1) - target).abs().sum()
    for _ in range(50):
        optimizers[2].zero_grad()
        model.latent_loss(model.infer(batch), ego)["loss_q"].backward()
        optimizers[2].step()
    assert (model.prior_logits.softmax(-1) - target).abs().sum() < gap


def test_a_uniform_class_prior_stays_fixed_and_bad_settings_are_refused(tiny_traffic):
    model = LatentMultiAgentAIRL(latent_dim=0, hidden=16, discrete_classes=3)
    assert model.latent and model.inference is not None
    assert model.learned_prior == [] and not model.prior_logits.requires_grad
    assert model.policy.latent_dim == model.reward.latent_dim == 3  # pi and r see the one-hot
    batch = next(iter(b for b in tiny_traffic.train_dataloader() if b["train"].any()))
    model.adopt_action_statistics(tiny_traffic)
    assert model.posterior_latent(batch).shape == (*batch["train"].shape, 3)
    with pytest.raises(ValueError, match="discrete_classes"):
        LatentMultiAgentAIRL(discrete_classes=1)
    with pytest.raises(ValueError, match="latent_source"):
        LatentMultiAgentAIRL(discrete_classes=3, latent_source="oracle")
    with pytest.raises(ValueError, match="discrete_prior"):
        LatentMultiAgentAIRL(discrete_prior="learned")
