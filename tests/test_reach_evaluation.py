"""The closed-loop evaluation loop: an oracle policy whose z names the object reaches exactly that
object; a tiny untrained I-SNN gives consistent counts; the figures are produced."""

import numpy as np
import torch

from datamodules.sims.reach_scene import ReachScene, ReachSceneSettings
from lightning_modules.intention_policy import IntentionPolicy
from lightning_modules.metrics.reach import configs_reaching, reach_metrics
from lightning_modules.plots.reach import attention_strip, histogram_figure, rollouts_gif
from lightning_modules.reach_evaluation import evaluate


class OraclePolicy(torch.nn.Module):
    """Moves straight to the object whose index is its z (trial i gets z = i mod 3)."""

    def __init__(self, scene):
        super().__init__()
        self.scene = scene
        self.net = self

    @property
    def device(self):
        return torch.device("cpu")

    def encode(self, images):
        return torch.zeros(images.shape[0], 1, 4, 2)

    def sample_test_intentions(self, keypoints, pose, count, sampling=None):
        return (torch.arange(keypoints.shape[0]) % 3).float().reshape(-1, 1, 1)

    def head(self, keypoints, z, pose):
        targets = torch.as_tensor(self.scene.task.targets(self.scene.settings), dtype=torch.float32)
        u = targets[z[:, 0, 0].long()] - pose[:, 0]
        return u[:, None, None], None


def test_an_oracle_reaches_exactly_the_object_its_intention_names():
    scene = ReachScene(ReachSceneSettings())
    try:
        outcomes, steps, _ = evaluate(
            OraclePolicy(scene),
            scene,
            num_configs=3,
            trials=6,
            max_steps=100,
            tolerance=0.015,
            denormalize=lambda u: u,
            seed=0,
            progress=False,
        )
    finally:
        scene.close()
    assert outcomes.tolist() == [[0, 1, 2, 0, 1, 2]] * 3
    assert (steps < 100).all()
    assert configs_reaching(outcomes).tolist() == [0, 0, 0, 3]
    assert reach_metrics(outcomes)["eval/success_rate"] == 1.0


def test_a_tiny_policy_gives_consistent_counts_and_figures(tmp_path):
    torch.manual_seed(0)
    policy = IntentionPolicy(
        objective="ids",
        action_dim=3,
        pose_dim=3,
        trunk_channels=(4,),
        trunk_kernel_sizes=(3,),
        trunk_strides=(2,),
        attention_hidden=(8,),
        control_hidden=(8,),
        test_sampling="prior",
    )
    policy.eval()
    scene = ReachScene(ReachSceneSettings())
    try:
        outcomes, steps, recordings = evaluate(
            policy,
            scene,
            num_configs=2,
            trials=4,
            max_steps=12,
            tolerance=0.015,
            denormalize=lambda u: u * 0.01,
            seed=1,
            record=2,
            progress=False,
        )
    finally:
        scene.close()
    assert outcomes.shape == (2, 4) and set(np.unique(outcomes)) <= {-1, 0, 1, 2}
    assert ((steps == 12) == (outcomes < 0)).all()  # failures used the whole budget
    metrics = reach_metrics(outcomes)
    assert sum(metrics[f"eval/configs_reaching_{k}"] for k in range(4)) == 2
    assert metrics["eval/success_rate"] == (outcomes >= 0).mean()
    assert len(recordings) == 2 and len(recordings[0].frames) == len(recordings[0].keypoints) > 0
    assert recordings[0].attention.shape == (4,)
    histogram_figure(outcomes, "t")
    attention_strip(recordings[0])
    gif = rollouts_gif(recordings, tmp_path / "trials.gif")
    from PIL import Image

    with Image.open(gif) as image:  # two trials side by side, upscaled 3x, the grid's 2 px border
        size = recordings[0].frames[0].shape[0] * 3
        assert image.size == (2 * size + 3 * 2, size + 2 * 2)
        assert image.n_frames <= max(len(r.frames) for r in recordings)


def test_fixed_codes_are_held_by_their_trial_in_every_configuration_and_counted_per_object():
    from lightning_modules.metrics.mode_allocation import allocation_summary, outcome_counts

    scene = ReachScene(ReachSceneSettings())
    codes = torch.tensor([[2.0], [0.0], [2.0], [1.0]])  # the oracle reaches object z
    try:
        outcomes, _, _ = evaluate(
            OraclePolicy(scene),
            scene,
            num_configs=3,
            trials=4,
            max_steps=100,
            tolerance=0.015,
            denormalize=lambda u: u,
            seed=0,
            progress=False,
            codes=codes,
        )
    finally:
        scene.close()
    assert outcomes.tolist() == [[2, 0, 2, 1]] * 3
    summary = allocation_summary(outcome_counts(torch.from_numpy(outcomes), 3))
    assert summary["codes_per_object"].tolist() == [1, 1, 2]
    assert float(summary["codes_reaching_none"]) == 0 and float(summary["code_purity"]) == 1
    counts = outcome_counts(torch.tensor([[0, -1], [0, 2]]), 3)
    assert counts.tolist() == [[2, 0, 0, 0], [0, 0, 1, 1]]  # none is the last column
