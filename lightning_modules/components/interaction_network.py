"""Action-conditional interaction network of the world model's dynamics (paper, appendix A,
"Interaction network"): per slot k,

    s~_<=t-1 = f_o(s_<=t-1),  s~_t-1 = GRU(s~_<=t-1)            (history embedding)
    a~ = f_a(a_t-1),  s~_act = f_act-att(e) * e,  e = f_act-eff(s~_t-1, a~)   (action effect)
    s_interact^k = sum_{i != k} f_obj-att(e_ik) * e_ik,  e_ik = f_obj-eff(s~_act^i, s~_act^k)
    s^_t-1 = f_comb(s~_act^k, s_interact^k) -> mean mu_t (shared by the discovery prior and the
    dynamics model) and the raw dynamics variance (softplus -> sigma_D^2).

Vectorised over slots; permuting the slots permutes every output (a test checks it). The GRU runs
incrementally: ``state`` is its hidden state after the previous step, which equals running it over
the whole history as the appendix writes it.
"""

from __future__ import annotations

import torch
from torch import nn


class InteractionNetwork(nn.Module):
    def __init__(
        self,
        latent_dim: int,
        action_dim: int = 4,
        hidden: int = 128,
        action_hidden: int = 32,
        pair_hidden: int = 256,
        combine_hidden: int = 256,
    ) -> None:
        super().__init__()
        self.hidden = hidden
        self.embed = nn.Sequential(nn.Linear(latent_dim, hidden), nn.ELU())
        self.history = nn.GRUCell(hidden, hidden)
        self.action = nn.Sequential(nn.Linear(action_dim, action_hidden), nn.ELU())
        self.action_effect = nn.Sequential(nn.Linear(hidden + action_hidden, hidden), nn.ELU())
        self.action_attention = nn.Sequential(nn.Linear(hidden, 1), nn.Sigmoid())
        self.pair_effect = nn.Sequential(nn.Linear(2 * hidden, pair_hidden), nn.ELU())
        self.pair_attention = nn.Sequential(nn.Linear(pair_hidden, 1), nn.Sigmoid())
        self.combine = nn.Sequential(nn.Linear(hidden + pair_hidden, combine_hidden), nn.ELU())
        self.mean = nn.Linear(combine_hidden, latent_dim)
        self.raw_variance = nn.Linear(combine_hidden, latent_dim)

    def initial_state(self, batch: int, slots: int, device=None, dtype=None) -> torch.Tensor:
        return torch.zeros(batch, slots, self.hidden, device=device, dtype=dtype)

    def forward(
        self, z: torch.Tensor, action: torch.Tensor, state: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """z [B, K, D] (slots at t-1), action [B, A] (a_t-1), state [B, K, hidden] ->
        (mean [B, K, D], raw variance [B, K, D], new state)."""
        b, k, _ = z.shape
        history = self.history(self.embed(z).reshape(b * k, -1), state.reshape(b * k, -1)).view(
            b, k, -1
        )
        a = self.action(action).unsqueeze(1).expand(b, k, -1)
        effect = self.action_effect(torch.cat([history, a], dim=-1))
        acted = self.action_attention(effect) * effect  # [B, K, hidden]
        pairs = torch.cat(
            [acted.unsqueeze(1).expand(b, k, k, -1), acted.unsqueeze(2).expand(b, k, k, -1)], dim=-1
        )
        # pairs[:, k, i] = (s~_act^i, s~_act^k): the effect of slot i on slot k
        pair_effect = self.pair_effect(pairs)
        weight = self.pair_attention(pair_effect) * (
            1.0 - torch.eye(k, device=z.device, dtype=z.dtype)
        ).view(1, k, k, 1)
        interaction = (weight * pair_effect).sum(dim=2)
        combined = self.combine(torch.cat([acted, interaction], dim=-1))
        return self.mean(combined), self.raw_variance(combined), history
