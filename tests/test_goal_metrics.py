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


def test_mode_allocation_counts_each_codes_object_against_a_hand_count():
    from lightning_modules.metrics.mode_allocation import ModeAllocation, reached_objects

    # two images, three objects each (object k keeps its identity), four codes
    objects = torch.tensor(
        [[[0.1, 0.1], [0.5, 0.5], [0.9, 0.9]], [[0.9, 0.1], [0.2, 0.8], [0.5, 0.2]]]
    )
    predictions = torch.stack(
        [
            # code 0 -> object 0 twice; code 1 -> object 0, then none; code 2 -> object 1 twice;
            # code 3 -> none twice
            torch.tensor([[0.12, 0.1], [0.1, 0.12], [0.5, 0.52], [0.3, 0.3]]),
            torch.tensor([[0.9, 0.12], [0.6, 0.6], [0.21, 0.8], [0.7, 0.7]]),
        ]
    )
    assert reached_objects(predictions, objects, 0.05).tolist() == [[0, 0, 1, 3], [0, 3, 1, 3]]
    metric = ModeAllocation(codes=4, objects=3, radius=0.05)
    metric.update(predictions[:1], objects[:1])
    metric.update(predictions[1:], objects[1:])
    out = metric.compute()
    # code 1's mode is a tie (object 0 once, none once): argmax takes the first, object 0
    assert out["codes_per_object"].tolist() == [2, 1, 0]
    assert float(out["codes_reaching_none"]) == pytest.approx(0.25)
    assert float(out["objects_without_code"]) == 1
    assert float(out["code_purity"]) == pytest.approx((1 + 0.5 + 1 + 1) / 4)
    with pytest.raises(ValueError, match="expected 4 codes and 3 objects"):
        metric.update(predictions[:, :3], objects)
