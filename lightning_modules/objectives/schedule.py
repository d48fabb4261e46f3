"""Piecewise-constant schedules over training steps, e.g. ``[[0, 5], [300000, 10]]`` (J = 5 rollouts,
then 10 from step 300k; the world-model paper's appendix B.2). The one validator and the one lookup
for every schedule in the project: the GECO target, the number of training rollouts and the video
data's rollout curriculum."""

from __future__ import annotations

from collections.abc import Sequence


def check_schedule(
    schedule: Sequence[Sequence[float]],
    name: str,
    minimum: float | None = None,
    maximum: float | None = None,
    non_decreasing: bool = False,
    integer: bool = False,
) -> list[tuple[int, float]]:
    """Validate ``[[step, value], ...]``; raises ValueError naming ``name``.

    Args:
        schedule: the pairs, first step 0, steps strictly increasing.
        name: the setting's name for error messages (``model.geco_target``).
        minimum: every value must be >= this, when given.
        maximum: every value must be <= this, when given.
        non_decreasing: values must never decrease from one pair to the next.
        integer: values are cast to int (a rollout length).

    Returns:
        The pairs as ``(int step, value)`` tuples.
    """
    pairs = [tuple(p) for p in schedule]
    if not pairs or any(len(p) != 2 for p in pairs):
        raise ValueError(
            f"{name} must be a non-empty list of [step, value] pairs, got {schedule!r}"
        )
    steps = [int(p[0]) for p in pairs]
    if steps[0] != 0 or any(b <= a for a, b in zip(steps, steps[1:])):
        raise ValueError(f"{name}: steps must start at 0 and increase, got {steps}")
    values = [int(p[1]) if integer else p[1] for p in pairs]
    for bound, outside, word in (
        (minimum, lambda v: not v >= minimum, ">="),
        (maximum, lambda v: not v <= maximum, "<="),
    ):
        low = [list(p) for p, v in zip(pairs, values) if bound is not None and outside(v)]
        if low:
            raise ValueError(f"{name}: every value must be {word} {bound:g}, got {low[0]}")
    if non_decreasing and any(b < a for a, b in zip(values, values[1:])):
        raise ValueError(f"{name}: values must not decrease, got {values}")
    return list(zip(steps, values))


def schedule_value(schedule: Sequence[tuple[int, float]], step: int):
    """The value of the last pair whose step is <= ``step``."""
    value = schedule[0][1]
    for start, v in schedule:
        if step >= start:
            value = v
    return value
