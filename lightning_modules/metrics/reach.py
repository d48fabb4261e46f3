"""Closed-loop reach metrics (I-SNN paper, Table 1 and Figure 3).

``outcomes [C, T]`` holds, for C task configurations and T trials each, the index of the object
the trial reached (0, 1, 2) or -1 for a failure (the step limit passed).
"""

from __future__ import annotations

import numpy as np

NUM_OBJECTS = 3


def success_rate(outcomes: np.ndarray) -> float:
    """Fraction of all trials that reached some object (Table 1, first column)."""
    return float((outcomes >= 0).mean())


def distinct_objects(outcomes: np.ndarray) -> np.ndarray:
    """``[C]``: how many different objects each configuration's trials reached (0 to 3)."""
    return np.array([len(set(row[row >= 0].tolist())) for row in outcomes], dtype=np.int64)


def configs_reaching(outcomes: np.ndarray) -> np.ndarray:
    """``[4]``: number of configurations reaching 0, 1, 2 and 3 distinct objects (Table 1, last columns)."""
    return np.bincount(distinct_objects(outcomes), minlength=NUM_OBJECTS + 1)


def outcome_histogram(outcomes: np.ndarray) -> np.ndarray:
    """``[4]``: trials reaching object 0, 1, 2, and failures (Figure 3)."""
    counts = np.bincount(outcomes[outcomes >= 0], minlength=NUM_OBJECTS)
    return np.append(counts, (outcomes < 0).sum())


def reach_metrics(outcomes: np.ndarray, stage: str = "eval") -> dict[str, float]:
    """The ``eval/...`` metrics logged for a closed-loop evaluation."""
    metrics = {f"{stage}/success_rate": success_rate(outcomes)}
    for k, count in enumerate(configs_reaching(outcomes)):
        metrics[f"{stage}/configs_reaching_{k}"] = float(count)
    metrics[f"{stage}/mean_distinct_objects"] = float(distinct_objects(outcomes).mean())
    return metrics
