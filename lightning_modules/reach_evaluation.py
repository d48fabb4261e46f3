"""Closed-loop evaluation of a reach policy in the simulator (I-SNN paper, section 5.2, Table 1).

New task configurations x trials: each trial samples z once (optimistic buffer or prior: the
policy's ``test_sampling``, or both for Table 1's comparison), holds it, and steps the policy until the end-effector is
within tolerance of a point above an object (success, and which object) or the step limit
passes (failure). The trials of one configuration run together: one batched policy call per
step, one render per active trial.
"""

from __future__ import annotations

import io
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import torch
from tqdm.auto import tqdm

from lightning_modules.metrics.reach import outcome_histogram, reach_metrics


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
) -> tuple[np.ndarray, np.ndarray, list[TrialRecording]]:
    """Run ``trials`` trials on one task; returns outcomes [T] (object index or -1), steps [T],
    and recordings of the first ``record`` trials."""
    device = policy.device
    targets = task.targets(scene.settings)
    scene.reset(task)
    positions = np.repeat(task.start[None].astype(np.float64), trials, axis=0)
    outcomes = np.full(trials, -1, dtype=np.int64)
    steps = np.full(trials, max_steps, dtype=np.int64)
    active = np.ones(trials, dtype=bool)
    recordings = [TrialRecording() for _ in range(record)]
    z = None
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
):
    """Outcomes ``[C, T]``, steps ``[C, T]`` and the recordings of the first configuration.
    ``sampling`` (``optimistic`` / ``prior``) overrides the policy's ``test_sampling``;
    ``denormalize`` maps the policy's actions to metres, ``normalize_pose`` metres to its pose input."""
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
        )
        outcomes.append(out)
        steps.append(st)
        recordings += rec
    return np.stack(outcomes), np.stack(steps), recordings


def histogram_figure(outcomes: np.ndarray, title: str):
    """Figure 3: trials reaching each object, and failures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from datamodules.sims.reach_scene import OBJECT_NAMES

    fig, ax = plt.subplots(figsize=(4.5, 3))
    labels = [name.replace("_", "\n") for name in OBJECT_NAMES] + [
        "failure"
    ]  # two lines: no overlap
    ax.bar(labels, outcome_histogram(outcomes), color=["#e6d37a", "#2f4fd8", "#d8321f", "grey"])
    ax.tick_params(axis="x", labelsize=8)
    ax.set_ylabel("trials")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def attention_strip(recording: TrialRecording, snapshots: int = 5):
    """Figure 5: snapshots of a rollout with every keypoint (small, green) and the most-attended one (large, red)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    count = len(recording.frames)
    picks = np.linspace(0, count - 1, min(snapshots, count)).round().astype(int)
    fig, axes = plt.subplots(1, len(picks), figsize=(2.2 * len(picks), 2.4), squeeze=False)
    size = recording.frames[0].shape[0]
    for ax, t in zip(axes[0], picks):
        ax.imshow(recording.frames[t])
        pts = (recording.keypoints[t] + 1) / 2 * size - 0.5
        ax.scatter(pts[:, 0], pts[:, 1], s=8, c="lime")
        if recording.attention is not None:
            top = int(recording.attention.argmax())
            ax.scatter(
                pts[top, 0], pts[top, 1], s=80, facecolors="none", edgecolors="red", linewidths=1.5
            )
        ax.set_title(f"step {t}", fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    return fig


def gif_bytes(recordings: list[TrialRecording], scale: int = 3) -> bytes:
    """The recorded trials side by side as an animated GIF."""
    from PIL import Image

    length = max(len(r.frames) for r in recordings)
    size = recordings[0].frames[0].shape[0]
    frames = []
    for t in range(length):
        row = [r.frames[min(t, len(r.frames) - 1)] for r in recordings]
        frames.append(
            Image.fromarray(np.concatenate(row, axis=1)).resize(
                (size * scale * len(row), size * scale)
            )
        )
    buffer = io.BytesIO()
    frames[0].save(
        buffer, format="GIF", save_all=True, append_images=frames[1:], duration=80, loop=0
    )
    return buffer.getvalue()


class ClosedLoopReachEvaluation(pl.Callback):
    """Runs :func:`evaluate` at the end of ``intentlab test`` (and of ``fit`` with its final test)
    and logs ``eval/success_rate``, ``eval/configs_reaching_0..3``, Figure 3, Figure 5 and a video.

    Args:
        num_configs, trials: new task configurations and trials per configuration (paper: 10 x 20).
        max_steps: step limit of a trial.
        seed: seed of the evaluation configurations (distinct from the data seed).
        video_trials: trials of the first configuration recorded for the video and Figure 5.
        compare_sampling: for I-SNN policies, also evaluate the other way of drawing z (optimistic
            buffer vs prior; Table 1 compares them) on the same configurations. Each sampling's
            metrics go to ``eval/<sampling>/...``; ``eval/...`` is always the policy's own
            ``test_sampling``.
    """

    def __init__(
        self,
        num_configs: int = 10,
        trials: int = 20,
        max_steps: int = 150,
        seed: int = 10_000,
        video_trials: int = 3,
        compare_sampling: bool = True,
    ) -> None:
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

    def on_test_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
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
        finally:
            scene.close()
            pl_module.train(was_training)
        for logger in trainer.loggers:
            logger.log_metrics(metrics, step=trainer.global_step)
        self._log_rollouts(trainer, recordings)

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
                path = Path(tmp) / "reach_rollouts.gif"
                path.write_bytes(gif_bytes(recordings))
                log_file(trainer, path, "figures")
