"""Piecewise-constant schedules over training steps, e.g. ``[[0, 5], [300000, 10]]`` (J = 5 rollouts,
then 10 from step 300k; the world-model paper's appendix B.2)."""

from __future__ import annotations

from collections.abc import Sequence


def check_schedule(
    schedule: Sequence[Sequence[float]], name: str, minimum: float | None = None
) -> list[tuple[int, float]]:
    """Validate ``[[step, value], ...]`` (first step 0, steps increasing, every value >= ``minimum``
    when given); raises naming ``name``."""
    pairs = [tuple(p) for p in schedule]
    if not pairs or any(len(p) != 2 for p in pairs):
        raise ValueError(
            f"{name} must be a non-empty list of [step, value] pairs, got {schedule!r}"
        )
    steps = [int(p[0]) for p in pairs]
    if steps[0] != 0 or any(b <= a for a, b in zip(steps, steps[1:])):
        raise ValueError(f"{name}: steps must start at 0 and increase, got {steps}")
    if minimum is not None:
        low = [p for p in pairs if not p[1] >= minimum]
        if low:
            raise ValueError(f"{name}: every value must be >= {minimum:g}, got {list(low[0])}")
    return [(int(s), v) for s, v in pairs]


def schedule_value(schedule: Sequence[tuple[int, float]], step: int):
    """The value of the last pair whose step is <= ``step``."""
    value = schedule[0][1]
    for start, v in schedule:
        if step >= start:
            value = v
    return value
