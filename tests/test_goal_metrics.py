import pytest
import torch

from lightning_modules.metrics.goal import Coverage, MinDistance


def test_min_distance_is_the_mean_distance_to_the_nearest_target():
    targets = torch.tensor([[[0.0, 0.0], [1.0, 0.0]], [[0.5, 0.5], [0.9, 0.9]]])
    predictions = torch.tensor([[[0.3, 0.4], [1.0, 0.1]], [[0.5, 0.5], [0.5, 0.8]]])
    metric = MinDistance()
    metric.update(predictions, targets)
    # nearest distances: 0.5, 0.1, 0.0, 0.3
    assert metric.compute().item() == pytest.approx((0.5 + 0.1 + 0.0 + 0.3) / 4)


def test_coverage_counts_targets_hit_by_any_sample():
    targets = torch.tensor(
        [[[0.1, 0.1], [0.5, 0.5], [0.9, 0.9]], [[0.2, 0.8], [0.8, 0.2], [0.5, 0.5]]]
    )
    predictions = torch.tensor(
        [
            [[0.11, 0.1], [0.5, 0.52], [0.5, 0.5]],  # hits targets 0 and 1 -> 2/3
            [[0.5, 0.5], [0.5, 0.5], [0.5, 0.5]],  # a deterministic predictor: one target -> 1/3
        ]
    )
    metric = Coverage(radius=0.05)
    metric.update(predictions, targets)
    assert metric.compute().item() == pytest.approx((2 / 3 + 1 / 3) / 2)


def test_coverage_rejects_a_non_positive_radius():
    with pytest.raises(ValueError, match="radius"):
        Coverage(radius=0.0)
