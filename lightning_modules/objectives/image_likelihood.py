"""Image likelihoods of the video world models, as NLL per frame (summed over pixels and channels).

Both omit the 0.5 log(2 pi) constant per value, as the authors' code does, so that the paper's
GECO targets C carry over (see :mod:`lightning_modules.objectives.geco`).

* :func:`gaussian_mixture_nll`: p(o | s) = prod_pixels sum_k pi_k N(o; mu_k, sigma_k^2) (paper,
  section 3) with per-slot sigmas: asymmetric, sigma_1 = 0.09 for the first slot and 0.11 for the
  rest (appendix B.2, following MONet / GENESIS).
* :func:`gaussian_nll`: a single Gaussian with fixed sigma (the VRNN baseline, sigma = 0.3).
"""

from __future__ import annotations

import math

import torch


def slot_log_sigmas(slots: int, first: float = 0.09, rest: float = 0.11) -> torch.Tensor:
    """[K] log sigma: ``first`` for slot 1, ``rest`` for slots 2..K."""
    return torch.tensor([math.log(first)] + [math.log(rest)] * (slots - 1))


def gaussian_mixture_nll(
    images: torch.Tensor, means: torch.Tensor, mask_logprobs: torch.Tensor, log_sigmas: torch.Tensor
) -> torch.Tensor:
    """images [N, C, H, W], means [N, K, C, H, W], mask_logprobs [N, K, 1, H, W] (log-softmax over
    K), log_sigmas [K] -> NLL [N]."""
    log_sigma = log_sigmas.to(means).view(1, -1, 1, 1, 1)
    normal_ll = -log_sigma - 0.5 * (images.unsqueeze(1) - means).pow(2) * torch.exp(
        -2.0 * log_sigma
    )
    return -torch.logsumexp(mask_logprobs + normal_ll, dim=1).sum(dim=(1, 2, 3))


def gaussian_nll(images: torch.Tensor, means: torch.Tensor, sigma: float) -> torch.Tensor:
    """images, means [N, C, H, W] -> NLL [N] under N(means, sigma^2)."""
    return (math.log(sigma) + 0.5 * (images - means).pow(2) / sigma**2).sum(dim=(1, 2, 3))
