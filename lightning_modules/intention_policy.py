"""The I-SNN method family (paper "Imitation learning from visual data with multiple intentions").

One LightningModule, variants as constructor arguments:

* ``objective="ids"``  intention-driven sampling, section 4.3 / Algorithm 1 (``alpha`` = kept fraction)
* ``objective="snn"``  the generalized EM of Tang & Salakhutdinov (2013), appendix 7
* ``objective="mc"``   plain Monte Carlo over the N samples (IDS with alpha = 1)
* ``objective="deterministic"``  the NN baseline of section 5: the same network, no intention module
* ``objective="cvae"`` the CVAE baseline of appendix 10: recognition q(z | keypoints, u) and
  conditional prior p(z | keypoints), loss = reconstruction + KL(q || p), optional KL annealing

Per-sample loss of a window (one z per window, Algorithm 1):
``L(z) = sum_t ||f(x_t, z) - u_t||_1`` (or squared L2), i.e. ``-log r(z)`` up to the likelihood scale.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import lightning.pytorch as pl
import torch
from jsonargparse.typing import (
    NonNegativeInt,
    PositiveFloat,
    PositiveInt,
    restricted_number_type,
)
from torch import nn

from lightning_modules.checkpoint_file import read_checkpoint
from lightning_modules.components.gaussian_encoder import GaussianEncoder
from lightning_modules.components.intention_policy_net import IntentionPolicyNet
from lightning_modules.components.intention_prior import IntentionPrior
from lightning_modules.logging_utils import log_figure
from lightning_modules.metrics.goal import Coverage, MinDistance
from lightning_modules.metrics.mode_allocation import ModeAllocation, scalar_summary
from lightning_modules.objectives.best_of_many import best_of_many
from lightning_modules.objectives.optimistic_buffer import OptimisticBuffer
from lightning_modules.pretrained_part import PretrainedPart

KeptFraction = restricted_number_type("KeptFraction", float, [(">", 0), ("<=", 1)])
Objective = Literal["ids", "snn", "mc", "deterministic", "cvae"]


class IntentionPolicy(PretrainedPart, pl.LightningModule):
    """I-SNN policy and its baselines.

    Args:
        objective: which training objective (see the module docstring).
        num_samples: N, intention samples per window during training (paper: 5).
        alpha: IDS kept fraction in [1/N, 1]; None means 1/N (Algorithm 1's argmin).
        intention_dim: M, the dimension of z (paper: 5).
        intention_prior: ``multinomial`` (uniform over {0..prior_values-1}^M, section 5.1) or ``normal``.
        prior_values: values per component of the multinomial prior (section 5.1: 5).
        loss: ``l1`` (paper's choice, section 5.1) or ``l2``.
        likelihood_scale: b in log r(z) = -L(z) / b; the SNN softmax temperature and the scale of
            the reported marginal negative log-likelihood. IDS and MC do not depend on it.
        loss_units: the units of L (and so of b): ``network`` (the actions as the network
            predicts them, e.g. the reach task's standardised actions) or ``data`` (each action
            axis's error times the data module's ``action_standardizer.std``, i.e. metres per step
            on the reach task: the paper's literal exp(-L1) at b = 1).
        test_sampling: ``optimistic`` (z from the buffer of recent best training z) or ``prior``.
        buffer_size: K of the optimistic buffer: the most recent best z it keeps (at 13 windows a
            batch, K = 1000 spans the last ~77 optimiser steps).
        allocation_codes: C fixed codes whose objects are counted at validation and test (the
            mode-allocation diagnostic, :mod:`lightning_modules.metrics.mode_allocation`; data
            with ``targets`` only; 0: off).
        eval_samples: intention samples per example at validation/test (coverage uses them all).
        hit_radius: coverage radius in units of the image side (the data's target radius).
        action_dim: size of the action u; must match the data.
        pose_dim: size of the optional pose input (0: none); must match the data.
        trunk_channels: output channels of each conv layer of the trunk.
        trunk_kernel_sizes: kernel size of each conv layer of the trunk.
        trunk_strides: stride of each conv layer of the trunk.
        trunk_padding_mode: ``zeros``, ``replicate`` or ``reflect`` padding of the trunk's convolutions.
        attention_hidden: hidden sizes of the intention attention MLP (Figure 1b).
        attention_gain: ``one`` (attention weights as they are) or ``keypoints`` (scaled by the
            number of keypoints C, so that z reaches the output at the keypoints' scale).
        control_hidden: hidden sizes of the control MLP.
        learnable_temperature: learn the spatial softmax's temperature.
        kl_weight: the CVAE's KL weight (the scaled ELBO).
        kl_anneal_steps: linear warm-up of the KL weight from 0 over that many steps (0: none).
        cvae_hidden: hidden sizes of the CVAE's q(z | keypoints, target) and p(z | keypoints).
        lr: Adam's learning rate.
        lr_schedule: ``constant`` or ``cosine`` (decay to ``lr_final_fraction * lr`` at the last
            step; see :meth:`configure_optimizers`).
        lr_final_fraction: the cosine schedule's last learning rate as a fraction of ``lr``.
        init_trunk_from: a checkpoint (e.g. of the deterministic network) whose conv trunk and
            spatial softmax initialise this one at the start of fit, as the paper does (section 5.2).
            A resumed fit (``--ckpt_path``) does not read it: its checkpoint holds the trunk.
    """

    def __init__(
        self,
        objective: Objective = "ids",
        num_samples: PositiveInt = 5,
        alpha: KeptFraction | None = None,
        intention_dim: PositiveInt = 5,
        intention_prior: Literal["multinomial", "normal"] = "multinomial",
        prior_values: PositiveInt = 5,
        loss: Literal["l1", "l2"] = "l1",
        likelihood_scale: PositiveFloat = 1.0,
        loss_units: Literal["network", "data"] = "network",
        test_sampling: Literal["optimistic", "prior"] = "optimistic",
        buffer_size: PositiveInt = 1000,
        allocation_codes: NonNegativeInt = 32,
        eval_samples: PositiveInt = 10,
        hit_radius: PositiveFloat = 0.07,
        action_dim: PositiveInt = 2,
        pose_dim: int = 0,
        trunk_channels: Sequence[int] = (32,),
        trunk_kernel_sizes: Sequence[int] = (5,),
        trunk_strides: Sequence[int] = (2,),
        trunk_padding_mode: Literal["zeros", "replicate", "reflect"] = "zeros",
        attention_hidden: Sequence[int] = (64,),
        attention_gain: Literal["one", "keypoints"] = "one",
        control_hidden: Sequence[int] = (64, 64),
        learnable_temperature: bool = True,
        kl_weight: float = 1.0,
        kl_anneal_steps: int = 0,
        cvae_hidden: Sequence[int] = (64, 64),
        lr: PositiveFloat = 1e-3,
        lr_schedule: Literal["constant", "cosine"] = "constant",
        lr_final_fraction: float = 0.1,
        init_trunk_from: str | None = None,
    ) -> None:
        super().__init__()
        if alpha is not None and alpha < 1.0 / num_samples - 1e-9:
            raise ValueError(
                f"model.alpha={alpha} is below 1/N = 1/{num_samples}: IDS keeps floor(alpha * N) >= 1 samples; "
                f"use alpha in [{1.0 / num_samples:.4g}, 1]"
            )
        if not 0.0 <= lr_final_fraction <= 1.0:
            raise ValueError(
                f"model.lr_final_fraction must be in [0, 1] (the last step's lr / lr), got {lr_final_fraction}"
            )
        if objective == "deterministic" and num_samples != 1:
            num_samples = 1  # a deterministic network has one prediction per input
        if objective == "cvae" and test_sampling != "prior":
            raise ValueError(
                "model.test_sampling must be 'prior' for objective='cvae' (z ~ p(z | x) at test time)"
            )
        self.save_hyperparameters(logger=False)  # the CLI logs the whole resolved config instead
        self.net = IntentionPolicyNet(
            action_dim=action_dim,
            intention_dim=None if objective == "deterministic" else intention_dim,
            pose_dim=pose_dim,
            trunk_channels=trunk_channels,
            trunk_kernel_sizes=trunk_kernel_sizes,
            trunk_strides=trunk_strides,
            trunk_padding_mode=trunk_padding_mode,
            attention_hidden=attention_hidden,
            attention_gain=attention_gain,
            control_hidden=control_hidden,
            learnable_temperature=learnable_temperature,
        )
        self.prior = IntentionPrior(
            "normal" if objective == "cvae" else intention_prior, intention_dim, prior_values
        )
        self.buffer = OptimisticBuffer(buffer_size, intention_dim)
        # per-axis weight of the action error in L: ones, or the data's scale (loss_units: data)
        self.register_buffer("loss_axis_weight", torch.ones(action_dim))
        if objective == "cvae":
            kp_dim = 2 * self.net.num_keypoints + pose_dim
            self.recognition = GaussianEncoder(kp_dim + action_dim, intention_dim, cvae_hidden)
            self.conditional_prior = GaussianEncoder(kp_dim, intention_dim, cvae_hidden)
        self.metrics = nn.ModuleDict(
            {
                stage: nn.ModuleDict({"min_dist": MinDistance(), "coverage": Coverage(hit_radius)})
                for stage in ("val", "test")
            }
        )
        self._figure_batch: dict | None = None
        self._allocation: dict[str, ModeAllocation] = {}  # per stage, made at the first batch

    # ---- pieces -------------------------------------------------------------------------------
    @property
    def objective(self) -> str:
        return self.hparams.objective

    def setup(self, stage: str) -> None:
        if stage == "fit":
            self.load_pretrained()  # a resumed fit restores its own weights afterwards
        dm = getattr(self.trainer, "datamodule", None)
        if dm is not None:
            self.check_data(dm)
            if stage == "fit" and self.hparams.loss_units == "data":
                self.set_loss_units(dm)

    def set_loss_units(self, datamodule) -> None:
        """``loss_units: data``: weight each action axis's error by the data's per-axis scale
        (kept in the checkpoint with the weights, so a test of a saved model uses the same L)."""
        standardizer = getattr(datamodule, "action_standardizer", None)
        if standardizer is None:
            raise ValueError(
                f"model.init_args.loss_units=data but {type(datamodule).__name__} has no "
                "action_standardizer (its actions are already in the data's units); "
                "use model.init_args.loss_units: network"
            )
        self.loss_axis_weight.copy_(standardizer.std.to(self.loss_axis_weight))

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        """Checkpoints written before ``loss_axis_weight`` existed load with unit weights."""
        state = checkpoint.get("state_dict", {})
        state.setdefault("loss_axis_weight", torch.ones(self.hparams.action_dim))

    def check_data(self, datamodule) -> None:
        """Refuse data whose action or pose size differs from the network's (the CLI calls it before
        any data is generated, ``setup`` again)."""
        for field in ("action_dim", "pose_dim"):
            if hasattr(datamodule, field) and getattr(datamodule, field) != self.hparams[field]:
                raise ValueError(
                    f"model.init_args.{field}={self.hparams[field]} but the data provides {field}="
                    f"{getattr(datamodule, field)}; set model.init_args.{field}: {getattr(datamodule, field)}"
                )

    pretrained_option = "init_trunk_from"  # loaded once per fit (PretrainedPart)

    def load_part(self, path: str) -> None:
        """Copy ``net.trunk.*`` and ``net.keypoints.*`` from a Lightning checkpoint."""
        field = "model.init_args.init_trunk_from"
        state = read_checkpoint(path, field)["state_dict"]  # weights only: the file cannot run code
        prefixes = ("net.trunk.", "net.keypoints.")
        trunk = {k[len("net.") :]: v for k, v in state.items() if k.startswith(prefixes)}
        if not trunk:
            raise ValueError(f"{field}={path}: the checkpoint has no net.trunk weights")
        own = {
            k: v for k, v in self.net.state_dict().items() if k.startswith(("trunk.", "keypoints."))
        }
        mismatched = [k for k in own if k not in trunk or trunk[k].shape != own[k].shape]
        if mismatched:
            raise ValueError(
                f"{field}={path}: trunk does not match this network ({mismatched[:3]} ...); "
                "use the same trunk_channels, trunk_kernel_sizes and trunk_strides"
            )
        self.net.load_state_dict(trunk, strict=False)

    def window_losses(self, predictions: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """``predictions [B, N, T, D]``, ``actions [B, T, D]`` -> ``L [B, N]`` summed over steps and dims."""
        err = (predictions - actions.unsqueeze(1)) * self.loss_axis_weight
        per_step = err.abs() if self.hparams.loss == "l1" else err.square()
        return per_step.sum(dim=(-1, -2))

    def conditioning(self, keypoints: torch.Tensor, pose: torch.Tensor | None) -> torch.Tensor:
        """Window summary for the CVAE networks: mean over steps of [keypoints, pose]."""
        feats = keypoints.flatten(-2)
        if pose is not None and self.hparams.pose_dim:
            feats = torch.cat([feats, pose], dim=-1)
        return feats.mean(dim=1)

    def sample_test_intentions(
        self,
        keypoints: torch.Tensor,
        pose: torch.Tensor | None,
        count: int,
        sampling: str | None = None,
    ) -> torch.Tensor | None:
        """Test-time z ``[B, count, M]``: optimistic buffer, prior, or the CVAE's p(z | x).
        ``sampling`` overrides ``test_sampling`` (``optimistic`` or ``prior``) for I-SNN objectives."""
        b = keypoints.shape[0]
        if self.objective == "deterministic":
            return None
        if self.objective == "cvae":
            return (
                self.conditional_prior(self.conditioning(keypoints, pose))
                .sample((count,))
                .transpose(0, 1)
            )
        if (sampling or self.hparams.test_sampling) == "optimistic" and len(self.buffer) > 0:
            return self.buffer.sample((b, count))
        return self.prior.sample((b, count), device=keypoints.device)

    def allocation_intentions(
        self, keypoints: torch.Tensor, pose: torch.Tensor | None, count: int
    ) -> torch.Tensor:
        """``count`` codes that are the same for every input, ``[B, count, M]``: entries of the
        optimistic buffer (optimistic test sampling) or prior draws, chosen with a fixed seed; for
        the CVAE the same standard-normal noise through each input's p(z | x)."""
        b, m = keypoints.shape[0], self.hparams.intention_dim
        generator = torch.Generator().manual_seed(0)
        if self.objective == "cvae":
            noise = torch.randn(count, m, generator=generator).to(keypoints)
            p = self.conditional_prior(self.conditioning(keypoints, pose))
            return p.loc.unsqueeze(1) + p.scale.unsqueeze(1) * noise
        if self.hparams.test_sampling == "optimistic" and len(self.buffer) > 0:
            idx = torch.randperm(len(self.buffer), generator=generator)[:count]
            codes = self.buffer.values[: len(self.buffer)][idx.to(self.buffer.values.device)]
            codes = codes[torch.arange(count) % len(codes)]  # a buffer smaller than count repeats
        else:
            codes = self.prior.sample((count,), generator=generator).to(keypoints)
        return codes.unsqueeze(0).expand(b, -1, -1)

    def update_allocation(self, batch: dict, stage: str, keypoints: torch.Tensor) -> None:
        """The mode-allocation counts of this batch (Predict-the-Goal style data: ``targets``),
        from the batch's ``keypoints`` (the trunk's output, computed once per batch)."""
        count = self.hparams.allocation_codes
        if not count or self.objective == "deterministic" or "targets" not in batch:
            return
        targets = batch["targets"]
        if stage not in self._allocation:
            self._allocation[stage] = ModeAllocation(
                count, targets.shape[1], self.hparams.hit_radius
            ).to(self.device)
        z = self.allocation_intentions(keypoints, batch.get("pose"), count)
        actions, _ = self.net.head(keypoints, z, batch.get("pose"))
        self._allocation[stage].update(actions[:, :, 0], targets)

    def log_allocation(self, stage: str) -> None:
        """``{stage}/codes_reaching_none``, ``objects_without_code``, ``code_purity`` and
        ``codes_per_object_min`` / ``_max``, then reset the counts."""
        metric = self._allocation.pop(stage, None)
        if metric is None:
            return
        self.log_dict({f"{stage}/{k}": v for k, v in scalar_summary(metric.compute()).items()})

    def on_validation_epoch_end(self) -> None:
        self.log_allocation("val")

    @torch.no_grad()
    def predict_actions(
        self,
        batch: dict,
        count: int,
        sampling: str | None = None,
        keypoints: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """``count`` predictions per example, one z each: ``[B, count, T, D]``; ``sampling``
        overrides ``test_sampling`` (see :meth:`sample_test_intentions`); ``keypoints``: the
        trunk's output for the batch when already computed."""
        if keypoints is None:
            keypoints = self.net.encode(batch["image"])
        z = self.sample_test_intentions(keypoints, batch.get("pose"), count, sampling)
        actions, _ = self.net.head(keypoints, z, batch.get("pose"))
        return actions.expand(-1, count, -1, -1) if actions.shape[1] == 1 else actions

    # ---- training -----------------------------------------------------------------------------
    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        keypoints = self.net.encode(batch["image"])  # the trunk runs once per batch
        if self.objective == "cvae":
            return self._cvae_step(batch, keypoints)
        b, n = keypoints.shape[0], self.hparams.num_samples
        z = (
            None
            if self.objective == "deterministic"
            else self.prior.sample((b, n), device=self.device)
        )
        predictions, _ = self.net.head(keypoints, z, batch.get("pose"))
        losses = self.window_losses(predictions, batch["action"])  # [B, N]
        reduction = {"ids": "ids", "snn": "snn", "mc": "mean", "deterministic": "mean"}[
            self.objective
        ]
        result = best_of_many(
            losses, reduction, self.hparams.alpha, temperature=self.hparams.likelihood_scale
        )
        if z is not None:
            self.push_best_intentions(z[torch.arange(b, device=z.device), result.best_index])
        steps = batch["action"].shape[1]
        self.log_dict(
            {
                "train/loss": result.loss,
                "train/best_loss": losses.detach().min(dim=1).values.mean() / steps,
                "train/mean_loss": losses.detach().mean() / steps,
                "train/marginal_nll": self.marginal_nll(losses.detach()) / steps,
            },
            on_step=True,
            on_epoch=True,
            batch_size=b,
            sync_dist=True,
        )
        return result.loss

    def push_best_intentions(self, best: torch.Tensor) -> None:
        """Feed the optimistic buffer. Under DDP every rank pushes the best z of all ranks, in rank
        order, so the buffers are identical and hold every rank's data; without the gather, DDP's
        buffer broadcast would silently keep rank 0's z only."""
        if self._trainer is not None and self._trainer.world_size > 1:
            best = self.all_gather(best).flatten(0, 1)
        self.buffer.push(best)

    def marginal_nll(self, losses: torch.Tensor) -> torch.Tensor:
        """-log (1/N sum_i exp(-L_i / b)): the MC estimate of Eq. (1), up to the likelihood's constant."""
        scaled = -losses / self.hparams.likelihood_scale
        return -(torch.logsumexp(scaled, dim=1) - math.log(losses.shape[1])).mean()

    def _cvae_step(self, batch: dict, keypoints: torch.Tensor) -> torch.Tensor:
        pose, actions = batch.get("pose"), batch["action"]
        cond = self.conditioning(keypoints, pose)
        q = self.recognition(torch.cat([cond, actions.mean(dim=1)], dim=-1))
        p = self.conditional_prior(cond)
        z = q.rsample().unsqueeze(1)  # [B, 1, M]
        predictions, _ = self.net.head(keypoints, z, pose)
        recon = self.window_losses(predictions, actions).mean()
        kl = torch.distributions.kl_divergence(q, p).sum(dim=-1).mean()
        warmup = self.hparams.kl_anneal_steps
        beta = self.hparams.kl_weight * (min(1.0, self.global_step / warmup) if warmup > 0 else 1.0)
        loss = recon + beta * kl
        steps = actions.shape[1]
        self.log_dict(
            {
                "train/loss": loss,
                "train/best_loss": recon.detach() / steps,
                "train/kl": kl.detach(),
                "train/kl_weight": beta,
            },
            on_step=True,
            on_epoch=True,
            batch_size=actions.shape[0],
            sync_dist=True,
        )
        return loss

    # ---- evaluation ---------------------------------------------------------------------------
    def _evaluate(self, batch: dict, stage: str) -> torch.Tensor:
        """The stage's metrics of one batch; the trunk runs once for all of them."""
        keypoints = self.net.encode(batch["image"])
        count = self.hparams.eval_samples
        predictions = self.predict_actions(batch, count, keypoints=keypoints)  # [B, S, T, D]
        first_step = predictions[:, :, 0]  # [B, S, 2]: a single-step task
        metrics = self.metrics[stage]
        if "targets" in batch:
            metrics["min_dist"].update(first_step, batch["targets"])
            metrics["coverage"].update(first_step, batch["targets"])
            self.log(f"{stage}/min_dist", metrics["min_dist"], on_epoch=True, prog_bar=True)
            self.log(f"{stage}/coverage", metrics["coverage"], on_epoch=True, prog_bar=True)
        label_error = self.window_losses(predictions, batch["action"]).min(dim=1).values.mean()
        self.log(
            f"{stage}/best_loss",
            label_error,
            on_epoch=True,
            batch_size=predictions.shape[0],
            sync_dist=True,
        )
        # the same number with z from the prior for every method (the CVAE's is p(z | x)): one
        # z distribution for all, so it can select checkpoints across methods
        prior_predictions = predictions
        if self.objective in ("ids", "snn", "mc") and self.hparams.test_sampling != "prior":
            prior_predictions = self.predict_actions(batch, count, "prior", keypoints=keypoints)
        self.log(
            f"{stage}/best_loss_prior",
            self.window_losses(prior_predictions, batch["action"]).min(dim=1).values.mean(),
            on_epoch=True,
            batch_size=predictions.shape[0],
            sync_dist=True,
        )
        self.update_allocation(batch, stage, keypoints)
        return predictions

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        self._evaluate(batch, "val")

    def test_step(self, batch: dict, batch_idx: int) -> None:
        predictions = self._evaluate(batch, "test")
        if batch_idx == 0:
            self._figure_batch = {"batch": batch, "predictions": predictions}

    def on_test_epoch_end(self) -> None:
        self.log_allocation("test")
        if self._figure_batch is None or "targets" not in self._figure_batch["batch"]:
            return
        from lightning_modules.plots.goal_predictions import goal_prediction_grid

        batch, predictions = self._figure_batch["batch"], self._figure_batch["predictions"]
        shown = min(9, predictions.shape[0])
        fig = goal_prediction_grid(
            batch["image"][:shown, 0].permute(0, 2, 3, 1).cpu().numpy(),
            batch["action"][:shown, 0].cpu().numpy(),
            predictions[:shown, :, 0].cpu().numpy(),
            title=f"{self.objective}: predictions for {predictions.shape[1]} intention samples",
        )
        log_figure(self.trainer, fig, "figures/predict_the_goal.png")
        self._figure_batch = None

    def predict_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        return self.predict_actions(batch, self.hparams.eval_samples)

    def configure_optimizers(self):
        """Adam (paper, section 5.1); with ``lr_schedule="cosine"`` the rate decays by a half cosine
        from ``lr`` to ``lr_final_fraction * lr`` over the whole fit, stepped every batch: a
        closed-loop policy needs the precise late solution that a constant rate keeps shaking."""
        optimizer = torch.optim.Adam(self.parameters(), lr=self.hparams.lr)
        if self.hparams.lr_schedule == "constant":
            return optimizer
        total = max(1, int(self.trainer.estimated_stepping_batches))
        scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(
            optimizer, T_max=total, eta_min=self.hparams.lr * self.hparams.lr_final_fraction
        )
        return {
            "optimizer": optimizer,
            "lr_scheduler": {"scheduler": scheduler, "interval": "step"},
        }
