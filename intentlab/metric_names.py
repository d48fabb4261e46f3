"""Metric names that changed, mapped to their current names, so sweep files and runs written under
an older name still report. Current convention (README, "Conventions"): a metric's name never
carries a hyperparameter; ``test/ade_min`` is the minimum over ``model.eval_samples`` futures, and
that count is a logged parameter of the run (it was ``test/ade_min10`` for 10 samples)."""

from __future__ import annotations

import re
import warnings

RENAMED = [
    (re.compile(r"^(val|test)/(ade|fde)_min\d+$"), r"\1/\2_min"),  # renamed in 0.1: k left the name
]


def current_metric_name(name: str) -> str:
    """The name a metric is logged under now (``test/ade_min10`` -> ``test/ade_min``)."""
    for pattern, replacement in RENAMED:
        if pattern.match(name):
            return pattern.sub(replacement, name)
    return name


def checked_metric_name(name: str, where: str) -> str:
    """:func:`current_metric_name`, with a DeprecationWarning naming ``where`` when it changed."""
    current = current_metric_name(name)
    if current != name:
        warnings.warn(
            f"{where}: metric {name!r} is now called {current!r} (the sample count is the run's "
            f"model.eval_samples parameter); the old name works for this release",
            DeprecationWarning,
            stacklevel=2,
        )
    return current
