"""Action-conditional VRNN (Chung et al. 2015), the world-model paper's baseline without object
discovery (appendix A.1; resembles SVG-LP).

Per frame t, with LSTM state h_t-1 and the previous action a_t-1 (zeros at t = 0):

    phi_x = encoder(o_t)                               (component encoder, 256)
    q(z_t | o_<=t) = N(MLP([a_t-1, phi_x, h_t-1]))     (posterior)
    p(z_t | o_<t)  = N(MLP([a_t-1, h_t-1]))            (learned prior)
    o_t ~ N(decoder([phi_z(z_t), h_t-1]), 0.3^2)       (spatial broadcast decoder, RGB only)
    h_t = LSTM([phi_x, phi_z(z_t)], h_t-1)

Training is the conditional-VAE objective on every frame of the clip (the posterior sees all of
them), with GECO on the reconstruction like the other models. Rollouts sample z from the prior
and feed the decoded frame back through the encoder.

Health: ``train/encoder_spread`` is phi_x's standard deviation over the clips of a batch (mean
over frames and features). Near 0, every frame gets the same features: the encoder's ELUs sit in
their saturation at -1, where the gradient exp(x) vanishes, no frame reaches the posterior or the
LSTM, the KL goes to 0 and the decoder draws one frame for every clip. It happened to one seed of
three in the per-pixel Table 1 sweep (docs/results/ocssm_video.md).
"""

from __future__ import annotations

import torch
from jsonargparse.typing import PositiveInt
from torch import nn
from torch.distributions import Normal, kl_divergence

from lightning_modules.components.broadcast_decoder import SpatialBroadcastDecoder
from lightning_modules.components.component_encoder import ComponentEncoder
from lightning_modules.components.mlp import mlp
from lightning_modules.components.variance import softplus_std
from lightning_modules.objectives.image_likelihood import gaussian_nll
from lightning_modules.video_world_model import VideoWorldModel


class ConditionalVRNN(VideoWorldModel):
    """The conditional VRNN baseline (appendix A.1).

    The arguments shared by the video world models are :class:`VideoWorldModel`'s.

    Args:
        latent_dim: size of z (paper: 64).
        hidden: width of every MLP and of the LSTM (paper: 256).
        image_size: frame side in pixels; must match the data.
        action_dim: size of the action; must match the data.
        decoder_channels: the broadcast decoder's conv width.
        decoder_kernel: the decoder's convolution size.
        sigma: the image likelihood's fixed standard deviation (paper: 0.3).
    """

    def __init__(
        self,
        latent_dim: PositiveInt = 64,
        hidden: PositiveInt = 256,
        image_size: PositiveInt = 64,
        action_dim: PositiveInt = 4,
        decoder_channels: PositiveInt = 32,
        decoder_kernel: PositiveInt = 5,
        sigma: float = 0.3,
        **shared,
    ) -> None:
        super().__init__(**shared)
        self.save_all_hyperparameters()
        self.encoder = ComponentEncoder(image_size, hidden)
        self.posterior_net = mlp(action_dim + 2 * hidden, [hidden], 2 * latent_dim, nn.ELU)
        self.prior_net = mlp(action_dim + hidden, [hidden], 2 * latent_dim, nn.ELU)
        self.embed_z = nn.Sequential(mlp(latent_dim, [hidden], hidden, nn.ELU), nn.ELU())
        self.decoder = SpatialBroadcastDecoder(
            2 * hidden, image_size, decoder_channels, kernel_size=decoder_kernel
        )
        self.lstm = nn.LSTMCell(2 * hidden, hidden)

    @staticmethod
    def gaussian(params: torch.Tensor) -> Normal:
        mean, raw = params.chunk(2, dim=-1)
        return Normal(mean, softplus_std(raw))

    def previous_action(self, actions: torch.Tensor, t: int) -> torch.Tensor:
        return actions[:, t - 1] if t > 0 else torch.zeros_like(actions[:, 0])

    def step(self, phi_x: torch.Tensor | None, action: torch.Tensor, state):
        """One frame before the LSTM update: (mean image, posterior (None without phi_x), prior,
        phi_z); z comes from the posterior when there is one, else from the prior."""
        h, c = state
        prior = self.gaussian(self.prior_net(torch.cat([action, h], dim=-1)))
        posterior = (
            None
            if phi_x is None
            else self.gaussian(self.posterior_net(torch.cat([action, phi_x, h], dim=-1)))
        )
        z = (posterior or prior).rsample()
        phi_z = self.embed_z(z)
        mean, _ = self.decoder(torch.cat([phi_z, h], dim=-1))
        return mean, posterior, prior, phi_z

    def initial_state(self, batch: int, device, dtype):
        zeros = torch.zeros(batch, self.hparams.hidden, device=device, dtype=dtype)
        return zeros, zeros.clone()

    def filter(self, images: torch.Tensor, actions: torch.Tensor, frames: int):
        """The first ``frames`` frames, each seen: per frame the mean image decoded from a
        posterior sample, the posterior and the prior; the LSTM state after the last frame; and
        the encoder's features of every frame, [frames, B, hidden]."""
        state = self.initial_state(images.shape[0], images.device, images.dtype)
        means, posteriors, priors, features = [], [], [], []
        for t in range(frames):
            phi_x = self.encoder(images[:, t])
            features.append(phi_x)
            mean, posterior, prior, phi_z = self.step(
                phi_x, self.previous_action(actions, t), state
            )
            state = self.lstm(torch.cat([phi_x, phi_z], dim=-1), state)
            means.append(mean)
            posteriors.append(posterior)
            priors.append(prior)
        return means, posteriors, priors, state, torch.stack(features)

    def loss(self, images: torch.Tensor, actions: torch.Tensor, horizon: int, step: int) -> dict:
        frames = self.hparams.context + horizon
        means, posteriors, priors, _, features = self.filter(images, actions, frames)
        total, nlls, kls = images.new_zeros(()), [], []
        for t in range(frames):
            nll = gaussian_nll(images[:, t], means[t], self.hparams.sigma)
            kl = kl_divergence(posteriors[t], priors[t]).sum(dim=-1)
            total = total + kl.mean() + self.geco.reconstruction_term(nll.mean(), step)
            nlls.append(nll.mean())
            kls.append(kl.mean())
        out = {
            "loss": total,
            "nll_per_frame": torch.stack(nlls).mean(),
            "kl": torch.stack(kls).sum(),
        }
        if images.shape[0] > 1:  # a spread over clips needs two
            out["encoder_spread"] = features.detach().std(dim=1).mean()
        return out

    @torch.no_grad()
    def filtered_frames(self, images: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Every frame [B, T, 3, H, W] decoded from its posterior, each frame seen (as in
        training): what the decoder draws when the model knows the answer."""
        means, _, _, _, _ = self.filter(images, actions, images.shape[1])
        return torch.stack(means, 1).clamp(0.0, 1.0)

    @torch.no_grad()
    def sample_rollouts(
        self, images: torch.Tensor, actions: torch.Tensor, horizon: int, samples: int
    ) -> torch.Tensor:
        b = images.shape[0]
        context = self.hparams.context
        _, _, _, state, _ = self.filter(images, actions, context)
        state = tuple(s.repeat_interleave(samples, dim=0) for s in state)
        acts = actions.repeat_interleave(samples, dim=0)
        future = []
        for t in range(context, context + horizon):
            mean, _, _, phi_z = self.step(None, acts[:, t - 1], state)
            state = self.lstm(torch.cat([self.encoder(mean), phi_z], dim=-1), state)
            future.append(mean.view(b, samples, *mean.shape[1:]))
        return torch.stack(future, dim=2)
