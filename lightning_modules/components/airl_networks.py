"""Policy, inference network and reward of latent multi-agent AIRL (paper, section 4.4), each on
its own :class:`~lightning_modules.components.social_encoder.SocialEncoder`.

* policy pi(a | s, z): an LSTM over the agent's state encodings, then a feed-forward net on
  [LSTM output, z] gives the mean of a unit-variance Gaussian over the normalised action
  (dl, dv). ``recurrent=False`` drops the LSTM (the "w/o lstm" ablation).
* inference q(z | tau): a separate LSTM reads the encodings in reverse; a feed-forward net maps its
  final state to the mean and log standard deviation of a Gaussian over z (and, with
  ``classes``, the logits of a categorical part beside it).
* reward r(s_t, s_t+1 | z): a feed-forward net on [encoding_t, encoding_t+1, z].

``**neighbourhood`` (``neighbours``, ``radius``, ``recompute``) goes to each encoder: None
attends to every agent.
Encodings are per agent: the LSTMs run over time for every agent of every scene at once
(``[B, T, N, E]`` is folded to ``B * N`` sequences).
"""

from __future__ import annotations

import torch
from torch import nn

from lightning_modules.components.mixed_latent import MixedLatent
from lightning_modules.components.mlp import mlp
from lightning_modules.components.social_encoder import SocialEncoder


def fold_agents(x: torch.Tensor) -> torch.Tensor:
    """``[B, T, N, E] -> [B * N, T, E]``."""
    b, t, n, e = x.shape
    return x.permute(0, 2, 1, 3).reshape(b * n, t, e)


def unfold_agents(x: torch.Tensor, b: int, n: int) -> torch.Tensor:
    """``[B * N, T, E] -> [B, T, N, E]``."""
    return x.reshape(b, n, x.shape[1], x.shape[2]).permute(0, 2, 1, 3)


class LatentPolicy(nn.Module):
    def __init__(
        self,
        context_dim: int,
        latent_dim: int,
        action_dim: int = 4,
        hidden: int = 64,
        recurrent: bool = True,
        **neighbourhood,
    ) -> None:
        super().__init__()
        self.encoder = SocialEncoder(context_dim, hidden=hidden, **neighbourhood)
        self.recurrent = recurrent
        self.lstm = nn.LSTM(self.encoder.out_dim, hidden, batch_first=True) if recurrent else None
        in_dim = hidden if recurrent else self.encoder.out_dim
        self.head = mlp(in_dim + latent_dim, (hidden, hidden), action_dim)
        self.latent_dim = latent_dim

    def step(self, encoding: torch.Tensor, z: torch.Tensor | None, memory=None):
        """One step for every agent: ``encoding [B, N, E]``, ``z [B, N, Z]`` -> mean action
        ``[B, N, A]`` and the new LSTM memory."""
        b, n, e = encoding.shape
        feats = encoding.reshape(b * n, 1, e)
        if self.lstm is not None:
            feats, memory = self.lstm(feats, memory)
        feats = feats.reshape(b, n, -1)
        if self.latent_dim:
            feats = torch.cat([feats, z], -1)
        return self.head(feats), memory

    def sequence(self, encodings: torch.Tensor, z: torch.Tensor | None) -> torch.Tensor:
        """Teacher-forced means for a whole sequence: ``encodings [B, T, N, E]`` -> ``[B, T, N, A]``."""
        b, t, n, _ = encodings.shape
        feats = fold_agents(encodings)
        if self.lstm is not None:
            feats, _ = self.lstm(feats)
        feats = unfold_agents(feats, b, n)
        if self.latent_dim:
            feats = torch.cat([feats, z.unsqueeze(1).expand(b, t, n, -1)], -1)
        return self.head(feats)


class InferenceNetwork(nn.Module):
    """q(z | tau): a reverse LSTM over each agent's encodings (section 4.4), optionally with the
    agent's normalised actions beside them (``action_dim`` > 0: tau = {(s_t, a_t)}, section 4.2),
    and optionally a categorical part of z beside the Gaussian one (``classes`` > 0:
    :class:`~lightning_modules.components.mixed_latent.MixedLatent`)."""

    def __init__(
        self,
        context_dim: int,
        latent_dim: int,
        hidden: int = 64,
        action_dim: int = 0,
        classes: int = 0,
        temperature: float = 1.0,
        **neighbourhood,
    ) -> None:
        super().__init__()
        self.encoder = SocialEncoder(context_dim, hidden=hidden, **neighbourhood)
        self.action_dim = action_dim
        self.latent_dim, self.classes, self.temperature = latent_dim, classes, temperature
        self.lstm = nn.LSTM(self.encoder.out_dim + action_dim, hidden, batch_first=True)
        self.head = mlp(hidden, (hidden,), 2 * latent_dim + classes)

    def forward(self, encodings: torch.Tensor) -> torch.distributions.Normal | MixedLatent:
        """``encodings [B, T, N, E (+ A)]`` of whole trajectories (with the actions concatenated
        when ``action_dim`` > 0) -> q(z | tau) with batch shape ``[B, N]``."""
        b, t, n, _ = encodings.shape
        _, (h, _) = self.lstm(fold_agents(encodings).flip(1))  # reverse in time
        out = self.head(h[-1]).reshape(b, n, -1)
        mean, log_std, logits = out.split([self.latent_dim, self.latent_dim, self.classes], -1)
        scale = log_std.clamp(-5.0, 2.0).exp()
        if self.classes:
            return MixedLatent(mean, scale, logits, self.temperature)
        return torch.distributions.Normal(mean, scale)


class RewardNetwork(nn.Module):
    def __init__(
        self, context_dim: int, latent_dim: int, hidden: int = 64, **neighbourhood
    ) -> None:
        super().__init__()
        self.encoder = SocialEncoder(context_dim, hidden=hidden, **neighbourhood)
        self.head = mlp(2 * self.encoder.out_dim + latent_dim, (hidden, hidden), 1)
        self.latent_dim = latent_dim

    def forward(self, encodings: torch.Tensor, z: torch.Tensor | None) -> torch.Tensor:
        """``encodings [B, T, N, E]`` -> ``r(s_t, s_t+1) [B, T-1, N]``."""
        pairs = torch.cat([encodings[:, :-1], encodings[:, 1:]], -1)
        if self.latent_dim:
            pairs = torch.cat([pairs, z.unsqueeze(1).expand(*pairs.shape[:-1], -1)], -1)
        return self.head(pairs).squeeze(-1)
