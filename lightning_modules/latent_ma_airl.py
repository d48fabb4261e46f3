"""Latent multi-agent AIRL for birth-death Markov games (paper "Multi-agent Adversarial Inverse
Reinforcement Learning with Latent Variables"), trained by its Algorithm 1.

Per step of Algorithm 1, on a batch of expert scenes tau_E (agents in ``batch["train"]`` are the
ones generated and scored; every other agent is held at its expert states):

1. z ~ p(z) = N(0, I) (with ``discrete_classes``, times a categorical p(c)), z_E ~ q(z | tau_E);
2. tau = rollout(pi, z), tau_hat_E = rollout(pi, z_E): autoregressive through the deterministic
   transition s_t+1 = s_t + a_t (section 6.1), actions reparameterised, differentiable;
3. D(s, a, z) = exp(r) / (exp(r) + pi(a | s, z))  (eq. 11), i.e. logit D = r(s_t, s_t+1 | z) - log pi;
   L_D = -log D(tau_E, z_E) - log(1 - D(tau_hat_E, z_E)) - log(1 - D(tau, z))  (eqs. 12-14);
4. L_G = -log D(tau, z) + reconstruction ||tau_hat_E - tau_E||_2  (Algorithm 1, eqs. 15-16);
5. L_Q = KL(q(z | tau_E) || p(z)) (eq. 10 in closed form). The reconstruction term reaches q
   through the reparameterised z_E, which makes q(z | tau) and pi(a | s, z) an encoder-decoder pair
   as the paper describes (without it L_Q alone would collapse q onto the prior).

Ablations (Table 1) are configuration: ``latent_dim=0`` ("w/o latent": no z, no q),
``recurrent=False`` with ``latent_dim=0`` ("w/o lstm & latent").

Stabilisers (off by default, i.e. the paper's Algorithm 1; each a standard GAN remedy):
``label_smoothing`` (one-sided: the expert's target in L_D is 1 - eps, Salimans et al. 2016),
``gradient_penalty`` (R1: gamma / 2 * E ||d r / d s_E||^2 on the expert states, Mescheder et al.
2018) and ``gradient_penalty_generated`` (the same on the generated trajectories tau, i.e. R2),
all against a discriminator that saturates in a few epochs; ``kl_free_bits`` (lambda nats per
latent dimension below which L_Q does not push q towards the prior, Kingma et al. 2016) against
an inference network that collapses onto the prior. With R1 alone the reward is flat at the
expert states and free to fall without limit elsewhere: ``reward_bound`` b makes it
r = b tanh(r_raw / b), so -log D(tau) of a generator that has left the road is bounded by about
b (an unbounded r drove L_G to 5 * 10^4 at CPU scale; a reward pinned at the bound is flat, so
R2 vanishes there: combine R2 with no bound). ``discriminator_every`` n steps D on every n-th
iteration only (the generator gets n updates per discriminator update).

The policy's density, one parameter in both places (section 4.4 and the AIRL identity): pi(a | s, z)
= N(mu(s, z), sigma^2 I) over the *normalised* action (a - mean) / std, the data module's per-axis
mean and std of the expert's actions. Rollouts sample from exactly this Gaussian (reparameterised,
a = mu + sigma eps) and D's log pi is its log density, so D = exp(r) / (exp(r) + pi) is eq. 11 with
pi the density the generator samples from. The paper states unit variance; sigma is
``policy_std`` (fixed, or learned with ``learn_policy_std``), a free knob: unit variance in these
units would spread a 5 Hz step over the whole road. (An earlier version used std 1 inside D and
0.1 in the rollouts, which gave D about 0.5 ||a_E - mu||^2 nats of separation for free and left the
generator no gradient through log pi; ``rollout_noise`` is kept as a deprecated alias.)

Reconstruction (eq. 16): ``reconstruction="paper"`` is ||tau_hat_E - tau_E||_2, the Euclidean norm
over every step and state component (metres, m/s) of an agent's trajectory, averaged over agents;
``"mean_position"`` (the earlier default) is the mean position error per step in metres / 10,
about 40 times weaker at this scale, which made q collapsing onto the prior the optimum.

Instance noise (``expert_noise``, on by default; a stated deviation): the recorded expert is
deterministic, so its actions sit at the mode of any Gaussian pi around them and D = exp(r) /
(exp(r) + pi) ranks them *below* a sample of that Gaussian unless r grows a peak of curvature
1 / sigma^2 at every a_E(s). Measured with an oracle generator (the expert's own actions plus the
generator's noise, sigma = 0.1) after 300 discriminator steps on held-out scenes: D(expert) 0.10,
D(oracle) 0.44. D therefore sees the expert's actions replayed with the same noise, a_E + sigma
eps: the expert becomes the stochastic policy N(a_E, sigma^2), whose AIRL reward log pi_E is
smooth, and an oracle generator is indistinguishable from it by construction.

Behaviour-cloning warm start (``bc_warmup_steps``, off by default; the paper is silent): for the
first k iterations pi and q minimise the negative ELBO of eq. 9, -sum_t log pi(a_E | s_E, z_E) +
KL(q || p) per trajectory, on the expert's own states, and D is not stepped.
"""

from __future__ import annotations

import math
import warnings
from typing import Literal

import lightning.pytorch as pl
import torch
import torch.nn.functional as F
from jsonargparse.typing import NonNegativeInt, PositiveFloat, PositiveInt
from torch import nn

from lightning_modules.components.airl_networks import InferenceNetwork, LatentPolicy, RewardNetwork
from lightning_modules.components.mixed_latent import MixedLatent, sample_prior
from lightning_modules.metrics.style_recovery import initial_features, trajectory_features
from lightning_modules.metrics.traffic import collisions, headways, lane_index, off_road

#: state size per agent kind (vehicles: x, y, vx, vy; aircraft: x, y, z, vx, vy, vz)
AGENT_STATES = {"vehicles": 4, "aircraft": 6}
#: an aircraft's bad final state: below this altitude (m) ...
BAD_ALTITUDE = 50.0
#: ... farther than this from the airport (m)
BAD_DISTANCE = 5_000.0


