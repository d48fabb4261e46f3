"""Image likelihoods of the video world models, as NLL per frame (summed over pixels and channels).

Both omit the 0.5 log(2 pi) constant per value, as the authors' code does, so that the paper's
GECO targets C carry over (see :mod:`lightning_modules.objectives.geco`).

* :func:`gaussian_mixture_nll` (per frame) and :func:`gaussian_mixture_nll_map` (per pixel):
  p(o | s) = prod_pixels sum_k pi_k N(o; mu_k, sigma_k^2) (paper,
  section 3) with per-slot sigmas: asymmetric, sigma_1 = 0.09 for the first slot and 0.11 for the
  rest (appendix B.2, following MONet / GENESIS). ``mixture="channel"`` (the default) mixes the
  slots separately in each colour channel, as the authors' code does (its ``gmm_loglikelihood``
  takes the log-sum-exp over slots per channel): a pixel's red value may come from one slot and
  its green from another. ``mixture="pixel"`` mixes whole pixels, o the RGB vector, as the
  paper's equation, IODINE and GENESIS read. The two agree when the masks are one-hot.
* :func:`gaussian_nll`: a single Gaussian with fixed sigma (the VRNN baseline, sigma = 0.3).
"""

from __future__ import annotations

import math

import torch


def slot_log_sigmas(slots: int, first: float = 0.09, rest: float = 0.11) -> torch.Tensor:
    """[K] log sigma: ``first`` for slot 1, ``rest`` for slots 2..K."""
    return torch.tensor([math.log(first)] + [math.log(rest)] * (slots - 1))


MIXTURES = ("channel", "pixel")


def gaussian_mixture_nll_map(
    images: torch.Tensor,
    means: torch.Tensor,
    mask_logprobs: torch.Tensor,
    log_sigmas: torch.Tensor,
    mixture: str = "channel",
) -> torch.Tensor:
    """images [N, C, H, W], means [N, K, C, H, W], mask_logprobs [N, K, 1, H, W] (log-softmax over
    K), log_sigmas [K] -> NLL per pixel [N, H, W] (summed over its C values); ``mixture``
    ``"channel"`` or ``"pixel"`` (module docstring). Where in the frame a model pays its NLL."""
    if mixture not in MIXTURES:
        raise ValueError(f"mixture must be one of {MIXTURES}, got {mixture!r}")
    log_sigma = log_sigmas.to(means).view(1, -1, 1, 1, 1)
    normal_ll = -log_sigma - 0.5 * (images.unsqueeze(1) - means).pow(2) * torch.exp(
        -2.0 * log_sigma
    )
    if mixture == "pixel":
        normal_ll = normal_ll.sum(dim=2, keepdim=True)  # one Gaussian over the pixel's C values
    return -torch.logsumexp(mask_logprobs + normal_ll, dim=1).sum(dim=1)


def gaussian_mixture_nll(
    images: torch.Tensor,
    means: torch.Tensor,
    mask_logprobs: torch.Tensor,
    log_sigmas: torch.Tensor,
    mixture: str = "channel",
) -> torch.Tensor:
    """images [N, C, H, W], means [N, K, C, H, W], mask_logprobs [N, K, 1, H, W] (log-softmax over
    K), log_sigmas [K] -> NLL [N]: :func:`gaussian_mixture_nll_map` summed over the frame."""
    return gaussian_mixture_nll_map(images, means, mask_logprobs, log_sigmas, mixture).sum(
        dim=(1, 2)
    )


def gaussian_nll(images: torch.Tensor, means: torch.Tensor, sigma: float) -> torch.Tensor:
    """images, means [N, C, H, W] -> NLL [N] under N(means, sigma^2)."""
    return (math.log(sigma) + 0.5 * (images - means).pow(2) / sigma**2).sum(dim=(1, 2, 3))
