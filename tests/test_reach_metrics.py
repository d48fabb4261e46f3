import numpy as np
import pytest

from lightning_modules.metrics.reach import (
    configs_reaching,
    distinct_objects,
    outcome_histogram,
    reach_metrics,
)


def test_table1_counts_against_hand_computed_values():
    outcomes = np.array(
        [
            [0, 0, 0, 0],  # one object
            [0, 1, 2, -1],  # three objects, one failure
            [-1, -1, -1, -1],  # nothing
            [2, 1, 2, 1],  # two objects
        ]
    )
    assert distinct_objects(outcomes).tolist() == [1, 3, 0, 2]
    assert configs_reaching(outcomes).tolist() == [1, 1, 1, 1]
    assert outcome_histogram(outcomes).tolist() == [5, 3, 3, 5]  # objects 0, 1, 2, failures
    metrics = reach_metrics(outcomes)
    assert metrics["eval/success_rate"] == pytest.approx(11 / 16)
    assert (
        metrics["eval/configs_reaching_3"] == 1.0 and metrics["eval/mean_distinct_objects"] == 1.5
    )
