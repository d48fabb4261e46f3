"""A sweep's progress as plain lines, for a runner whose output goes to a log file.

A progress bar redraws one line with carriage returns: in a file that is one line of megabytes
and says nothing about the children. When the runner's stderr is not a terminal it writes a
line like ::

    [18:40:12] ocssm-table1: 2 of 9 done, 0 failed, 5 to run; running: ours-seed1 (41 min,
    step 3000), op3-seed1 (41 min, step 4000)

when a child starts or ends and every ``every_s`` seconds between. The step is that of the last
validation the child printed (:mod:`intentlab.epoch_line`);
a child resumed from its ``last.ckpt`` shows the step it resumed from until its next one.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from intentlab.epoch_line import EPOCH_LINE

TAIL_BYTES = 64 * 1024  # a validation line is a few hundred bytes; warnings between are fewer


def last_step(log_path: Path) -> int | None:
    """The step of the last validation line in a child's log, or None when there is none yet."""
    try:
        with open(log_path, "rb") as log:
            log.seek(0, 2)
            log.seek(max(0, log.tell() - TAIL_BYTES))
            tail = log.read().decode("utf-8", errors="replace")
    except FileNotFoundError:
        return None
    steps = EPOCH_LINE.findall(tail)
    return int(steps[-1]) if steps else None


@dataclass
class RunningChild:
    name: str
    started: float
    log_path: Path

    def describe(self, now: float) -> str:
        minutes = f"{(now - self.started) / 60:.0f} min"
        step = last_step(self.log_path)
        return (
            f"{self.name} ({minutes})" if step is None else f"{self.name} ({minutes}, step {step})"
        )


def status_line(
    sweep: str,
    total: int,
    done: int,
    failed: int,
    left: int,
    running: list[RunningChild],
    now: float | None = None,
) -> str:
    """One line: the counts, then each running child with its minutes and last logged step.

    ``done`` counts the children finished before this runner started as well as those it ran.
    """
    now = time.time() if now is None else now
    clock = time.strftime("%H:%M:%S", time.localtime(now))
    line = f"[{clock}] {sweep}: {done} of {total} done, {failed} failed, {left} to run"
    if running:
        line += "; running: " + ", ".join(child.describe(now) for child in running)
    return line


class StatusPrinter:
    """Prints :func:`status_line` when the counts change and at least every ``every_s`` seconds."""

    def __init__(self, sweep: str, stream, every_s: float = 600.0) -> None:
        self.sweep = sweep
        self.stream = stream
        self.every_s = every_s
        self.last_time = float("-inf")
        self.last_counts: tuple[int, ...] | None = None

    def update(
        self, total: int, done: int, failed: int, left: int, running: list[RunningChild]
    ) -> bool:
        """Print a line if the counts changed or ``every_s`` passed; returns whether it did."""
        now = time.time()
        counts = (done, failed, left, len(running))
        if counts == self.last_counts and now - self.last_time < self.every_s:
            return False
        print(
            status_line(self.sweep, total, done, failed, left, running, now),
            file=self.stream,
            flush=True,
        )
        self.last_time, self.last_counts = now, counts
        return True
