"""Training and evaluation shared by the video world models (world-model paper, Table 1): the
object-centric SSM with its OP3-style variant (:mod:`lightning_modules.object_centric_ssm`) and the
conditional VRNN baseline (:mod:`lightning_modules.conditional_vrnn`).

A subclass implements

* ``loss(images, actions, horizon, step) -> dict`` with ``loss`` (to minimise), ``nll_per_frame``
  (the reconstruction NLL per frame that drives GECO) and any scalars to log;
* ``sample_rollouts(images, actions, horizon, samples) -> [B, samples, horizon, 3, H, W]``: infer
  from the ``context`` frames, then roll out ``samples`` futures under the model's prior;
* ``filtered_frames(images, actions) -> [B, T, 3, H, W]``: every frame drawn from the posterior
  that has seen it, the test's ceiling for the rollouts;
* optionally ``decompose(images, actions)`` for the slot figures.

Shared here: Adam (3e-4, betas 0.9 / 0.999, no weight decay; clip the gradient norm at 5 with the
trainer's ``gradient_clip_val``), GECO (appendix B.1) with its target schedule, the rollout-length
curriculum read from the data module (appendix B.2), the Table 1 metrics on the test set
(``test/ssim_best``, ``test/psnr_best``, ``test/diversity_ssim``, ``test/fvd``, and the floor
``test/copy_last_ssim`` / ``test/copy_last_psnr`` of holding the last context frame still, and the
ceiling ``test/filtered_ssim`` / ``test/filtered_psnr`` of the future frames as the model draws them
having seen them: its decoder's and inference's best, which no rollout is expected to beat), object
discovery for slot models (``val/fg_ari``, ``test/fg_ari`` against the generated data's ground-truth
masks, and ``val/mask_entropy``, ``test/mask_entropy``; each also with ``_mean``, the masks decoded
from the refined posteriors' means instead of a sample) and the figures.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import lightning.pytorch as pl
import torch
from jsonargparse.typing import PositiveFloat, PositiveInt

from lightning_modules.logging_utils import log_figure, log_file
from lightning_modules.objectives.geco import GECO
from lightning_modules.objectives.schedule import check_schedule, schedule_value


def _plain(value):
    """Builtin types only (jsonargparse's PositiveFloat & co. would not load with weights_only)."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value)
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, tuple):
        return tuple(_plain(v) for v in value)
    return value


