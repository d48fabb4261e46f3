"""A sweep's progress as plain lines, for a runner whose output goes to a log file.

A progress bar redraws one line with carriage returns: in a file that is one line of megabytes
and says nothing about the children. When the runner's stderr is not a terminal it writes a
line like ::

    [18:40:12] ocssm-table1: 2 of 9 done, 0 failed, 5 to run; running: ours-seed1 (41 min,
    step 3000), op3-seed1 (41 min, step 4000)

when a child starts or ends and every ``STATUS_EVERY_S`` seconds between. The step is that of
the last validation the child printed (:mod:`intentlab.epoch_line`); a child resumed from its
``last.ckpt`` or a newer ``resume.ckpt`` (:mod:`intentlab.resume_point`) shows its last
validation before the stop until its next one.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from intentlab.epoch_line import EPOCH_LINE

STATUS_EVERY_S = 600.0  # a log file's line between a child's start and end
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


class Throttle:
    """Says when to show the sweep's state again: when it changed, or ``every_s`` after last time.

    The runner polls its children every few seconds; a terminal's bar is redrawn at most every
    second, a log file gets a line at most every ``STATUS_EVERY_S`` unless a child started or ended.
    """

    def __init__(self, every_s: float) -> None:
        self.every_s = every_s
        self.last_time = float("-inf")
        self.last_state: tuple | None = None

    def due(self, state: tuple, now: float | None = None) -> bool:
        """Whether to show ``state`` now; a True counts as shown."""
        now = time.time() if now is None else now
        if state == self.last_state and now - self.last_time < self.every_s:
            return False
        self.last_time, self.last_state = now, state
        return True
