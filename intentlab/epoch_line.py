"""The one line a child prints per validation epoch, written by one module and read by another.

:class:`intentlab.progress.EpochSummary` writes it (``epoch 19/10000 step 1000 (1144s):
train/loss=1409.9559 val/fg_ari=0.0011``); the sweep runner's status lines
(:mod:`intentlab.sweep_status`) read the step back from a child's log. Both use this module, so
the format cannot drift apart. It imports nothing heavy: the sweep runner starts without Lightning.
"""

from __future__ import annotations

import re

EPOCH_LINE = re.compile(r"^epoch \d+/\d+ step (\d+) ", re.MULTILINE)


def epoch_line(
    epoch: int, max_epochs: int | None, step: int, seconds: float, values: dict[str, float]
) -> str:
    """The line for one validation epoch; ``values`` are shown sorted by name, 4 decimals."""
    shown = " ".join(f"{k}={v:.4f}" for k, v in sorted(values.items()))
    return f"epoch {epoch}/{max_epochs} step {step} ({seconds:.0f}s): {shown}"