def gaussian_log_density(
    x: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor
) -> torch.Tensor:
    """log N(x; mean, diag(exp(log_std))^2), summed over the last dimension."""
    z = (x - mean) * torch.exp(-log_std)
    return (-0.5 * z.square() - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


class LatentMultiAgentAIRL(pl.LightningModule):
    """Latent multi-agent AIRL (Algorithm 1) with its Table 1 ablations as arguments.

    Args:
        latent_dim: size of z (0: no latent variable, no inference network).
        recurrent: LSTM policy (False: feed-forward on the current encoding).
        hidden: width of every encoder, LSTM and head.
        lr: Adam learning rate of the policy and the inference network.
        disc_lr: Adam learning rate of the reward (the discriminator).
        policy_std: sigma of the policy's Gaussian over the normalised action, used both to sample
            rollouts and for log pi inside D (the paper: 1, in its own units; see the module doc).
        learn_policy_std: learn log sigma per action component (initialised at ``policy_std``).
        rollout_noise: deprecated alias of ``policy_std``.
        reconstruction: ``paper`` (||tau_hat_E - tau_E||_2 over steps and state components) or
            ``mean_position`` (mean position error in metres / 10, the earlier default).
        reconstruction_weight: weight of the reconstruction term in L_G.
        bc_warmup_steps: iterations of behaviour cloning before the adversarial phase (0: none).
        bc_weight: weight of the warm start's objective, the ELBO's teacher-forced likelihood
            -sum_t log pi(a_E | s_E, z_E) per trajectory, kept in L_G during Algorithm 1 (0: off,
            the paper's L_G). A stated deviation: it keeps q and pi an encoder-decoder pair on the
            expert's own states, where the rollout reconstruction alone lets a manoeuvre's onset
            fade out of z (docs/results/maairl_traffic.md).
        latent_source: where the expert's z_E comes from: ``inferred`` (q(z | tau_E), the paper)
            or one of two diagnostics (a decoder given the answer). ``oracle``: the agents' true
            driver styles standardised by the training data's statistics (generated data only;
            ``latent_dim`` must equal the number of style columns): can the policy use a z that
            carries the style at all? ``manoeuvre``: the agent's own lane change, read from its
            recorded trajectory (:meth:`manoeuvre_latent`: lanes moved and when it crosses a
            marking; ``latent_dim`` >= 2, the rest 0): can the policy start a lane change when z
            says when?
        expert_noise: show D the expert's actions with the generator's sampling noise (instance
            noise; see the module doc). False: the recorded, noise-free expert.
        eval_samples: z samples per trajectory for the min-over-samples metrics (paper: 10).
        val_samples: the same at validation (cheaper).
        context_dim: length of the context vector (lane markings: lanes + 1).
        label_smoothing: one-sided label smoothing: the expert's target in L_D is 1 - eps (0: off).
        gradient_penalty: R1 weight gamma on the reward's gradient at the expert states (0: off).
        gradient_penalty_generated: R2, the same at the generated trajectories (0: off).
        kl_free_bits: nats per latent dimension below which L_Q does not push q to the prior (0: off).
        reward_bound: b in r = b tanh(r_raw / b) (0: unbounded).
        discriminator_every: step D on every n-th iteration of Algorithm 1 (1: every iteration).
        neighbours: agents each encoder attends to, the nearest first (None: every agent, the
            paper's O(N^2) encoder; 8 matches HighD's neighbour columns and is linear in N).
        neighbour_radius: only agents within this many metres count as neighbours (None: any).
        discrete_classes: a categorical part of z beside the ``latent_dim`` Gaussian ones, fed to
            pi, r and D as a one-hot (0: off, the paper's continuous z; 3: room for change left,
            keep, change right). A stated extension
            (:mod:`~lightning_modules.components.mixed_latent`): q gives the class probabilities,
            z_E takes the class by the straight-through Gumbel-softmax, L_Q adds the categorical KL.
        discrete_prior: the class prior p(c): ``uniform``, or ``learned`` (logits trained on L_Q
            with q's optimiser, so p(c) follows the average of q's class probabilities: a lane
            change can be rare under the prior, as in the data).
        gumbel_temperature: the Gumbel-softmax temperature of z_E's class gradient (a free knob).
        inference_input: what q(z | tau) reads: ``states`` (the encodings of the states, section
            4.4's wording) or ``states_actions`` (and beside them the agent's normalised actions,
            tau = {(s_t, a_t)} of section 4.2). Measured (``scripts/inference_probe.py``):
            trained by regression onto the true desired speed, the reverse LSTM over state
            encodings reaches test R2 0.09 after 10 epochs, with the actions 0.60 (a linear fit
            on six trajectory summaries: 0.74).
        agents: ``vehicles`` (states x, y, vx, vy; pairwise relative features with the boxes' edge
            gaps; lane markings as context; highway metrics) or ``aircraft`` (states x, y, z, vx,
            vy, vz in metres of the airport; relative features f = (l^j - l_airport, v^j),
            section 4.3; the weather as context; ADE in 3-D, FDE on takeoffs only, bad final
            states = near zero altitude far from the airport, distance to the nearest other
            aircraft; section 6.3).
        recompute_encodings: recompute the encoders' pair activations in backward instead of
            keeping them (activation checkpointing: the same gradients, less memory, about one
            more encoder forward pass per backward); for scenes of HighD density.
    """

    def __init__(
        self,
        latent_dim: NonNegativeInt = 4,
        recurrent: bool = True,
        hidden: PositiveInt = 64,
        lr: PositiveFloat = 1e-3,
        disc_lr: PositiveFloat = 1e-3,
        policy_std: PositiveFloat = 0.1,
        learn_policy_std: bool = False,
        rollout_noise: float | None = None,
        reconstruction: Literal["paper", "mean_position"] = "paper",
        reconstruction_weight: float = 1.0,
        bc_warmup_steps: NonNegativeInt = 0,
        bc_weight: float = 0.0,
        latent_source: Literal["inferred", "oracle", "manoeuvre"] = "inferred",
        expert_noise: bool = True,
        eval_samples: PositiveInt = 10,
        val_samples: PositiveInt = 3,
        context_dim: PositiveInt = 4,
        label_smoothing: float = 0.0,
        gradient_penalty: float = 0.0,
        gradient_penalty_generated: float = 0.0,
        kl_free_bits: float = 0.0,
        reward_bound: float = 0.0,
        discriminator_every: PositiveInt = 1,
        neighbours: PositiveInt | None = None,
        neighbour_radius: PositiveFloat | None = None,
        recompute_encodings: bool = False,
        inference_input: Literal["states", "states_actions"] = "states",
        discrete_classes: NonNegativeInt = 0,
        discrete_prior: Literal["uniform", "learned"] = "uniform",
        gumbel_temperature: PositiveFloat = 1.0,
        agents: Literal["vehicles", "aircraft"] = "vehicles",
    ) -> None:
        super().__init__()
        if not 0.0 <= label_smoothing < 0.5:
            raise ValueError(
                f"model.label_smoothing must be in [0, 0.5) (the expert target is 1 - eps), got {label_smoothing}"
            )
        for name, value in (
            ("bc_weight", bc_weight),
            ("gradient_penalty", gradient_penalty),
            ("kl_free_bits", kl_free_bits),
            ("gradient_penalty_generated", gradient_penalty_generated),
            ("reward_bound", reward_bound),
        ):
            if value < 0:
                raise ValueError(f"model.{name} must be >= 0 (0 turns it off), got {value}")
        if rollout_noise is not None:
            warnings.warn(
                "model.rollout_noise is deprecated: it is model.policy_std, the one std of the policy used "
                "for sampling and inside D",
                DeprecationWarning,
                stacklevel=2,
            )
            policy_std = rollout_noise
        if reconstruction not in ("paper", "mean_position"):
            raise ValueError(
                f"model.reconstruction must be 'paper' or 'mean_position', got {reconstruction!r}"
            )
        if policy_std <= 0:
            raise ValueError(f"model.policy_std must be > 0, got {policy_std}")
        if latent_source == "manoeuvre" and latent_dim < 2:
            raise ValueError(
                "model.latent_source=manoeuvre puts the lanes moved and the crossing time into z: "
                f"set model.latent_dim >= 2 (got {latent_dim})"
            )
        if discrete_classes and latent_source != "inferred":
            raise ValueError(
                f"model.discrete_classes={discrete_classes} needs z from q: set "
                f"model.latent_source: inferred (got {latent_source!r}) or discrete_classes: 0"
            )
        if discrete_classes == 1:
            raise ValueError(
                "model.discrete_classes must be 0 (off) or >= 2 (one class is no choice)"
            )
        if discrete_prior == "learned" and not discrete_classes:
            raise ValueError(
                "model.discrete_prior=learned needs a categorical part: set "
                "model.discrete_classes >= 2 or discrete_prior: uniform"
            )
        if discrete_prior not in ("uniform", "learned"):
            raise ValueError(
                f"model.discrete_prior must be 'uniform' or 'learned', got {discrete_prior!r}"
            )
        self.save_hyperparameters(logger=False)
        self.hparams.policy_std = float(policy_std)
        self.automatic_optimization = False
        if agents not in AGENT_STATES:
            raise ValueError(
                f"model.agents must be one of {', '.join(AGENT_STATES)}, got {agents!r}"
            )
        state_dim = AGENT_STATES[agents]
        near = {
            "neighbours": neighbours,
            "radius": neighbour_radius,
            "recompute": recompute_encodings,
            "relative": "vehicles" if agents == "vehicles" else "airport",
        }
        z_dim = latent_dim + discrete_classes  # what pi, r and D see
        self.policy = LatentPolicy(
            context_dim,
            z_dim,
            action_dim=state_dim,
            hidden=hidden,
            recurrent=recurrent,
            **near,
        )
        self.reward = RewardNetwork(context_dim, z_dim, hidden=hidden, **near)
        self.inference = (
            InferenceNetwork(
                context_dim,
                latent_dim,
                hidden=hidden,
                action_dim=state_dim if inference_input == "states_actions" else 0,
                classes=discrete_classes,
                temperature=gumbel_temperature,
                **near,
            )
            if z_dim
            else None
        )
        # p(c)'s logits (empty without a categorical part; a parameter only when learned)
        self.prior_logits = nn.Parameter(
            torch.zeros(discrete_classes), requires_grad=discrete_prior == "learned"
        )
        # per-axis std of the expert's actions, and their mean: actions are centred
        self.register_buffer("action_std", torch.ones(state_dim))
        self.register_buffer("action_mean", torch.zeros(state_dim))
        # the oracle latent's standardisation (the training data's driver styles)
        self.register_buffer("style_mean", torch.zeros(latent_dim))
        self.register_buffer("style_std", torch.ones(latent_dim))
        self.log_policy_std = nn.Parameter(
            torch.full((state_dim,), math.log(policy_std)), requires_grad=learn_policy_std
        )
        self._test = None
        self._iterations = 0  # of Algorithm 1, for discriminator_every

    # ---- set-up -------------------------------------------------------------------------------
    def setup(self, stage: str) -> None:
        dm = getattr(self.trainer, "datamodule", None) if self._trainer is not None else None
        if dm is None:
            return
        if stage == "fit":
            self.adopt_action_statistics(dm)
        state_dim = getattr(dm, "state_dim", None)
        if state_dim is not None and state_dim != AGENT_STATES[self.hparams.agents]:
            kind = {v: k for k, v in AGENT_STATES.items()}.get(state_dim, "?")
            raise ValueError(
                f"model.init_args.agents={self.hparams.agents} takes "
                f"{AGENT_STATES[self.hparams.agents]}-D states but the data's are {state_dim}-D; "
                f"set model.init_args.agents: {kind}"
            )
        context = getattr(dm, "context", None)
        dim = context.numel() if context is not None else getattr(dm, "context_dim", None)
        if dim is not None and dim != self.hparams.context_dim:
            raise ValueError(
                f"model.init_args.context_dim={self.hparams.context_dim} but the data's context has "
                f"{dim} entries (lane markings, or the weather); set model.init_args.context_dim: {dim}"
            )

    def adopt_action_statistics(self, datamodule) -> None:
        """Take the data's per-axis action mean and std (the normalised action's origin and unit)
        and, for the oracle latent, its driver styles' mean and std."""
        if getattr(datamodule, "action_std", None) is not None:
            self.action_std.copy_(datamodule.action_std)
        if getattr(datamodule, "action_mean", None) is not None:
            self.action_mean.copy_(datamodule.action_mean)
        if self.hparams.latent_source == "oracle":
            mean, std = (
                getattr(datamodule, "style_mean", None),
                getattr(datamodule, "style_std", None),
            )
            if mean is None or mean.numel() != self.hparams.latent_dim or not mean.isfinite().all():
                raise ValueError(
                    "model.init_args.latent_source=oracle needs the data's true driver styles "
                    f"(generated traffic) with one per z dimension: latent_dim={self.hparams.latent_dim}, "
                    f"style columns: {None if mean is None else mean.numel()} "
                    f"({'known' if mean is not None and mean.isfinite().all() else 'unknown'})"
                )
            self.style_mean.copy_(mean)
            self.style_std.copy_(std)

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        """Checkpoints of earlier versions load: the buffer ``action_scale`` is now ``action_std``,
        and one without the oracle latent's style statistics or the class prior's logits keeps the
        defaults (0 and 1; no classes)."""
        state = checkpoint.get("state_dict", {})
        if "action_scale" in state and "action_std" not in state:
            state["action_std"] = state.pop("action_scale")
        for name in ("style_mean", "style_std", "prior_logits"):
            state.setdefault(name, getattr(self, name).detach().clone())

    # ---- pieces -------------------------------------------------------------------------------
    @property
    def policy_std(self) -> torch.Tensor:
        """sigma ``[4]`` of pi(a | s, z) over the normalised action (sampling and D alike)."""
        return self.log_policy_std.exp()

    def physical(self, action: torch.Tensor) -> torch.Tensor:
        """Normalised action -> (dl, dv) in metres and m/s."""
        return self.action_mean + action * self.action_std

    @property
    def latent(self) -> bool:
        return self.hparams.latent_dim + self.hparams.discrete_classes > 0

    @property
    def learned_prior(self) -> list[nn.Parameter]:
        """p(c)'s logits when they are trained (``discrete_prior: learned``), else none."""
        return [self.prior_logits] if self.prior_logits.requires_grad else []

    def prior_sample(self, batch: dict) -> torch.Tensor | None:
        """z ~ p(z) ``[B, N, latent_dim + discrete_classes]``."""
        if not self.latent:
            return None
        return sample_prior(
            tuple(batch["train"].shape), self.hparams.latent_dim, self.prior_logits, self.device
        )

    def encodings(self, encoder, states: torch.Tensor, batch: dict) -> torch.Tensor:
        """Encodings ``[B, T, N, E]`` of a trajectory in which the ego agents (``train``) follow
        ``states`` and every other agent its expert states."""
        ego_mask = batch["train"][:, None, :, None]
        ego = torch.where(ego_mask, states, batch["state"])
        size = batch["size"].unsqueeze(1).expand(-1, states.shape[1], -1, -1)
        return encoder(ego, batch["state"], batch["alive"], size, size, batch["context"][:, None])

    def rollout(
        self,
        batch: dict,
        z: torch.Tensor | None,
        sample: bool,
        mean_actions: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Autoregressive rollout of the ego agents from their expert state at t = 0; ``sample``
        draws a ~ N(mu, sigma^2) (reparameterised), else takes the mean mu, which is the policy's
        unless ``mean_actions [B, T-1, N, 4]`` (normalised) is given. Returns ``states [B, T, N,
        4]``, normalised ``actions [B, T-1, N, 4]`` and ``log_pi [B, T-1, N]``, log N(a; mu,
        sigma^2) of each drawn action: the same number :meth:`log_policy` computes again from the
        states (tested), without a second pass of the policy (its gradient with respect to mu
        cancels exactly, a - mu = sigma eps; only a learned sigma gets one)."""
        expert, alive, ego = batch["state"], batch["alive"], batch["train"]
        size = batch["size"]
        context = batch["context"]
        current = expert[:, 0]
        states, actions, log_pis, memory = [current], [], [], None
        for t in range(expert.shape[1] - 1):
            ego_state = torch.where(ego[..., None], current, expert[:, t])
            if mean_actions is None:
                enc = self.policy.encoder(ego_state, expert[:, t], alive[:, t], size, size, context)
                mean, memory = self.policy.step(enc, z, memory)
            else:
                mean = mean_actions[:, t]
            action = mean + self.policy_std * torch.randn_like(mean) if sample else mean
            nxt = ego_state + self.physical(action)
            current = torch.where(ego[..., None], nxt, expert[:, t + 1])
            states.append(current)
            actions.append(action)
            log_pis.append(gaussian_log_density(action, mean, self.log_policy_std))
        return torch.stack(states, 1), torch.stack(actions, 1), torch.stack(log_pis, 1)

    def expert_for_discriminator(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        """The expert trajectory D scores: with ``expert_noise``, the expert's own actions replayed
        with the generator's sampling noise (instance noise: the expert as the stochastic policy
        N(a_E, sigma^2)); without, the recorded trajectory and actions."""
        if self.hparams.expert_noise:
            with torch.no_grad():
                return self.rollout(
                    batch, None, sample=True, mean_actions=self.expert_actions(batch)
                )[:2]
        return batch["state"], self.expert_actions(batch)

    def log_policy(
        self, states: torch.Tensor, actions: torch.Tensor, batch: dict, z
    ) -> torch.Tensor:
        """log pi(a_t | s_t, z) ``[B, T-1, N]``: the density rollouts sample from, N(mu, sigma^2 I)
        over the normalised action."""
        enc = self.encodings(self.policy.encoder, states, batch)
        mean = self.policy.sequence(enc[:, :-1], z)
        return gaussian_log_density(actions, mean, self.log_policy_std)

    def reward_of(self, states, batch, z) -> torch.Tensor:
        """r(s_t, s_t+1 | z) ``[B, T-1, N]`` with the non-ego agents at their expert states,
        squashed to (-b, b) by ``reward_bound`` b when it is set."""
        reward = self.reward(self.encodings(self.reward.encoder, states, batch), z)
        bound = self.hparams.reward_bound
        return bound * torch.tanh(reward / bound) if bound > 0 else reward

    def discriminator_logits(self, states, actions, batch, z) -> torch.Tensor:
        """logit D = r(s_t, s_t+1 | z) - log pi(a_t | s_t, z), ``[B, T-1, N]`` (eq. 11)."""
        return self.reward_of(states, batch, z) - self.log_policy(states, actions, batch, z)

    def expert_actions(self, batch: dict) -> torch.Tensor:
        ego = batch["train"][:, None, :, None]
        normalised = (batch["action"] - self.action_mean) / self.action_std
        return torch.where(ego, normalised, torch.zeros_like(normalised))

    def infer(self, batch: dict):
        """q(z | tau_E) of every agent (None without a latent)."""
        if not self.latent:
            return None
        encodings = self.encodings(self.inference.encoder, batch["state"], batch)
        if self.inference.action_dim:  # a_t beside s_t; zero where the agent is not alive
            alive = (batch["alive"][:, 1:] & batch["alive"][:, :-1])[..., None]
            actions = (batch["action"] - self.action_mean) / self.action_std
            actions = torch.where(alive, actions, torch.zeros_like(actions))
            last = torch.zeros_like(actions[:, :1])  # no action after the last state
            encodings = torch.cat([encodings, torch.cat([actions, last], 1)], -1)
        return self.inference(encodings)

    def manoeuvre_latent(self, batch: dict) -> torch.Tensor:
        """The ``manoeuvre`` oracle's z ``[B, N, latent_dim]``: z_0 the lanes an agent moves between
        its first and last alive step (signed: + towards higher lane indices), z_1 when it first
        crosses a marking, 2 t / (T - 1) - 1 in [-1, 1] (1 for an agent that keeps its lane);
        the other components 0. Read from the recorded trajectory: the answer, not an inference."""
        alive, markings = batch["alive"], batch["context"][0]
        lane = lane_index(batch["state"][..., 1], markings)  # [B, T, N]
        steps = torch.arange(lane.shape[1], device=lane.device)[None, :, None]
        last_t = torch.where(alive, steps, -1).max(1).values.clamp(min=0)  # [B, N]
        first_t = (
            torch.where(alive, steps, lane.shape[1]).min(1).values.clamp(max=lane.shape[1] - 1)
        )
        first = lane.gather(1, first_t[:, None]).squeeze(1)
        moved = lane.gather(1, last_t[:, None]).squeeze(1) - first
        crossed = alive & (lane != first[:, None])
        t_cross = torch.where(crossed, steps, lane.shape[1] - 1).min(1).values
        z = torch.zeros(*moved.shape, self.hparams.latent_dim, device=lane.device)
        z[..., 0] = moved.to(z)
        z[..., 1] = 2.0 * t_cross.to(z) / max(lane.shape[1] - 1, 1) - 1.0
        return z

    def expert_latent(self, batch: dict, q) -> torch.Tensor | None:
        """z_E: a reparameterised draw from q(z | tau_E), or with ``latent_source=oracle`` the
        agents' standardised true styles (NaN, for agents without one, becomes 0), or with
        ``manoeuvre`` :meth:`manoeuvre_latent`."""
        if self.hparams.latent_source == "oracle":
            return torch.nan_to_num((batch["style"] - self.style_mean) / self.style_std)
        if self.hparams.latent_source == "manoeuvre":
            return self.manoeuvre_latent(batch)
        return q.rsample() if q is not None else None

    def posterior_latent(self, batch: dict, q=None) -> torch.Tensor | None:
        """The expert's own z for evaluation: q's mode (its mean; with a categorical part, the
        likeliest class) (``q`` when already inferred), or the
        oracle's z (``oracle``, ``manoeuvre``)."""
        if self.hparams.latent_source != "inferred":
            return self.expert_latent(batch, None)
        q = self.infer(batch) if q is None else q
        return q.mode if q is not None else None

    @staticmethod
    def masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Mean of ``values [B, T, N]`` over the ego agents ``mask [B, N]``."""
        m = mask[:, None, :].expand_as(values).to(values)
        return (values * m).sum() / m.sum().clamp(min=1)

    @property
    def aircraft(self) -> bool:
        return self.hparams.agents == "aircraft"

    def position_error(self, states: torch.Tensor, expert: torch.Tensor) -> torch.Tensor:
        """Euclidean position error ``[..., T, N]`` in metres (x, y; and z for aircraft)."""
        p = 3 if self.aircraft else 2
        return (states[..., :p] - expert[..., :p]).norm(dim=-1)

    # ---- Algorithm 1 --------------------------------------------------------------------------
    def generate(self, batch: dict) -> dict:
        """Steps 1-2: z, z_E ~ q(z | tau_E), and the rollouts tau (from z) and tau_hat_E (from z_E)."""
        q = self.infer(batch)
        z_e = self.expert_latent(batch, q)
        z = self.prior_sample(batch)
        tau, tau_a, tau_log_pi = self.rollout(batch, z, sample=True)
        hat = self.rollout(batch, z_e, sample=True) if self.latent else (tau, tau_a, tau_log_pi)
        return {
            "q": q,
            "z": z,
            "z_e": z_e,
            "tau": tau,
            "tau_a": tau_a,
            "tau_log_pi": tau_log_pi,
            "tau_e_hat": hat[0],
            "tau_e_hat_a": hat[1],
            "tau_e_hat_log_pi": hat[2],
        }

    def bce(self, logits: torch.Tensor, target: float, ego: torch.Tensor) -> torch.Tensor:
        loss = F.binary_cross_entropy_with_logits(
            logits, torch.full_like(logits, target), reduction="none"
        )
        return self.masked_mean(loss, ego)

    def discriminator_loss(self, batch: dict, gen: dict) -> dict[str, torch.Tensor]:
        """L_D (eqs. 12-14): expert vs the two generated sets; generated trajectories and z_E detached."""
        ego = batch["train"]
        zd = gen["z_e"].detach() if gen["z_e"] is not None else None
        grad_on = torch.is_grad_enabled()  # no penalties (no double backward) at validation
        r1 = self.hparams.gradient_penalty > 0 and grad_on
        r2 = self.hparams.gradient_penalty_generated > 0 and grad_on
        shown_states, shown_actions = self.expert_for_discriminator(batch)
        expert_states = shown_states.detach().requires_grad_(r1)
        # for R2 and the health measure
        generated_states = gen["tau"].detach().requires_grad_(grad_on)
        # log pi is a constant of L_D (D steps the reward only): no graph for it; the rewards are kept
        # apart from the logits because the penalties differentiate them
        with torch.no_grad():
            log_pi_e = self.log_policy(shown_states, shown_actions, batch, zd)
        log_pi_hat, log_pi_gen = gen["tau_e_hat_log_pi"].detach(), gen["tau_log_pi"].detach()
        reward_e = self.reward_of(expert_states, batch, zd)
        logit_e = reward_e - log_pi_e
        logit_hat = self.reward_of(gen["tau_e_hat"].detach(), batch, zd) - log_pi_hat
        reward_gen = self.reward_of(generated_states, batch, gen["z"])
        logit_gen = reward_gen - log_pi_gen
        target = 1.0 - self.hparams.label_smoothing
        loss = (
            self.bce(logit_e, target, ego)
            + self.bce(logit_hat, 0.0, ego)
            + self.bce(logit_gen, 0.0, ego)
        )
        out = {}
        for on, name, reward, states, weight in (
            (r1, "gradient_penalty", reward_e, expert_states, self.hparams.gradient_penalty),
            (
                r2,
                "gradient_penalty_generated",
                reward_gen,
                generated_states,
                self.hparams.gradient_penalty_generated,
            ),
        ):
            if on:
                out[name] = self.reward_gradient_penalty(reward, states, batch)
                loss = loss + 0.5 * weight * out[name]
        # health: how steeply the reward falls off around the generated states
        if grad_on and not r2:
            (grad,) = torch.autograd.grad(
                reward_gen[ego[:, None, :].expand_as(reward_gen)].sum(),
                generated_states,
                retain_graph=True,
            )
            out["reward_grad_norm"] = self.masked_mean(grad.square().sum(-1), ego).sqrt().detach()
        elif r2:
            out["reward_grad_norm"] = out["gradient_penalty_generated"].detach().sqrt()
        with torch.no_grad():
            d_expert = self.masked_mean(torch.sigmoid(logit_e), ego)
            d_generated = self.masked_mean(torch.sigmoid(logit_gen), ego)
            d_expert_hat = self.masked_mean(torch.sigmoid(logit_hat), ego)
        return {
            "loss_d": loss,
            "d_expert": d_expert,
            "d_generated": d_generated,
            "d_expert_hat": d_expert_hat,
            **out,
        }

    def reward_gradient_penalty(
        self, reward: torch.Tensor, states: torch.Tensor, batch: dict
    ) -> torch.Tensor:
        """E ||d r(s_t, s_t+1 | z) / d s||^2 over the ego agents' states s (expert: R1, generated:
        R2), with the graph kept so that L_D's gradient includes it. ``reward [B, T-1, N]`` was
        computed from ``states``, which must require grad."""
        ego = batch["train"][:, None, :].expand_as(reward)
        (grad,) = torch.autograd.grad(reward[ego].sum(), states, create_graph=True)
        per_agent = grad.square().sum(-1)  # [B, T, N]
        return self.masked_mean(per_agent, batch["train"])

    def generator_loss(self, batch: dict, gen: dict) -> dict[str, torch.Tensor]:
        """L_G = -log D(tau, z) + reconstruction (eqs. 15-16) and L_Q = KL(q || p) (eq. 10);
        ``reconstruction_m`` is the mean position error in metres, logged whatever the term."""
        ego = batch["train"]
        # eq. 11 at the drawn actions
        logits = self.reward_of(gen["tau"], batch, gen["z"]) - gen["tau_log_pi"]
        adversarial = self.bce(logits, 1.0, ego)
        position_error = self.masked_mean(
            self.position_error(gen["tau_e_hat"], batch["state"]), ego
        )
        loss_g = adversarial + self.hparams.reconstruction_weight * self.reconstruction_term(
            gen["tau_e_hat"], batch
        )
        out = self.latent_loss(gen["q"], ego)
        if self.hparams.bc_weight > 0:  # the ELBO's likelihood beside the adversarial term
            trajectory_nll, out["bc_nll"] = self.cloning_nll(batch, gen["z_e"])
            loss_g = loss_g + self.hparams.bc_weight * trajectory_nll
        return {
            "loss_g": loss_g,
            **out,
            "adversarial": adversarial,
            "reconstruction_m": position_error,
        }

    def reconstruction_term(self, states: torch.Tensor, batch: dict) -> torch.Tensor:
        """Eq. 16 as configured: ``paper`` = ||tau_hat_E - tau_E||_2 per ego agent (every step and
        state component, SI units), averaged over agents; ``mean_position`` = mean position error
        (m) / 10."""
        ego = batch["train"]
        if self.hparams.reconstruction == "mean_position":
            return self.masked_mean(self.position_error(states, batch["state"]), ego) / 10.0
        diff = torch.where(ego[:, None, :, None], states - batch["state"], torch.zeros_like(states))
        norm = diff.square().sum((1, 3)).clamp(min=1e-12).sqrt()  # [B, N]
        weights = ego.to(norm)
        return (norm * weights).sum() / weights.sum().clamp(min=1)

    def latent_loss(self, q, ego: torch.Tensor) -> dict[str, torch.Tensor]:
        """L_Q = KL(q(z | tau_E) || p(z)) (eq. 10 in closed form), with free bits (per Gaussian
        dimension, and for the categorical part as one), and the KL itself (``kl``; with a
        categorical part also its share, ``kl_discrete``)."""
        if q is None:
            zero = torch.zeros((), device=self.device)
            return {"loss_q": zero, "kl": zero}
        mixed = isinstance(q, MixedLatent)
        if mixed:
            kl = q.kl_terms(self.prior_logits.detach())  # [B, N, latent + 1]
        else:
            prior = torch.distributions.Normal(torch.zeros_like(q.loc), torch.ones_like(q.scale))
            kl = torch.distributions.kl_divergence(q, prior)  # [B, N, latent]
        weights = ego[..., None].to(kl)

        def ego_mean(values: torch.Tensor) -> torch.Tensor:  # [B, N, K] -> [K]
            return (values * weights).sum((0, 1)) / weights.sum().clamp(min=1)

        kl_per_dim = ego_mean(kl)
        loss_q = kl_per_dim.clamp(min=self.hparams.kl_free_bits).sum()
        if mixed and self.learned_prior:
            # p(c)'s own term, unclamped so that free bits never freeze it: the cross-entropy of
            # q's (fixed) class probabilities under p(c), whose gradient in p(c)'s logits is the
            # KL's; its value is subtracted (the term carries the gradient only)
            fit = -(q.probs.detach() * self.prior_logits.log_softmax(-1)).sum(-1, keepdim=True)
            fit = ego_mean(fit).sum()
            loss_q = loss_q + fit - fit.detach()
        out = {"kl_discrete": kl_per_dim[-1].detach()} if mixed else {}
        return {"loss_q": loss_q, "kl": kl_per_dim.sum().detach(), **out}

    def cloning_nll(self, batch: dict, z_e) -> tuple[torch.Tensor, torch.Tensor]:
        """-log pi(a_E | s_E, z_E) teacher-forced on the expert's states: summed over each ego
        trajectory's steps and averaged over agents (the likelihood term of eq. 9's ELBO), and the
        same per step."""
        ego = batch["train"]
        nll = -self.log_policy(batch["state"], self.expert_actions(batch), batch, z_e)
        alive = (batch["alive"][:, 1:] & batch["alive"][:, :-1]).to(nll)
        weights = alive * ego[:, None, :].to(nll)
        total = (nll * weights).sum()
        return total / ego.to(nll).sum().clamp(min=1), total / weights.sum().clamp(min=1)

    def behaviour_cloning_loss(self, batch: dict) -> dict[str, torch.Tensor]:
        """The warm start's objective, the negative ELBO of eq. 9 per ego trajectory:
        -sum_t log pi(a_E,t | s_E,t, z_E) (teacher-forced on the expert's states, z_E ~ q(z | tau_E)
        reparameterised) + L_Q, both averaged over agents. ``bc_nll`` is the same NLL per step.

        The sum over the trajectory matters for z: teacher-forced, the policy needs z only where
        the state does not already show what comes (a lane change's onset, a step or two), and a
        per-step mean would weigh that against the per-trajectory KL T - 1 times too weakly.
        """
        ego = batch["train"]
        q = self.infer(batch)
        trajectory_nll, bc_nll = self.cloning_nll(batch, self.expert_latent(batch, q))
        return {"loss_g": trajectory_nll, "bc_nll": bc_nll, **self.latent_loss(q, ego)}

    def update(self, batch: dict, optimizers, backward=None) -> dict[str, torch.Tensor]:
        """One iteration of Algorithm 1: generate, step D on L_D (on every ``discriminator_every``-th
        iteration only; L_D and its metrics are computed and returned only then), then step pi and
        q on L_G + L_Q against the updated D. ``optimizers`` as from :meth:`configure_optimizers`;
        ``backward`` defaults to ``Tensor.backward`` (``training_step`` passes Lightning's
        ``manual_backward``)."""
        backward = backward or (lambda loss, **kw: loss.backward(**kw))
        opt_g, opt_d, *opt_q = optimizers
        generator_params = [
            *self.policy.parameters(),
            *([self.log_policy_std] if self.hparams.learn_policy_std else []),
            *(self.inference.parameters() if self.latent else []),
            *self.learned_prior,
        ]
        if self._iterations < self.hparams.bc_warmup_steps:  # behaviour-cloning warm start: no D
            self._iterations += 1
            g_out = self.behaviour_cloning_loss(batch)
            for opt in (opt_g, *opt_q):
                opt.zero_grad()
            backward(g_out["loss_g"] + g_out["loss_q"], inputs=generator_params)
            for opt in (opt_g, *opt_q):
                opt.step()
            return g_out
        gen = self.generate(batch)
        d_out = {}
        if self._iterations % self.hparams.discriminator_every == 0:
            d_out = self.discriminator_loss(batch, gen)
            opt_d.zero_grad()
            backward(d_out["loss_d"], inputs=list(self.reward.parameters()))
            opt_d.step()
        self._iterations += 1
        g_out = self.generator_loss(batch, gen)  # against the updated discriminator
        for opt in (opt_g, *opt_q):
            opt.zero_grad()
        backward(g_out["loss_g"] + g_out["loss_q"], inputs=generator_params)
        for opt in (opt_g, *opt_q):
            opt.step()
        return {**d_out, **g_out}

    def training_step(self, batch: dict, batch_idx: int) -> None:
        if not batch["train"].any():
            return
        out = self.update(batch, self.optimizers(), backward=self.manual_backward)
        b = int(batch["train"].sum())
        self.log_dict(
            {f"train/{k}": v.detach() for k, v in out.items()},
            on_step=True,
            on_epoch=True,
            batch_size=b,
        )
        if self.learned_prior:  # where p(c) goes, per epoch
            prior = self.prior_logits.detach().softmax(-1)
            self.log_dict(
                {f"train/prior_class{c}": p for c, p in enumerate(prior)},
                on_epoch=True,
                on_step=False,
                batch_size=b,
            )

    def on_train_end(self) -> None:
        """The per-epoch health figure (``figures/training_health.png``), from the run's history."""
        from lightning.pytorch.loggers import MLFlowLogger

        from lightning_modules.logging_utils import log_figure
        from lightning_modules.plots.traffic import HEALTH_PANELS, training_health

        loggers = [lg for lg in self.trainer.loggers if isinstance(lg, MLFlowLogger)]
        if not loggers or not self.trainer.is_global_zero:
            return
        client, run_id = loggers[0].experiment, loggers[0].run_id
        epochs = {m.step: m.value for m in client.get_metric_history(run_id, "epoch")}
        history = {}
        for _, keys in HEALTH_PANELS:
            for key in keys:
                points = client.get_metric_history(run_id, key)
                history[key] = sorted((int(epochs.get(m.step, m.step)), m.value) for m in points)
        log_figure(self.trainer, training_health(history), "figures/training_health.png")

    def configure_optimizers(self):
        policy = [
            *self.policy.parameters(),
            *([self.log_policy_std] if self.hparams.learn_policy_std else []),
        ]
        optimizers = [
            torch.optim.Adam(policy, lr=self.hparams.lr),
            torch.optim.Adam(self.reward.parameters(), lr=self.hparams.disc_lr),
        ]
        if self.latent:
            inference = [*self.inference.parameters(), *self.learned_prior]
            optimizers.append(torch.optim.Adam(inference, lr=self.hparams.lr))
        return optimizers

    # ---- evaluation (Table 1) -------------------------------------------------------------------
    @torch.no_grad()
    def sample_rollouts(self, batch: dict, samples: int) -> torch.Tensor:
        """``[K, B, T, N, 4]``: mean-action rollouts for K samples of z from the prior."""
        return torch.stack(
            [self.rollout(batch, self.prior_sample(batch), sample=False)[0] for _ in range(samples)]
        )

    @torch.no_grad()
    def rollout_statistics(self, rollouts: torch.Tensor, batch: dict) -> dict[str, torch.Tensor]:
        """Per ego trajectory (flattened over K and the ego agents): ADE, FDE (min over K), speed
        min / max, bad final state, and the DHW / TTC values where defined."""
        ego = batch["train"]
        error = self.position_error(rollouts, batch["state"].unsqueeze(0))  # [K, B, T, N]
        ade = error.mean(2).min(0).values[ego]
        # aircraft: FDE on takeoffs only (landings all end on the runway, section 6.3)
        final = ego & batch["takeoff"] if self.aircraft else ego
        fde = error[:, :, -1].min(0).values[final]
        emergent = self.emergent_aircraft if self.aircraft else self.emergent
        return {"ade": ade, "fde": fde, **emergent(rollouts, batch)}

    @torch.no_grad()
    def emergent(self, states: torch.Tensor, batch: dict) -> dict[str, torch.Tensor]:
        """Emergent statistics of ego trajectories ``states [K, B, T, N, 4]`` among the expert others:
        speed min / max, bad final state, DHW, TTC, whether the trajectory ends in another lane
        than it starts, and (K > 1) whether an agent's K futures hold both a lane change and a
        lane keep (the paper's Figure 3 reading)."""
        ego = batch["train"]
        markings = batch["context"][0]
        k = states.shape[0]
        expert = batch["state"].unsqueeze(0).expand_as(states)
        combined = torch.where(ego[None, :, None, :, None], states, expert)
        alive = batch["alive"].unsqueeze(0).expand(k, -1, -1, -1)
        size = batch["size"][None, :, None].expand(k, -1, states.shape[2], -1, -1)
        speed = combined[..., 2:].norm(dim=-1)  # [K, B, T, N]
        ego_k = ego.unsqueeze(0).expand(k, -1, -1)
        final = combined[:, :, -1]
        bad = off_road(final, markings) | collisions(final, alive[:, :, -1], size[:, :, -1])
        dhw, ttc, _ = headways(combined, alive, size[..., 0], markings)
        ego_t = ego[None, :, None, :].expand_as(dhw)
        changed, through = self.lane_changes(states, batch)
        stats = {
            "speed_min": speed.min(2).values[ego_k],
            "speed_max": speed.max(2).values[ego_k],
            "bad_final": bad[ego_k].float(),
            "dhw": dhw[ego_t & torch.isfinite(dhw)],
            "ttc": ttc[ego_t & torch.isfinite(ttc)],
            "lane_change": changed[through].float(),
        }
        if k > 1:  # Figure 3's reading: do the K futures of one agent hold both modes?
            share = changed.float().mean(0)[through[0]]
            stats["lane_change_modes"] = ((share > 0) & (share < 1)).float()
        return stats

    @torch.no_grad()
    def emergent_aircraft(self, states: torch.Tensor, batch: dict) -> dict[str, torch.Tensor]:
        """Emergent statistics of aircraft trajectories ``states [K, B, T, N, 6]`` among the expert
        others (section 6.3): speed min / max (3-D, m/s), bad final state (below
        ``BAD_ALTITUDE`` m farther than ``BAD_DISTANCE`` m from the airport: going to zero
        altitude far from it), and at every step the distance (3-D, m) to the nearest other alive
        aircraft (``separation``) and the mean distance to all of them (``inter_agent``: Table 1's
        "avg. inter-agent dist.")."""
        ego = batch["train"]
        k = states.shape[0]
        expert = batch["state"].unsqueeze(0).expand_as(states)
        combined = torch.where(ego[None, :, None, :, None], states, expert)
        speed = combined[..., 3:].norm(dim=-1)  # [K, B, T, N]
        ego_k = ego.unsqueeze(0).expand(k, -1, -1)
        final = combined[:, :, -1]
        bad = (final[..., 2] < BAD_ALTITUDE) & (final[..., :2].norm(dim=-1) > BAD_DISTANCE)
        alive = batch["alive"].unsqueeze(0).expand(k, -1, -1, -1)
        position = torch.where(
            alive[..., None], combined[..., :3], torch.zeros_like(combined[..., :3])
        )
        gap = (position.unsqueeze(-2) - position.unsqueeze(-3)).norm(dim=-1)  # [K, B, T, N, N]
        others = alive.unsqueeze(-2) & ~torch.eye(
            gap.shape[-1], dtype=torch.bool, device=gap.device
        )
        nearest = gap.masked_fill(~others, float("inf")).min(-1).values  # [K, B, T, N]
        count = others.sum(-1)
        mean_gap = (gap * others).sum(-1) / count.clamp(min=1)
        ego_t = (ego[None, :, None, :] & alive).expand_as(nearest)
        return {
            "speed_min": speed.min(2).values[ego_k],
            "speed_max": speed.max(2).values[ego_k],
            "bad_final": bad[ego_k].float(),
            "separation": nearest[ego_t & torch.isfinite(nearest)],
            "inter_agent": mean_gap[ego_t & (count > 0)],
        }

    @staticmethod
    def lane_changes(states: torch.Tensor, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        """Whether each ego trajectory of ``states [K, B, T, N, 4]`` ends in another lane than it
        starts, ``[K, B, N]``, and which of them count: ego agents alive from the first to the
        last step (``through``, ``[K, B, N]``)."""
        ego, alive, markings = batch["train"], batch["alive"], batch["context"][0]
        through = (ego & alive[:, 0] & alive[:, -1]).unsqueeze(0).expand(states.shape[0], -1, -1)
        y = torch.where(ego[None, :, None], states[..., 1], batch["state"][None, ..., 1])
        changed = lane_index(y[:, :, -1], markings) != lane_index(y[:, :, 0], markings)
        return changed, through

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        if not batch["train"].any():
            return
        with torch.no_grad():
            gen = self.generate(batch)
            out = {**self.discriminator_loss(batch, gen), **self.generator_loss(batch, gen)}
            stats = self.rollout_statistics(
                self.sample_rollouts(batch, self.hparams.val_samples), batch
            )
        b = int(batch["train"].sum())
        self.log_dict({f"val/{k}": v for k, v in out.items()}, on_epoch=True, batch_size=b)
        self.log("val/ade_min", stats["ade"].mean(), on_epoch=True, batch_size=b, prog_bar=True)
        if stats["fde"].numel():  # aircraft: a batch may hold no takeoff
            self.log(
                "val/fde_min", stats["fde"].mean(), on_epoch=True, batch_size=stats["fde"].numel()
            )

    def on_test_epoch_start(self) -> None:
        self._test = {
            "model": {},
            "expert": {},
            "z": [],
            "style": [],
            "trajectory": [],
            "initial": [],
            "lane_change": [],
        }

    def test_step(self, batch: dict, batch_idx: int) -> None:
        if not batch["train"].any():
            return
        rollouts = self.sample_rollouts(batch, self.hparams.eval_samples)
        for key, value in self.rollout_statistics(rollouts, batch).items():
            self._test["model"].setdefault(key, []).append(value.cpu())
        emergent = self.emergent_aircraft if self.aircraft else self.emergent
        expert_stats = emergent(batch["state"].unsqueeze(0), batch)
        for key, value in expert_stats.items():
            self._test["expert"].setdefault(key, []).append(value.cpu())
        ego = batch["train"]
        own = None
        if self.latent:  # the expert's own z: how much of the trajectory does z carry?
            q = self.infer(batch)
            own = self.rollout(batch, self.posterior_latent(batch, q), sample=False)[0]
            error = self.position_error(own, batch["state"]).mean(1)[ego]
            self._test["model"].setdefault("ade_posterior", []).append(error.cpu())
            self._test["z"].append(q.loc[ego].cpu())
            if isinstance(q, MixedLatent) and not self.aircraft:  # lane changes: vehicles only
                self._test_classes(batch, q)
        # the data's side of the style measurement, whatever the model: the true styles
        self._test["style"].append(batch["style"][ego].cpu())
        if self.aircraft:
            self._test_aircraft(batch)
        else:
            self._test_vehicles(batch, own, expert_stats)

    def _test_classes(self, batch: dict, q: MixedLatent) -> None:
        """What the categorical part of z does: per class c, the lane-change rate of rollouts with
        c fixed (the Gaussian part from the prior; does pi act on c?), and q's likeliest class of
        each ego driver (does q give lane changers their own class?)."""
        rollouts, classes = self.class_rollouts(batch, 1)
        changed, through = self.lane_changes(rollouts, batch)
        for c in range(self.hparams.discrete_classes):
            rows = classes == c
            key = f"lane_change_rate_class{c}"
            self._test["model"].setdefault(key, []).append(
                changed[rows][through[rows]].float().cpu()
            )
        self._test.setdefault("z_class", []).append(q.logits.argmax(-1)[batch["train"]].cpu())

    @torch.no_grad()
    def class_rollouts(self, batch: dict, per_class: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean-action rollouts ``[C * per_class, B, T, N, S]`` with the class of z fixed in turn
        (``per_class`` draws of the Gaussian part from the prior for each), and each one's class."""
        dims, count = self.hparams.latent_dim, self.hparams.discrete_classes
        rollouts, labels = [], []
        for c in range(count):
            for _ in range(per_class):
                z = self.prior_sample(batch)
                z[..., dims:] = F.one_hot(torch.tensor(c), count).to(z)
                rollouts.append(self.rollout(batch, z, sample=False)[0])
                labels.append(c)
        return torch.stack(rollouts), torch.tensor(labels)

    def _test_aircraft(self, batch: dict) -> None:
        """The terminal-airspace test measurements: where the reward puts the pilot's recorded next
        position among the next positions around it (Figure 6's reading), for every generated
        aircraft alive at the first two steps, and a scene with a takeoff for Figures 4 and 6."""
        from lightning_modules.plots.aircraft import first_takeoff, reward_expert_percentile

        alive = batch["alive"]
        egos = batch["train"] & alive[:, 0] & alive[:, 1]
        for scene, agent in torch.nonzero(egos).tolist():
            self._test.setdefault("path_percentile", []).append(
                reward_expert_percentile(self, batch, scene, agent)
            )
        if "figure_batch" not in self._test:
            for scene in range(batch["train"].shape[0]):
                if first_takeoff(batch, scene) is not None:
                    self._test["figure_batch"] = {k: v[scene : scene + 1] for k, v in batch.items()}
                    break

    def _test_vehicles(self, batch: dict, own, expert_stats: dict) -> None:
        """The highway-only test measurements: lane changes from the expert's own z, the
        references of style_r2 (what the recorded trajectory shows, and its first state), the
        reward's lane and leader contrasts, and the scene for Figures 3 and 5."""
        ego = batch["train"]
        if own is not None:
            # does the policy act on what z knows? the lane changes of the rollouts from the
            # expert's own z, among the drivers who changed lanes (same agents, same order)
            changed, through = self.lane_changes(own.unsqueeze(0), batch)
            changed = changed[through].float()
            recall = changed[expert_stats["lane_change"] > 0]
            self._test["model"].setdefault("lane_change_posterior", []).append(changed.cpu())
            self._test["model"].setdefault("lane_change_recall", []).append(recall.cpu())
        self._test["lane_change"].append(batch["lane_change"][ego].cpu())
        self._test["trajectory"].append(
            trajectory_features(batch["state"], batch["alive"])[ego].cpu()
        )
        self._test["initial"].append(initial_features(batch["state"])[ego].cpu())
        from lightning_modules.plots.traffic import reward_lane_contrast, reward_leader_contrast

        for scene in torch.nonzero(batch["train"].any(-1))[:, 0].tolist():
            self._test.setdefault("lane_contrast", []).append(
                reward_lane_contrast(self, batch, scene)
            )
            leader = reward_leader_contrast(self, batch, scene)
            if leader is not None:
                self._test.setdefault("leader_contrast", []).append(leader)
        if "figure_batch" not in self._test:
            # a scene with a generated agent
            scene = int(torch.nonzero(batch["train"].any(-1))[0, 0])
            self._test["figure_batch"] = {k: v[scene : scene + 1] for k, v in batch.items()}

    def on_test_epoch_end(self) -> None:
        from lightning_modules.metrics.style_recovery import linear_auc, style_r2

        metrics = {}
        names = {  # k = eval_samples is a logged parameter, not part of the name
            "ade": "ade_min",
            "fde": "fde_min",
            "speed_min": "speed_min",
            "speed_max": "speed_max",
            "bad_final": "bad_final_rate",
            "dhw": "dhw_mean",
            "ttc": "ttc_mean",
            "lane_change": "lane_change_rate",
            "ade_posterior": "ade_posterior",
            "lane_change_modes": "lane_change_both_modes",
            "lane_change_posterior": "lane_change_rate_posterior",
            "lane_change_recall": "lane_change_recall_posterior",
            "separation": "separation_mean",
            "inter_agent": "inter_agent_distance_mean",
        }
        for source, prefix in (("model", "test/"), ("expert", "test/expert_")):
            for key, values in self._test[source].items():
                value = torch.cat(values)
                metrics[prefix + names.get(key, key)] = (
                    float(value.mean()) if value.numel() else float("nan")
                )
        if self._test["style"]:
            style = torch.cat(self._test["style"])
            names = getattr(self.trainer.datamodule, "style_names", None)
            names = names or [f"style{i}" for i in range(style.shape[1])]
            for source, suffix in (
                ("z", ""),
                ("trajectory", "_trajectory"),
                ("initial", "_initial"),
            ):
                if self._test[source]:
                    r2 = style_r2(torch.cat(self._test[source]), style)
                    for name, value in zip(names, r2):
                        metrics[f"test/style_r2{suffix}_{name}"] = float(value)
            # does z tell a lane-changing driver from a lane keeper? (the paper's Figure 3 reading)
            lane_change = (
                torch.cat(self._test["lane_change"]) if self._test["lane_change"] else None
            )
            for source, suffix in (("z", ""), ("initial", "_initial")):
                if self._test[source] and lane_change is not None:
                    auc = linear_auc(torch.cat(self._test[source]), lane_change)
                    metrics[f"test/lane_change_auc{suffix}"] = float(auc)
        if self._test.get("z_class") and self._test["lane_change"]:
            # per class of q: its share of the drivers and the drivers' recorded lane-change rate
            classes = torch.cat(self._test["z_class"])
            changed = torch.cat(self._test["lane_change"]).float()
            prior = self.prior_logits.detach().softmax(-1)
            for c in range(self.hparams.discrete_classes):
                chosen = classes == c
                metrics[f"test/class{c}_share"] = float(chosen.float().mean())
                metrics[f"test/class{c}_prior"] = float(prior[c])
                metrics[f"test/expert_lane_change_rate_class{c}"] = (
                    float(changed[chosen].mean()) if chosen.any() else float("nan")
                )
        for key in ("lane_contrast", "leader_contrast", "path_percentile"):
            if self._test.get(key):
                metrics[f"test/reward_{key}"] = float(sum(self._test[key]) / len(self._test[key]))
        self.log_dict(metrics)  # trainer.test() returns them
        if "figure_batch" in self._test:
            self._log_figures(self._test["figure_batch"])

    def _log_figures(self, batch: dict) -> None:
        from lightning_modules.logging_utils import log_figure
        from lightning_modules.plots.traffic import reward_heatmap, rollout_density

        rollouts = self.sample_rollouts(batch, 30)
        if self.aircraft:
            from lightning_modules.plots.aircraft import first_takeoff, reward_map, takeoff_rollouts

            agent = first_takeoff(batch)
            figure = takeoff_rollouts(rollouts, batch, agent)
            log_figure(self.trainer, figure, "figures/aircraft_takeoff_rollouts.png")
            log_figure(self.trainer, reward_map(self, batch, agent), "figures/aircraft_reward.png")
            return
        log_figure(self.trainer, rollout_density(rollouts, batch), "figures/traffic_rollouts.png")
        if self.hparams.discrete_classes:  # Figure 3 per class of z
            rollouts, classes = self.class_rollouts(batch, 10)
            figure = rollout_density(rollouts, batch, classes=classes)
            log_figure(self.trainer, figure, "figures/traffic_rollouts_by_class.png")
        log_figure(self.trainer, reward_heatmap(self, batch), "figures/traffic_reward.png")
