"""Closed-loop evaluation of a reach policy in the simulator (I-SNN paper, section 5.2, Table 1).

New task configurations x trials: each trial samples z once (optimistic buffer or prior: the
policy's ``test_sampling``, or both for Table 1's comparison), holds it, and steps the policy until the end-effector is
within tolerance of a point above an object (success, and which object) or the step limit
passes (failure). The trials of one configuration run together: one batched policy call per
step, one render per active trial.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import torch
from tqdm.auto import tqdm

from lightning_modules.metrics.reach import NUM_OBJECTS, reach_metrics
from lightning_modules.plots.reach import attention_strip, histogram_figure, rollouts_gif


@dataclass
class TrialRecording:
    frames: list[np.ndarray] = field(default_factory=list)  # [H, W, 3] uint8 per step
    keypoints: list[np.ndarray] = field(default_factory=list)  # [C, 2] in [-1, 1] per step
    attention: np.ndarray | None = None  # [C]


@torch.no_grad()
def rollout_config(
    policy,
    scene,
    task,
    trials: int,
    max_steps: int,
    tolerance: float,
    denormalize,
    record: int = 0,
    sampling: str | None = None,
    normalize_pose=None,
    codes: torch.Tensor | None = None,
) -> tuple[np.ndarray, np.ndarray, list[TrialRecording]]:
    """Run ``trials`` trials on one task; returns outcomes [T] (object index or -1), steps [T],
    and recordings of the first ``record`` trials. ``codes [T, M]``: trial i holds z = codes[i]
    instead of a draw (the mode-allocation diagnostic)."""
    device = policy.device
    targets = task.targets(scene.settings)
    scene.reset(task)
    positions = np.repeat(task.start[None].astype(np.float64), trials, axis=0)
    outcomes = np.full(trials, -1, dtype=np.int64)
    steps = np.full(trials, max_steps, dtype=np.int64)
    active = np.ones(trials, dtype=bool)
    recordings = [TrialRecording() for _ in range(record)]
    z = None if codes is None else codes.to(device).unsqueeze(1)  # [T, 1, M]
    bound = scene.settings.max_step
    for step in range(max_steps):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        frames = []
        for i in idx:
            scene.set_end_effector(positions[i])
            frames.append(scene.render())
        images = (
            torch.from_numpy(np.stack(frames))
            .to(device)
            .permute(0, 3, 1, 2)
            .float()
            .div_(255.0)[:, None]
        )
        pose = torch.from_numpy(positions[idx]).float().to(device)[:, None]
        if normalize_pose is not None:
            pose = normalize_pose(pose)
        keypoints = policy.net.encode(images)  # [A, 1, C, 2]
        if z is None:  # sampled once per trial, held for the whole episode
            z = policy.sample_test_intentions(keypoints, pose, 1, sampling)  # [T, 1, M] or None
        actions, attention = policy.net.head(
            keypoints, None if z is None else z[torch.as_tensor(idx)], pose
        )
        u = denormalize(actions[:, 0, 0]).cpu().numpy().astype(np.float64)
        for j, i in enumerate(idx):
            if i < record:
                recordings[i].frames.append(frames[j])
                recordings[i].keypoints.append(keypoints[j, 0].cpu().numpy())
                if attention is not None and recordings[i].attention is None:
                    recordings[i].attention = attention[j, 0].cpu().numpy()
        positions[idx] += np.clip(u, -bound, bound)
        positions[idx, 2] = np.maximum(positions[idx, 2], 0.02)
        distance = np.linalg.norm(positions[idx, None] - targets[None], axis=-1)  # [A, 3]
        hit = distance.min(axis=1) <= tolerance
        outcomes[idx[hit]] = distance[hit].argmin(axis=1)
        steps[idx[hit]] = step + 1
        active[idx[hit]] = False
    return outcomes, steps, recordings


def evaluate(
    policy,
    scene,
    num_configs: int,
    trials: int,
    max_steps: int,
    tolerance: float,
    denormalize,
    seed: int,
    record: int = 0,
    progress: bool = True,
    sampling: str | None = None,
    normalize_pose=None,
    codes: torch.Tensor | None = None,
):
    """Outcomes ``[C, T]``, steps ``[C, T]`` and the recordings of the first configuration.
    ``sampling`` (``optimistic`` / ``prior``) overrides the policy's ``test_sampling``;
    ``denormalize`` maps the policy's actions to metres, ``normalize_pose`` metres to its pose input;
    ``codes [T, M]``: the same z per trial in every configuration instead of draws."""
    from datamodules.sims.reach_scene import sample_task

    rng = np.random.default_rng(seed)
    outcomes, steps, recordings = [], [], []
    desc = "closed-loop evaluation" + (f" ({sampling})" if sampling else "")
    for c in tqdm(range(num_configs), desc=desc, unit="config", disable=not progress):
        task = sample_task(rng, scene.settings)
        out, st, rec = rollout_config(
            policy,
            scene,
            task,
            trials,
            max_steps,
            tolerance,
            denormalize,
            record=record if c == 0 else 0,
            sampling=sampling,
            normalize_pose=normalize_pose,
            codes=codes,
        )
        outcomes.append(out)
        steps.append(st)
        recordings += rec
    return np.stack(outcomes), np.stack(steps), recordings


class ClosedLoopReachEvaluation(pl.Callback):
    """Runs :func:`evaluate` at the end of the test epoch of ``intentlab test`` (and of ``fit``
    with its final test) and logs, through ``self.log`` (so ``trainer.test()`` returns them),
    ``eval/success_rate`` and ``eval/configs_reaching_0..3``, then Figure 3, Figure 5 and a video.

    Args:
        num_configs, trials: new task configurations and trials per configuration (paper: 10 x 20).
        max_steps: step limit of a trial.
        seed: seed of the evaluation configurations (distinct from the data seed).
        video_trials: trials of the first configuration recorded for the video and Figure 5.
        compare_sampling: for I-SNN policies, also evaluate the other way of drawing z (optimistic
            buffer vs prior; Table 1 compares them) on the same configurations. Each sampling's
            metrics go to ``eval/<sampling>/...``; ``eval/...`` is always the policy's own
            ``test_sampling``.
        allocation_codes: I-SNN policies only: that many fixed codes (the policy's
            :meth:`allocation_intentions`: buffer entries or prior draws), each held by one trial
            in every configuration, and ``eval/codes_per_object_min`` / ``_max``,
            ``eval/codes_reaching_none``, ``eval/objects_without_code``, ``eval/code_purity``
            (:mod:`lightning_modules.metrics.mode_allocation`; 0: off).
    """

    def __init__(
        self,
        num_configs: int = 10,
        trials: int = 20,
        max_steps: int = 150,
        seed: int = 10_000,
        video_trials: int = 3,
        compare_sampling: bool = True,
        allocation_codes: int = 8,
    ) -> None:
        if allocation_codes < 0:
            raise ValueError(f"allocation_codes must be >= 0 (0: off), got {allocation_codes}")
        self.allocation_codes = allocation_codes
        self.num_configs, self.trials, self.max_steps = num_configs, trials, max_steps
        self.seed, self.video_trials, self.compare_sampling = seed, video_trials, compare_sampling
        self.outcomes: dict[str, np.ndarray] = {}

    @staticmethod
    def samplings(pl_module, compare: bool) -> list[str | None]:
        """The policy's own sampling first; None for policies without a choice (NN, CVAE)."""
        own = getattr(pl_module.hparams, "test_sampling", None)
        if getattr(pl_module.hparams, "objective", None) not in ("ids", "snn", "mc") or own is None:
            return [None]
        return [own] + ([s for s in ("optimistic", "prior") if s != own] if compare else [])

    def on_test_epoch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        from datamodules.sims.reach_scene import ReachScene

        dm = trainer.datamodule
        if not hasattr(dm, "scene_settings") or trainer.global_rank != 0:
            return
        scene = ReachScene(dm.scene_settings)
        was_training = pl_module.training
        pl_module.eval()
        metrics, recordings = {}, []
        try:
            for i, sampling in enumerate(self.samplings(pl_module, self.compare_sampling)):
                outcomes, steps, rec = evaluate(
                    pl_module,
                    scene,
                    self.num_configs,
                    self.trials,
                    self.max_steps,
                    dm.demo_settings.tolerance,
                    dm.denormalize,
                    self.seed,
                    record=self.video_trials if i == 0 else 0,
                    sampling=sampling,
                    normalize_pose=dm.normalize_pose,
                )
                self.outcomes[sampling or "policy"] = outcomes
                stages = (
                    ["eval"]
                    if sampling is None
                    else ([f"eval/{sampling}"] + (["eval"] if i == 0 else []))
                )
                for stage in stages:
                    metrics.update(reach_metrics(outcomes, stage))
                    metrics[f"{stage}/mean_steps_to_success"] = (
                        float(steps[outcomes >= 0].mean())
                        if (outcomes >= 0).any()
                        else float("nan")
                    )
                self._log_histogram(trainer, pl_module, outcomes, sampling)
                recordings = recordings or rec
            if self.allocation_codes and self.samplings(pl_module, False) != [None]:
                metrics.update(self.mode_allocation(pl_module, scene, dm))
        finally:
            scene.close()
            pl_module.train(was_training)
        pl_module.log_dict(metrics)  # so trainer.test() returns them beside the module's own
        self._log_rollouts(trainer, recordings)

    def mode_allocation(self, pl_module, scene, dm) -> dict[str, float]:
        """Which object each of ``allocation_codes`` fixed codes reaches, over the same
        configurations: ``eval/codes_*`` (see the class doc)."""
        from lightning_modules.metrics.mode_allocation import (
            allocation_summary,
            outcome_counts,
            scalar_summary,
        )

        dummy = torch.zeros(1, 1, 1, 2, device=pl_module.device)  # only the batch size is read
        codes = pl_module.allocation_intentions(dummy, None, self.allocation_codes)[0]
        outcomes, _, _ = evaluate(
            pl_module,
            scene,
            self.num_configs,
            self.allocation_codes,
            self.max_steps,
            dm.demo_settings.tolerance,
            dm.denormalize,
            self.seed,
            normalize_pose=dm.normalize_pose,
            codes=codes,
        )
        self.outcomes["allocation"] = outcomes
        summary = allocation_summary(outcome_counts(torch.from_numpy(outcomes), NUM_OBJECTS))
        return {f"eval/{k}": v for k, v in scalar_summary(summary).items()}

    def _log_histogram(self, trainer, pl_module, outcomes, sampling: str | None) -> None:
        from lightning_modules.logging_utils import log_figure

        name = getattr(pl_module.hparams, "objective", "policy") + (
            f", {sampling} z" if sampling else ""
        )
        suffix = f"_{sampling}" if sampling else ""
        log_figure(
            trainer,
            histogram_figure(outcomes, f"{name}: objects reached"),
            f"figures/reach_histogram{suffix}.png",
        )

    def _log_rollouts(self, trainer, recordings) -> None:
        from lightning_modules.logging_utils import log_figure, log_file

        if recordings and recordings[0].frames:
            log_figure(trainer, attention_strip(recordings[0]), "figures/reach_attention.png")
            with tempfile.TemporaryDirectory() as tmp:
                path = rollouts_gif(recordings, Path(tmp) / "reach_rollouts.gif")
                log_file(trainer, path, "figures")
