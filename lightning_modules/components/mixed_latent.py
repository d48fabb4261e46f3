"""A latent z with a continuous and a categorical part: z = [z_c, onehot(c)].

The MA-AIRL paper's z is continuous, with the standard normal prior (section 4.2). A manoeuvre such
as a lane change is a discrete choice (change left, keep, change right) made once per trajectory,
and a continuous z carries it only as a tendency (docs/results/maairl_traffic.md: the recall of a
lane change from the agent's own z is 0.2-0.3, against 0.98 with the recorded manoeuvre as z).
This distribution adds c ~ Cat(pi) beside the Gaussian part, as a configured extension:

* q(z | tau) = N(z_c; mu, diag(sigma^2)) Cat(c; softmax(l)), the two parts independent;
* p(z) = N(0, I) Cat(c; softmax(l_p)), l_p fixed at 0 (uniform) or learned (the prior then moves to
  the average of q's class probabilities, the KL's minimiser over l_p);
* KL(q || p) is the sum of the Gaussian KL per dimension and the categorical KL
  sum_c q_c (log q_c - log p_c), both in closed form;
* the reparameterised draw takes the class by the straight-through Gumbel-softmax (Jang et al.
  2017): one-hot forward, the relaxed sample's gradient (temperature ``tau``) backward.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


class MixedLatent:
    """q(z | tau) over z = [z_c (``loc.shape[-1]`` dims), onehot(c) (``logits.shape[-1]``)].

    Args:
        loc: the Gaussian part's mean ``[..., D]``.
        scale: its std ``[..., D]`` (> 0).
        logits: the class logits ``[..., C]``.
        temperature: the Gumbel-softmax temperature of :meth:`rsample`'s backward pass.
    """

    def __init__(
        self, loc: torch.Tensor, scale: torch.Tensor, logits: torch.Tensor, temperature: float = 1.0
    ) -> None:
        if loc.shape != scale.shape or loc.shape[:-1] != logits.shape[:-1]:
            raise ValueError(
                f"loc {tuple(loc.shape)}, scale {tuple(scale.shape)} and logits "
                f"{tuple(logits.shape)} must share their batch shape (and loc, scale their last)"
            )
        if temperature <= 0:
            raise ValueError(f"the Gumbel-softmax temperature must be > 0, got {temperature}")
        self.gaussian = torch.distributions.Normal(loc, scale)
        self.logits = logits.log_softmax(-1)
        self.temperature = temperature

    @property
    def probs(self) -> torch.Tensor:
        return self.logits.exp()

    @property
    def loc(self) -> torch.Tensor:
        """The posterior mean ``[..., D + C]``: Gaussian mean and class probabilities (the
        features the style and lane-change read-outs use)."""
        return torch.cat([self.gaussian.loc, self.probs], -1)

    @property
    def mode(self) -> torch.Tensor:
        """The most probable z ``[..., D + C]``: Gaussian mean and the one-hot of the likeliest class."""
        onehot = F.one_hot(self.logits.argmax(-1), self.logits.shape[-1]).to(self.gaussian.loc)
        return torch.cat([self.gaussian.loc, onehot], -1)

    def rsample(self) -> torch.Tensor:
        """A reparameterised draw ``[..., D + C]`` (straight-through Gumbel-softmax for the class)."""
        onehot = F.gumbel_softmax(self.logits, tau=self.temperature, hard=True)
        return torch.cat([self.gaussian.rsample(), onehot], -1)

    def kl_terms(self, prior_logits: torch.Tensor) -> torch.Tensor:
        """KL(q || p) ``[..., D + 1]``: per Gaussian dimension against N(0, 1), and, last, the
        categorical part's against Cat(softmax(``prior_logits [C]``))."""
        standard = torch.distributions.Normal(
            torch.zeros_like(self.gaussian.loc), torch.ones_like(self.gaussian.scale)
        )
        gaussian = torch.distributions.kl_divergence(self.gaussian, standard)
        categorical = (self.probs * (self.logits - prior_logits.log_softmax(-1))).sum(-1)
        return torch.cat([gaussian, categorical[..., None]], -1)


def sample_prior(
    shape: tuple[int, ...], dims: int, prior_logits: torch.Tensor | None, device=None
) -> torch.Tensor:
    """z ~ p(z) ``[*shape, dims + C]``: N(0, I) over ``dims`` and, with ``prior_logits [C]``, the
    one-hot of c ~ Cat(softmax(prior_logits)) beside it."""
    z = torch.randn(*shape, dims, device=device)
    if prior_logits is None or prior_logits.numel() == 0:
        return z
    classes = torch.distributions.Categorical(logits=prior_logits.detach()).sample(shape)
    return torch.cat([z, F.one_hot(classes, prior_logits.numel()).to(z)], -1)
