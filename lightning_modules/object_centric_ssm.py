"""The object-centric state space model of "A Symmetric and Object-Centric World Model for
Stochastic Environments" (section 3, appendix A), trained with best-of-many-rollouts (BMR, eq. 3)
and GECO (appendix B.1); its OP3-style baseline is configuration.

Per clip of T context and H rollout frames, K slots of D dims:

* Discovery (t < T), iterative amortized inference: an initial guess lambda^(1) -- (mu_0,
  sigma_O^2) at t = 0, (mu_t,O, sigma_O^2) later, mu_t,O from the interaction network on s_t-1,
  a_t-1 -- refined I times by the refinement network; each step's loss L^(i)_t,o.d. (eq. 2) =
  NLL(o_t | s^(i)) + KL(N(lambda^(i)) || p_O), weighted by i / I (eq. 3). The discovery prior is
  N(0, 1) at t = 0 and p_O = N(mu_t,O, sigma_O^2) after, sigma_O^2 one static learned variance
  shared by slots and steps (Table 2).
* Dynamics (t >= T): p_D = N(mu_t,O, sigma_t,D^2), the same interaction network's mean plus its
  variance head. J rollouts share the context sample and run batched; BMR keeps the rollout with
  the best summed future log-likelihood (eq. 3), the gradient flowing through it alone
  (:func:`~lightning_modules.objectives.best_of_many.best_of_many`, reduction ``ids`` with alpha
  = 1/J, the same reducer as I-SNN's IDS).
* GECO replaces every NLL by softplus(zeta) (NLL - C) (appendix B.1); the rollout term sums the
  per-frame constraint over the H future frames as the appendix's equation writes it.

Variants (``discovery_prior``, ``rollout_objective``):

* ours: ``static`` + ``best``.
* OP3-style: ``dynamics`` + ``mean``: the dynamics prior N(mu_t,O, sigma_t,D^2) in the KL of eq. 2
  and as the initial guess (one shared variance for discovery and dynamics) and the mean
  reconstruction over the rollouts instead of BMR. OP3's deterministic RSSM path is not modelled.

Variances are parameterised as in the authors' code: std = sqrt(softplus(raw) + 1e-5).
Actions: the data set stores the commanded actions and executed noisy ones, so the model is given
a_t-1 as commanded (the paper adds N(0, 0.05^2) noise to BAIR's actions; same effect).
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from jsonargparse.typing import PositiveInt
from lightning.pytorch.utilities import rank_zero_info
from torch import nn
from torch.distributions import Normal, kl_divergence

from lightning_modules.components.broadcast_decoder import SpatialBroadcastDecoder
from lightning_modules.components.interaction_network import InteractionNetwork
from lightning_modules.components.refinement_network import RefinementNetwork, refinement_inputs
from lightning_modules.components.variance import raw_for_std, softplus_std
from lightning_modules.components.weight_init import xavier_normal_small
from lightning_modules.discovery_state import DISCOVERY_PARTS, discovery_weights
from lightning_modules.objectives.best_of_many import best_of_many
from lightning_modules.objectives.image_likelihood import (
    MIXTURES,
    gaussian_mixture_nll,
    slot_log_sigmas,
)
from lightning_modules.objectives.schedule import check_schedule, schedule_value
from lightning_modules.pretrained_part import PretrainedPart
from lightning_modules.video_world_model import VideoWorldModel


class ObjectCentricSSM(PretrainedPart, VideoWorldModel):
    """The object-centric SSM (ours) and its OP3-style variant.

    The arguments shared by the video world models are :class:`VideoWorldModel`'s.

    Args:
        slots: K, slots per frame (paper: 6).
        latent_dim: D, dimensions per slot (paper: 64).
        image_size: frame side in pixels (64 at paper scale); must match the data.
        action_dim: size of the action; must match the data.
        refinement_steps: [I at t = 0, I at 0 < t < T] (authors' code: [4, 2]).
        decoder_channels: the broadcast decoder's conv width (paper: 32).
        decoder_kernel: the decoder's convolution size (paper: 5).
        decoder_first_layer: ``tiled`` (one convolution over [tiled z, coordinates], the authors'
            parametrisation) or ``factorised`` (the same function as Linear(z) + conv(coordinates),
            which Adam moves differently; see
            :mod:`lightning_modules.components.broadcast_decoder`).
        refinement_channels: the refinement network's conv width (paper: 32).
        refinement_kernel: the refinement convolutions' size (appendix table: 3; authors' code: 5).
        hidden: refinement LSTM and interaction-network width (paper: 128).
        slot_sigmas: (sigma for slot 1, for the rest) of the mixture likelihood (0.09, 0.11).
        mixture: how the likelihood mixes the slots (section 3's p(o | s)): ``channel`` (each
            colour channel its own mixture, as the authors' code computes it) or ``pixel`` (one
            mixture of RGB Gaussians per pixel, as the paper's equation, IODINE and GENESIS
            read); :mod:`lightning_modules.objectives.image_likelihood`.
        discovery_prior: ``static`` (ours, sigma_O^2) or ``dynamics`` (OP3-style, sigma_D^2).
        rollout_objective: ``best`` (BMR) or ``mean`` (OP3-style).
        train_rollouts: J as a schedule [[step, J], ...] (paper: 5, then 10 for the last 25k steps).
        eval_chunk: futures decoded at once at test time (memory).
        channels_last: run the decoder's and refinement network's convolutions on NHWC tensors:
            the same values, faster on CPU (``benchmarks/world_model_step.py``).
        weight_init: ``pytorch`` (each layer's default) or ``xavier_small`` (normal Xavier with
            gain 0.02 and zero biases on the decoder, refinement and dynamics layers, as the
            authors' code initialises them; :mod:`lightning_modules.components.weight_init`).
        discovery_std_init: the discovery posterior's standard deviation sigma_O at the start of
            training (section 3: sigma_O^2 is one static learned variance, and lambda_0's
            variance). ``None``: raw variance 1, sigma_O = 1.15, as the authors' code starts it,
            wider than the t = 0 prior N(0, 1); a small value (0.05) lets the first posteriors'
            samples carry what the refinement network puts in their means.
        kl_weight: the weight of eq. 2's KL term as a schedule [[step, weight], ...] (default
            [[0, 1]], the paper's objective). A KL warm-up such as [[0, 0], [2000, 1]] lets the
            posteriors narrow before the decoder has learnt to draw anything from them.
        discovery_from: a file holding a trained discovery (``scripts/discovery_probe.py``'s state,
            or a checkpoint of this model) whose decoder, refinement network and lambda_0 start
            this model; the dynamics and GECO start afresh. Read weights-only before any data is
            generated, and refused, naming the options to match, if its shapes differ from this
            model's (:mod:`lightning_modules.discovery_state`). A resumed fit (``--ckpt_path``)
            does not read it: its checkpoint holds these weights as trained since. ``None``:
            everything from ``weight_init``, as the paper trains it.
    """

    def __init__(
        self,
        slots: PositiveInt = 6,
        latent_dim: PositiveInt = 64,
        image_size: PositiveInt = 64,
        action_dim: PositiveInt = 4,
        refinement_steps: tuple[int, int] = (4, 2),
        decoder_channels: PositiveInt = 32,
        decoder_kernel: PositiveInt = 5,
        decoder_first_layer: Literal["factorised", "tiled"] = "factorised",
        refinement_channels: PositiveInt = 32,
        refinement_kernel: PositiveInt = 3,
        hidden: PositiveInt = 128,
        slot_sigmas: tuple[float, float] = (0.09, 0.11),
        mixture: Literal["channel", "pixel"] = "channel",
        discovery_prior: Literal["static", "dynamics"] = "static",
        rollout_objective: Literal["best", "mean"] = "best",
        train_rollouts: list[list[int]] | None = None,
        eval_chunk: PositiveInt = 25,
        weight_init: Literal["pytorch", "xavier_small"] = "pytorch",
        channels_last: bool = True,
        discovery_std_init: float | None = None,
        kl_weight: list[list[float]] | None = None,
        discovery_from: str | None = None,
        **shared,
    ) -> None:
        super().__init__(**shared)
        self.save_all_hyperparameters()
        if len(refinement_steps) != 2 or min(refinement_steps) < 1:
            raise ValueError(
                f"model.refinement_steps must be [I_0, I_t] with both >= 1, got {refinement_steps}"
            )
        if discovery_prior not in ("static", "dynamics"):
            raise ValueError(
                f"model.discovery_prior must be 'static' or 'dynamics', got {discovery_prior!r}"
            )
        if rollout_objective not in ("best", "mean"):
            raise ValueError(
                f"model.rollout_objective must be 'best' or 'mean', got {rollout_objective!r}"
            )
        if mixture not in MIXTURES:
            raise ValueError(f"model.mixture must be one of {MIXTURES}, got {mixture!r}")
        if len(slot_sigmas) != 2 or min(slot_sigmas) <= 0:
            raise ValueError(
                f"model.slot_sigmas must be [sigma_1, sigma_2:K], both > 0, got {slot_sigmas}"
            )
        if weight_init not in ("pytorch", "xavier_small"):
            raise ValueError(
                f"model.weight_init must be 'pytorch' or 'xavier_small', got {weight_init!r}"
            )
        self.kl_schedule = check_schedule(kl_weight or [[0, 1.0]], "model.kl_weight", minimum=0)
        self.rollout_schedule = check_schedule(
            train_rollouts or [[0, 5]], "model.train_rollouts (J)", minimum=1
        )
        self.decoder = SpatialBroadcastDecoder(
            latent_dim,
            image_size,
            decoder_channels,
            kernel_size=decoder_kernel,
            first_layer=decoder_first_layer,
            channels_last=channels_last,
        )
        self.refinement = RefinementNetwork(
            latent_dim,
            image_size,
            refinement_channels,
            hidden,
            refinement_kernel,
            channels_last=channels_last,
        )
        self.dynamics = InteractionNetwork(latent_dim, action_dim, hidden)
        if weight_init == "xavier_small":
            for net in (self.decoder, self.refinement, self.dynamics):
                xavier_normal_small(net)
        # lambda_0 = (mu_0, raw sigma_O^2): the t = 0 guess; its variance is the static sigma_O^2
        self.initial_mean = nn.Parameter(torch.zeros(latent_dim))
        if discovery_std_init is not None and discovery_std_init <= 0.0032:
            raise ValueError(
                f"model.discovery_std_init must be above 0.0032 (the variance floor's std) "
                f"or null (the authors' start), got {discovery_std_init}"
            )
        raw = 1.0 if discovery_std_init is None else raw_for_std(discovery_std_init)
        self.discovery_raw_variance = nn.Parameter(torch.full((latent_dim,), raw))
        self.register_buffer("log_sigmas", slot_log_sigmas(slots, *slot_sigmas), persistent=False)

    # -- a trained discovery to start from ---------------------------------------------------------
    pretrained_option = "discovery_from"  # loaded once per fit (PretrainedPart)

    def load_part(self, path: str) -> None:
        """Copy the decoder, refinement network and lambda_0 saved at ``path`` into this model."""
        field = "model.init_args.discovery_from"
        saved, origin = discovery_weights(path, field)
        own = {k: v for k, v in self.state_dict().items() if k.startswith(DISCOVERY_PARTS)}
        missing = [k for k in own if k not in saved]
        other = [k for k in own if k in saved and saved[k].shape != own[k].shape]
        if missing or other:
            named = "; ".join(
                [f"{k}: {tuple(saved[k].shape)} there, {tuple(own[k].shape)} here" for k in other]
                + [f"{k}: not in the file" for k in missing]
            )
            raise ValueError(
                f"{field}={path}: its discovery does not fit this model ({named[:400]}); build the "
                "model with the latent_dim, image_size, decoder_channels, decoder_kernel, "
                "decoder_first_layer, refinement_channels, refinement_kernel and hidden it was "
                "trained with"
            )
        self.load_state_dict({k: saved[k] for k in own}, strict=False)
        rank_zero_info(
            f"{field}={path}: decoder, refinement network and lambda_0 loaded from {origin}; "
            "the dynamics and GECO start afresh"
        )

    def setup(self, stage: str) -> None:
        if stage == "fit":
            self.load_pretrained()  # a resumed fit restores its own weights afterwards
        super().setup(stage)

    # -- decoding ---------------------------------------------------------------------------------
    def image_nll(
        self, image: torch.Tensor, rgb: torch.Tensor, mask_logprobs: torch.Tensor
    ) -> torch.Tensor:
        """The mixture likelihood's NLL per frame [N] (section 3, ``model.mixture``)."""
        return gaussian_mixture_nll(
            image, rgb, mask_logprobs, self.log_sigmas, mixture=self.hparams.mixture
        )

    def decode(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """z [N, K, D] -> (rgb [N, K, 3, H, W], mask log-probabilities [N, K, 1, H, W])."""
        n, k, d = z.shape
        rgb, logits = self.decoder(z.reshape(n * k, d))
        size = rgb.shape[-1]
        return rgb.view(n, k, 3, size, size), F.log_softmax(logits.view(n, k, 1, size, size), dim=1)

    def masks_of_means(self, lam: torch.Tensor) -> torch.Tensor:
        """The slot masks [B, K, H, W] decoded from the means of posteriors lambda [B, K, 2D]
        (not a sample of them)."""
        return self.decode(lam.chunk(2, dim=-1)[0])[1].exp()[:, :, 0]

    @staticmethod
    def compose(rgb: torch.Tensor, mask_logprobs: torch.Tensor) -> torch.Tensor:
        """The mixture's mean image [N, 3, H, W]."""
        return (mask_logprobs.exp() * rgb).sum(dim=1)

    # -- discovery ----------------------------------------------------------------------------------
    def discover(
        self, image: torch.Tensor, prior: Normal, guess: torch.Tensor, steps: int, step: int
    ) -> dict:
        """Iterative amortized inference for one frame (eq. 2 refined ``steps`` times).

        image [B, 3, H, W]; prior over [B, K, D]; guess lambda^(1) [B, K, 2D]."""
        b, k, two_d = guess.shape
        lam = guess
        beta = schedule_value(self.kl_schedule, step)
        state = self.refinement.initial_state(b * k, image.device, image.dtype)
        weighted = image.new_zeros(())
        for i in range(steps):
            mean, raw = lam.chunk(2, dim=-1)
            posterior = Normal(mean, softplus_std(raw))
            z = posterior.rsample()
            rgb, mask_logprobs = self.decode(z)
            nll = self.image_nll(image, rgb, mask_logprobs)
            kl = kl_divergence(posterior, prior).sum(dim=(1, 2))
            loss = beta * kl.mean() + self.geco.reconstruction_term(nll.mean(), step)
            weighted = weighted + (i + 1) / steps * loss
            if i < steps - 1:
                image_in, vector_in = refinement_inputs(
                    image, rgb, mask_logprobs.exp(), lam, loss, mask_logprobs, create_graph=False
                )
                delta, state = self.refinement(image_in, vector_in, state)
                lam = lam + delta.view(b, k, two_d)
        return {
            "z": z,
            "lam": lam,
            "loss": weighted,
            "nll": nll,
            "kl": kl,
            "rgb": rgb,
            "mask_logprobs": mask_logprobs,
        }

    def first_frame_prior(self, batch: int) -> tuple[Normal, torch.Tensor]:
        """The t = 0 discovery prior N(0, 1) over [batch, K, D] and the initial guess lambda^(1) =
        (mu_0, raw sigma_O^2) [batch, K, 2D], the same for every slot."""
        k, d = self.hparams.slots, self.hparams.latent_dim
        raw = self.discovery_raw_variance.expand(batch, k, d)
        prior = Normal(torch.zeros_like(raw), torch.ones_like(raw))
        return prior, torch.cat([self.initial_mean.expand(batch, k, d), raw], dim=-1)

    def infer_context(
        self, images: torch.Tensor, actions: torch.Tensor, step: int, count: int | None = None
    ) -> tuple[list[dict], torch.Tensor]:
        """Discovery over the T context frames (the first ``count`` frames of the clip when given:
        filtering, each frame seen); returns the per-frame results and the interaction network's
        state after the last one."""
        b = images.shape[0]
        k, d = self.hparams.slots, self.hparams.latent_dim
        static_raw = self.discovery_raw_variance.expand(b, k, d)
        state = self.dynamics.initial_state(b, k, images.device, images.dtype)
        count = self.hparams.context if count is None else count
        frames = []
        for t in range(count):
            if t == 0:
                prior, guess = self.first_frame_prior(b)
                steps = self.hparams.refinement_steps[0]
            else:
                mean, dyn_raw, state = self.dynamics(frames[-1]["z"], actions[:, t - 1], state)
                raw = static_raw if self.hparams.discovery_prior == "static" else dyn_raw
                prior = Normal(mean, softplus_std(raw))
                guess = torch.cat([mean, raw], dim=-1)
                steps = self.hparams.refinement_steps[1]
            frames.append(self.discover(images[:, t], prior, guess, steps, step))
        return frames, state

    # -- dynamics -----------------------------------------------------------------------------------
    def roll_out(
        self,
        z: torch.Tensor,
        state: torch.Tensor,
        actions: torch.Tensor,
        start: int,
        horizon: int,
        samples: int,
        targets: torch.Tensor | None = None,
    ) -> dict:
        """``samples`` futures per clip from p_D, sharing the context sample z [B, K, D].

        Returns ``images`` [B, samples, horizon, 3, H, W] or, with targets [B, horizon, 3, H, W],
        ``nll`` [B, samples, horizon]; and ``first_masks`` [B, K, H, W], the slot masks of the
        first future frame as the first sample draws it (the dynamics' one-step prediction)."""
        b, k, d = z.shape
        z = z.repeat_interleave(samples, dim=0)
        state = state.repeat_interleave(samples, dim=0)
        acts = actions.repeat_interleave(samples, dim=0)
        images, nlls = [], []
        for h in range(horizon):
            t = start + h
            mean, raw, state = self.dynamics(z, acts[:, t - 1], state)
            z = mean + softplus_std(raw) * torch.randn_like(mean)
            rgb, mask_logprobs = self.decode(z)
            if h == 0:
                first = mask_logprobs.detach()[:, :, 0].unflatten(0, (b, samples))[:, 0]
                first_masks = first.exp()  # only the first sample's, every step of training
            if targets is not None:
                target = targets[:, h].repeat_interleave(samples, dim=0)
                nlls.append(self.image_nll(target, rgb, mask_logprobs).view(b, samples))
            else:
                images.append(self.compose(rgb, mask_logprobs).view(b, samples, *rgb.shape[2:]))
        out = {"first_masks": first_masks} if horizon else {}
        if nlls:
            out["nll"] = torch.stack(nlls, dim=2)
        if images:
            out["images"] = torch.stack(images, dim=2)
        return out

    # -- the objective (eq. 3 with GECO) ----------------------------------------------------------
    def loss(self, images: torch.Tensor, actions: torch.Tensor, horizon: int, step: int) -> dict:
        context = self.hparams.context
        frames, state = self.infer_context(images, actions, step)
        samples = int(schedule_value(self.rollout_schedule, step))
        future = self.roll_out(
            frames[-1]["z"],
            state,
            actions,
            context,
            horizon,
            samples,
            targets=images[:, context : context + horizon],
        )
        summed = future["nll"].sum(dim=2)  # [B, J]
        reduction = "ids" if self.hparams.rollout_objective == "best" else "mean"
        chosen = best_of_many(summed, reduction, alpha=1.0 / samples)
        rollout_nll = chosen.loss  # mean over the batch of the best (or mean) summed future NLL
        discovery = sum(f["loss"] for f in frames)
        rollout = horizon * self.geco.reconstruction_term(rollout_nll / horizon, step)
        context_nll = sum(f["nll"].mean() for f in frames)
        return {
            "loss": discovery + rollout,
            "nll_per_frame": (context_nll + rollout_nll) / (context + horizon),
            "context_nll": context_nll / context,
            "rollout_nll": rollout_nll / horizon,
            "kl": sum(f["kl"].mean() for f in frames),
            "rollout_spread": (summed.max(dim=1).values - summed.min(dim=1).values).mean()
            / horizon,
            "slot_masks": torch.stack(
                [f["mask_logprobs"].detach().exp()[:, :, 0] for f in frames], 1
            ),  # [B, T, K, H, W]
            "posteriors": torch.stack([f["lam"].detach() for f in frames], 1),  # [B, T, K, 2D]
            "predicted_masks": future["first_masks"],  # [B, K, H, W], the first future frame
        }

    # -- sampling and figures ------------------------------------------------------------------------
    @torch.no_grad()
    def sample_rollouts(
        self, images: torch.Tensor, actions: torch.Tensor, horizon: int, samples: int
    ) -> torch.Tensor:
        with torch.enable_grad():  # the refinement network reads gradients
            frames, state = self.infer_context(images, actions, self.global_step)
        z, state = frames[-1]["z"].detach(), state.detach()
        chunks = []
        for start in range(0, samples, self.hparams.eval_chunk):
            n = min(self.hparams.eval_chunk, samples - start)
            chunks.append(
                self.roll_out(z, state, actions, self.hparams.context, horizon, n)["images"]
            )
        return torch.cat(chunks, dim=1).clamp(0.0, 1.0)

    @torch.no_grad()
    def filtered_frames(self, images: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Every frame [B, T, 3, H, W] as the model draws it having seen it and the frames before:
        discovery at t = 0, then the dynamics' prior refined on the frame itself (eq. 2), each
        posterior decoded and composed. No rollout is expected to draw a future frame better."""
        with torch.enable_grad():
            frames, _ = self.infer_context(images, actions, self.global_step, images.shape[1])
        drawn = [self.compose(f["rgb"].detach(), f["mask_logprobs"].detach()) for f in frames]
        return torch.stack(drawn, 1).clamp(0.0, 1.0)

    @torch.no_grad()
    def context_masks(self, images: torch.Tensor, actions: torch.Tensor) -> dict[str, torch.Tensor]:
        """Slot masks [B, T, K, H, W] of the T context frames after discovery, from one inference:
        ``sample``, decoded from the sample of each refined posterior (what training decodes),
        and ``mean``, decoded from the refined posteriors' means (the same refinement without the
        last draw's noise); and ``predicted`` [B, K, H, W], the first future frame's masks as one
        draw of the dynamics (p_D, eq. 1) predicts it from the last context sample, before any
        refinement (what ``loss`` returns as ``predicted_masks``)."""
        with torch.enable_grad():
            frames, state = self.infer_context(images, actions, self.global_step)
        sampled = [f["mask_logprobs"].detach().exp()[:, :, 0] for f in frames]
        lam = torch.stack([f["lam"].detach() for f in frames], 1)
        masks = {"sample": torch.stack(sampled, 1), "mean": self.mean_masks({"posteriors": lam})}
        z, context = frames[-1]["z"].detach(), self.hparams.context
        future = self.roll_out(z, state.detach(), actions, context, 1, 1)
        return {**masks, "predicted": future["first_masks"]}

    @torch.no_grad()
    def mean_masks(self, out: dict) -> torch.Tensor:
        """The context frames' slot masks [B, T, K, H, W] decoded, all frames in one batch, from
        the refined posteriors' means that ``loss`` returned (``out["posteriors"]``, [B, T, K, 2D]),
        beside its sampled ``slot_masks``."""
        lam = out["posteriors"]
        masks = self.masks_of_means(lam.flatten(0, 1))
        return masks.view(*lam.shape[:2], *masks.shape[1:])

    @torch.no_grad()
    def decompose(self, images: torch.Tensor, actions: torch.Tensor):
        """Slots of one clip over time: context frames from discovery, the rest from one rollout."""
        with torch.enable_grad():
            frames, state = self.infer_context(images, actions, self.global_step)
        rgb = [f["rgb"].detach() for f in frames]
        masks = [f["mask_logprobs"].detach().exp() for f in frames]
        z, state = frames[-1]["z"].detach(), state.detach()
        for t in range(self.hparams.context, images.shape[1]):
            mean, raw, state = self.dynamics(z, actions[:, t - 1], state)
            z = mean + softplus_std(raw) * torch.randn_like(mean)
            r, m = self.decode(z)
            rgb.append(r)
            masks.append(m.exp())
        rgb = torch.cat(rgb)  # [T, K, 3, H, W]
        masks = torch.cat(masks)
        return (masks * rgb).sum(dim=1), masks, rgb