class VideoWorldModel(pl.LightningModule):
    """Training and Table 1 evaluation shared by the video world models.

    Subclasses pass these arguments through ``**shared`` and call :meth:`save_all_hyperparameters`.

    Args:
        context: T, frames given before the rollout (paper: 2).
        lr: Adam learning rate (paper: 3e-4).
        geco_target: GECO's C per frame as a schedule [[step, C], ...] (paper at 64 x 64:
            [[0, -25500], [200000, -26000]]); scale it with the number of pixels.
        geco_ema: GECO's moving-average factor of the constraint (appendix B.1: 0.99).
        geco_step_size: GECO's step size on the Lagrange multiplier (appendix B.1: 1e-6).
        geco_warm_start: plain-ELBO steps before GECO takes over.
        eval_rollouts: K futures per test clip for the best-of-K metrics (paper: 100).
        i3d_path: TorchScript I3D (Kinetics-400) for FVD; without it FVD is not computed. A trusted
            input: ``torch.jit.load`` runs the file's code, so give only a file from a source you trust.
        figure_clips: clips drawn in the test figures.
    """

    def __init__(
        self,
        context: PositiveInt = 2,
        lr: PositiveFloat = 3e-4,
        geco_target: list[list[float]] | None = None,
        geco_ema: float = 0.99,
        geco_step_size: float = 1e-6,
        geco_warm_start: int = 0,
        eval_rollouts: PositiveInt = 100,
        i3d_path: str | None = None,
        figure_clips: PositiveInt = 2,
    ) -> None:
        super().__init__()
        self.base_hparams = {k: v for k, v in locals().items() if k not in ("self", "__class__")}
        if i3d_path and not Path(i3d_path).is_file():
            raise FileNotFoundError(
                f"model.i3d_path: {i3d_path} is not a file; give the TorchScript I3D (Kinetics-400) used for "
                "FVD, e.g. i3d_torchscript.pt, or leave i3d_path unset (FVD is then not computed)"
            )
        self.geco_schedule = check_schedule(geco_target or [[0, -26000.0]], "model.geco_target")
        self.geco = GECO(
            self.geco_schedule[0][1],
            ema=geco_ema,
            step_size=geco_step_size,
            warm_start=geco_warm_start,
        )
        self._test_metrics = None
        self._fvd = None

    def save_all_hyperparameters(self) -> None:
        """Save the subclass's arguments and these shared ones (checkpoints rebuild both)."""
        self.save_hyperparameters(ignore=["shared"])
        self.hparams.update(self.base_hparams)
        for key, value in self.hparams.items():
            self.hparams[key] = _plain(value)

    # -- the rollout length of the curriculum --------------------------------------------------
    def horizon(self, total_frames: int) -> int:
        """Rollout steps this training step: the data module's curriculum if it has one."""
        horizon = total_frames - self.hparams.context
        datamodule = (
            getattr(self.trainer, "datamodule", None) if self._trainer is not None else None
        )
        curriculum = getattr(datamodule, "rollout_length", None)
        if curriculum is not None:
            horizon = min(horizon, int(curriculum(self.global_step)))
        if horizon < 1:
            raise ValueError(
                f"clips of {total_frames} frames leave no rollout after {self.hparams.context} context frames"
            )
        return horizon

    # -- data consistency -------------------------------------------------------------------------
    def check_data(self, datamodule) -> None:
        """Refuse data the networks were not built for (frame size, action size), naming both
        settings; the CLI calls it before any data is generated or read, ``setup`` again."""
        frame_size = getattr(datamodule, "frame_size", None)
        if frame_size is not None:
            height, width = frame_size()
            side = self.hparams.image_size
            if (height, width) != (side, side):
                source = (
                    datamodule.frame_source() if hasattr(datamodule, "frame_source") else "the data"
                )
                fix = (
                    f"set model.init_args.image_size: {height}"
                    if height == width
                    else "give square frames (the decoder draws image_size x image_size)"
                )
                raise ValueError(
                    f"{source} gives frames of {height} x {width} but model.init_args.image_size="
                    f"{side} builds the networks for {side} x {side}; {fix}"
                )
        data_actions = getattr(datamodule, "action_dim", None)
        if data_actions is not None and data_actions != self.hparams.action_dim:
            raise ValueError(
                f"model.init_args.action_dim={self.hparams.action_dim} but the data's actions have "
                f"{data_actions} components; set model.init_args.action_dim: {data_actions}"
            )

    # -- training ---------------------------------------------------------------------------------
    def setup(self, stage: str) -> None:
        if self.trainer.test_loop.inference_mode or self.trainer.validate_loop.inference_mode:
            raise ValueError(
                "trainer.inference_mode must be false for this model: iterative inference takes gradients "
                "at validation and test time (set `trainer: {inference_mode: false}` in the config)"
            )
        datamodule = getattr(self.trainer, "datamodule", None)
        if datamodule is not None:
            self.check_data(datamodule)

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        self.geco.target = float(schedule_value(self.geco_schedule, self.global_step))
        images, actions = batch["image"], batch["action"]
        horizon = self.horizon(images.shape[1])
        out = self.loss(images, actions, horizon, self.global_step)
        self._last_nll = out["nll_per_frame"].detach()
        self.log_dict(
            {f"train/{k}": v.detach() for k, v in out.items() if v.ndim == 0},
            prog_bar=False,
            on_step=True,
            on_epoch=False,
        )
        self.log_dict(
            {
                "train/geco_weight": self.geco.weight,
                "train/geco_c_ema": self.geco.c_ema,
                "train/horizon": float(horizon),
            },
            on_step=True,
            on_epoch=False,
        )
        if "slot_masks" in out:
            from lightning_modules.metrics.segmentation import mask_entropy

            self.log(
                "train/mask_entropy",
                mask_entropy(out["slot_masks"].flatten(0, 1)).mean(),
                on_step=True,
                on_epoch=False,
            )
        return out["loss"]

    def on_train_batch_end(self, outputs, batch, batch_idx: int) -> None:
        # global_step counts the step just taken
        self.geco.update(self._last_nll, self.global_step - 1)

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        images, actions = batch["image"], batch["action"]
        with torch.enable_grad():
            out = self.loss(
                images, actions, images.shape[1] - self.hparams.context, self.global_step
            )
        self.log(
            "val/nll_per_frame",
            out["nll_per_frame"].detach(),
            prog_bar=True,
            batch_size=images.shape[0],
        )
        self.log("val/loss", out["loss"].detach(), batch_size=images.shape[0])
        if "slot_masks" in out:
            self.log_object_discovery("val", out["slot_masks"], batch)
            self.log_object_discovery("val", self.mean_masks(out), batch, suffix="_mean")
        if "predicted_masks" in out:
            self.log_predicted_discovery("val", out["predicted_masks"], batch)

    def log_predicted_discovery(self, stage: str, masks: torch.Tensor, batch: dict) -> None:
        """``<stage>/fg_ari_predicted``: the foreground ARI of the first future frame's slot masks
        [B, K, H, W] as the dynamics predict it from the filtered context, before any refinement,
        against that frame's ground truth (where the data carry one). Near 0 while the context
        frames segment, it says the dynamics lose the objects (the rollouts draw the table alone),
        which the NLL hardly shows: the objects cover few pixels."""
        from lightning_modules.metrics.segmentation import foreground_ari

        if "mask" in batch:
            truth = batch["mask"][:, self.hparams.context]
            ari = foreground_ari(truth, masks)
            self.log(f"{stage}/fg_ari_predicted", ari.mean(), batch_size=masks.shape[0])

    def log_object_discovery(
        self, stage: str, slot_masks: torch.Tensor, batch: dict, suffix: str = ""
    ) -> None:
        """``<stage>/mask_entropy`` of the context frames' slot masks [B, T, K, H, W] and, where the
        data carry a ground-truth segmentation, ``<stage>/fg_ari`` (foreground ARI, objects and
        pusher against the table), ``<stage>/segment_iou`` (the best slot's IoU per foreground
        segment, averaged: the mean best overlap) and ``<stage>/segments_found`` (the share of
        segments a slot covers at IoU >= 0.5). The ARI scores the partition as a whole; the last
        two say whether segments have slots of their own. ``<stage>/fg_ari_first_frame`` is the
        ARI of the first frame alone, which discovery infers from the t = 0 prior; the later
        context frames start from the dynamics' prediction, so the two tell discovery from
        filtering. ``suffix`` ends every name (``_mean``: the masks decoded from the posteriors'
        means)."""
        from lightning_modules.metrics.segmentation import (
            foreground_ari,
            foreground_segment_iou,
            mask_entropy,
        )

        b, t = slot_masks.shape[:2]
        flat = slot_masks.flatten(0, 1)
        self.log(f"{stage}/mask_entropy{suffix}", mask_entropy(flat).mean(), batch_size=b)
        if "mask" in batch:
            truth = batch["mask"][:, :t].flatten(0, 1)
            ari = foreground_ari(truth, flat).view(b, t)
            self.log(f"{stage}/fg_ari{suffix}", ari.mean(), batch_size=b)
            self.log(f"{stage}/fg_ari_first_frame{suffix}", ari[:, 0].mean(), batch_size=b)
            iou = foreground_segment_iou(truth, flat)
            if len(iou):
                self.log(f"{stage}/segment_iou{suffix}", iou.mean(), batch_size=b)
                found = (iou >= 0.5).float().mean()
                self.log(f"{stage}/segments_found{suffix}", found, batch_size=b)

    def configure_optimizers(self):
        return torch.optim.Adam(
            self.parameters(), lr=self.hparams.lr, betas=(0.9, 0.999), weight_decay=0.0
        )

    # -- test: Table 1 ---------------------------------------------------------------------------
    def on_test_start(self) -> None:
        from lightning_modules.metrics.video import BestOfKVideoMetrics, fvd_metric_or_none

        self._test_metrics = BestOfKVideoMetrics().to(self.device)
        self._copy_last = BestOfKVideoMetrics().to(self.device)
        self._filtered = BestOfKVideoMetrics().to(self.device)
        self._fvd = fvd_metric_or_none(self.hparams.i3d_path)
        if self._fvd is not None:
            self._fvd = self._fvd.to(self.device)
        self._figure_batch = None

    def test_step(self, batch: dict, batch_idx: int) -> None:
        from lightning_modules.metrics.video import rollout_scores

        images, actions = batch["image"], batch["action"]
        context = self.hparams.context
        horizon = images.shape[1] - context
        rollouts = self.sample_rollouts(images, actions, horizon, self.hparams.eval_rollouts)
        slot_masks = self.context_masks(images, actions)
        if slot_masks is not None:
            self.log_object_discovery("test", slot_masks["sample"], batch)
            self.log_object_discovery("test", slot_masks["mean"], batch, suffix="_mean")
            self.log_predicted_discovery("test", slot_masks["predicted"], batch)
        target = images[:, context:]
        ssim, psnr = rollout_scores(rollouts, target)
        self._test_metrics.update(ssim=ssim, psnr=psnr)
        # the floor every model should clear: the last context frame held still over the future
        still = images[:, context - 1 : context, None].expand(-1, 1, horizon, -1, -1, -1)
        self._copy_last.update(still, target)
        # the ceiling: each future frame drawn by the model after seeing it (filtering)
        self._filtered.update(self.filtered_frames(images, actions)[:, None, context:], target)
        if self._fvd is not None:
            # realism of one sampled future per clip, context frames included (as the FVD protocol)
            self._fvd.update(images, torch.cat([images[:, :context], rollouts[:, 0]], dim=1))
        if self._figure_batch is None:
            n = min(self.hparams.figure_clips, images.shape[0])
            self._figure_batch = (images[:n], actions[:n], rollouts[:n], ssim[:n])

    def on_test_epoch_end(self) -> None:
        results = self._test_metrics.compute()
        self.log_dict({f"test/{k}": float(v) for k, v in results.items() if k != "num_sequences"})
        still, filtered = self._copy_last.compute(), self._filtered.compute()
        self.log_dict(
            {
                "test/copy_last_ssim": float(still["ssim_best"]),
                "test/copy_last_psnr": float(still["psnr_best"]),
                "test/filtered_ssim": float(filtered["ssim_best"]),
                "test/filtered_psnr": float(filtered["psnr_best"]),
            }
        )
        if self._fvd is not None:
            self.log("test/fvd", float(self._fvd.compute()))
        if self._figure_batch is not None and self.trainer.is_global_zero:
            self.log_test_figures(*self._figure_batch)

    def log_test_figures(self, images, actions, rollouts, ssim) -> None:
        from lightning_modules.plots.video import (
            rollout_gif,
            rollout_strip,
            slot_decomposition_strip,
        )

        context = self.hparams.context
        scores = ssim.mean(dim=2)  # [clips, rollouts], time-averaged SSIM
        for i in range(images.shape[0]):
            ranked = rollouts[i, scores[i].argsort(descending=True)]  # best first
            log_figure(
                self.trainer,
                rollout_strip(
                    images[i, :context], images[i, context:], rollouts[i], scores=scores[i]
                ),
                f"figures/rollouts_clip{i}.png",
            )
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / f"rollouts_clip{i}.gif"
                rollout_gif(images[i, :context], images[i, context:], ranked, path)
                log_file(self.trainer, path, "figures")
            decomposition = self.decompose(images[i : i + 1], actions[i : i + 1])
            if decomposition is not None:
                log_figure(
                    self.trainer,
                    slot_decomposition_strip(images[i], *decomposition),
                    f"figures/slots_clip{i}.png",
                )

    def decompose(self, images: torch.Tensor, actions: torch.Tensor):
        """(recon [T, 3, H, W], masks [T, K, 1, H, W], slot_images [T, K, 3, H, W]) or None."""
        return None

    def context_masks(
        self, images: torch.Tensor, actions: torch.Tensor
    ) -> dict[str, torch.Tensor] | None:
        """For models with slots (else None), the slot masks [B, T, K, H, W] of the context frames
        decoded from a posterior sample (``sample``) and from the posteriors' means (``mean``),
        and those [B, K, H, W] of the dynamics' prediction of the first future frame
        (``predicted``)."""
        return None

    def mean_masks(self, out: dict) -> torch.Tensor:
        """For models with slots (whose ``loss`` returns ``slot_masks``): the same context frames'
        masks [B, T, K, H, W] decoded from the refined posteriors' means instead of a sample."""
        raise NotImplementedError

    # -- to implement ----------------------------------------------------------------------------
    def loss(self, images: torch.Tensor, actions: torch.Tensor, horizon: int, step: int) -> dict:
        raise NotImplementedError

    def sample_rollouts(
        self, images: torch.Tensor, actions: torch.Tensor, horizon: int, samples: int
    ) -> torch.Tensor:
        raise NotImplementedError

    def filtered_frames(self, images: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Every frame [B, T, 3, H, W] as the model draws it after seeing it (and those before)."""
        raise NotImplementedError
