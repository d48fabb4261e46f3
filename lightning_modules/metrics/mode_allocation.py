"""Mode allocation of a multi-modal policy: which object each intention code reaches.

A fixed set of C codes (the same z for every input: buffer entries, prior draws, or for the CVAE
the same standard-normal noise pushed through p(z | x)) is decoded on every validation input.
A prediction reaches object k when it lies within the hit radius of object k (the nearest one
when several do), else it reaches none. Objects keep their identity across inputs (Predict the
Goal: target k is always drawn in colour k; reach: object k is the k-th object of the scene).

Per code, its *object* is the outcome it reaches most often (its mode, "none" included). Reported:

* ``codes_per_object`` ``[K]``: how many codes have object k as their mode;
* ``codes_reaching_none``: the fraction of codes whose mode is "none";
* ``objects_without_code``: objects that are no code's mode (a mode the policy cannot select);
* ``code_purity``: the mean over codes of how often a code reaches its own mode (1: every code
  always selects the same object, whatever the input).

This tests the hypothesis that IDS locks its codes onto few objects early (I-SNN paper,
section 4.3's argmin keeps one sample per window): many codes on one object and objects without
a code, where an even allocation gives about C / K codes each.
"""

from __future__ import annotations

import torch
from torchmetrics import Metric


def reached_objects(
    predictions: torch.Tensor, objects: torch.Tensor, radius: float
) -> torch.Tensor:
    """``predictions [B, C, 2]``, ``objects [B, K, 2]`` -> ``[B, C]`` the index of the object each
    prediction reaches (the nearest within ``radius``), or K for none."""
    distance = torch.linalg.vector_norm(predictions.unsqueeze(2) - objects.unsqueeze(1), dim=-1)
    nearest = distance.min(dim=-1)
    none = torch.full_like(nearest.indices, objects.shape[1])
    return torch.where(nearest.values <= radius, nearest.indices, none)


class ModeAllocation(Metric):
    """Counts ``[C, K + 1]`` of which object (or none, the last column) each code reaches."""

    full_state_update = False

    def __init__(self, codes: int, objects: int, radius: float, **kwargs) -> None:
        super().__init__(**kwargs)
        if codes < 1 or objects < 1 or radius <= 0:
            raise ValueError(
                f"mode allocation needs codes >= 1, objects >= 1 and radius > 0, got {codes}, "
                f"{objects}, {radius}"
            )
        self.radius = radius
        self.add_state("counts", default=torch.zeros(codes, objects + 1), dist_reduce_fx="sum")

    def update(self, predictions: torch.Tensor, objects: torch.Tensor) -> None:
        """``predictions [B, C, 2]`` (code c in column c for every input), ``objects [B, K, 2]``."""
        if (
            predictions.shape[1] != self.counts.shape[0]
            or objects.shape[1] != self.counts.shape[1] - 1
        ):
            raise ValueError(
                f"expected {self.counts.shape[0]} codes and {self.counts.shape[1] - 1} objects, got "
                f"predictions {tuple(predictions.shape)} and objects {tuple(objects.shape)}"
            )
        reached = reached_objects(predictions, objects, self.radius)  # [B, C]
        one_hot = torch.nn.functional.one_hot(reached, self.counts.shape[1]).to(self.counts)
        self.counts += one_hot.sum(0)

    def compute(self) -> dict[str, torch.Tensor]:
        return allocation_summary(self.counts)


def allocation_summary(counts: torch.Tensor) -> dict[str, torch.Tensor]:
    """The module doc's numbers from ``counts [C, K + 1]`` (code c reached object k, or none in
    the last column, that many times)."""
    counts = counts.float()
    objects = counts.shape[1] - 1
    mode = counts.argmax(dim=1)  # [C]
    per_object = torch.bincount(mode, minlength=objects + 1).to(counts)
    total = counts.sum(1).clamp(min=1)
    return {
        "codes_per_object": per_object[:objects],
        "codes_reaching_none": per_object[objects] / counts.shape[0],
        "objects_without_code": (per_object[:objects] == 0).sum().to(counts),
        "code_purity": (counts.max(dim=1).values / total).mean(),
    }


def scalar_summary(summary: dict[str, torch.Tensor]) -> dict[str, float]:
    """:func:`allocation_summary` as the logged scalars: ``codes_per_object`` becomes its
    ``codes_per_object_min`` and ``_max``."""
    scalars = {k: float(v) for k, v in summary.items() if k != "codes_per_object"}
    low, high = summary["codes_per_object"].aminmax()
    return {**scalars, "codes_per_object_min": float(low), "codes_per_object_max": float(high)}


def outcome_counts(outcomes: torch.Tensor, objects: int) -> torch.Tensor:
    """``outcomes [inputs, C]`` (the object code c reached on each input, -1 for none) ->
    ``counts [C, objects + 1]`` for :func:`allocation_summary`."""
    index = torch.where(outcomes < 0, objects, outcomes).long()
    return torch.nn.functional.one_hot(index, objects + 1).sum(0).float()
