"""Which file in a fit's checkpoint folder ``--ckpt_path last`` resumes from.

Two kinds of file can hold a fit's latest training state: ``last.ckpt``, which the checkpoint
callback writes when it validates (``last-v1.ckpt`` and so on when a fresh fit found one there
already), and ``resume.ckpt``, which :mod:`intentlab.periodic_checkpoint` writes every few
minutes of training between validations and removes when it is superseded or the fit ends. The
newest of them (by modification time, as Lightning picks among its own "last" files; a tie goes
to ``last``) is the resume point. Light (no torch, no Lightning): the sweep runner uses it
before it starts a child.
"""

from __future__ import annotations

from pathlib import Path

LAST_STEM = "last"  # the checkpoint callback's CHECKPOINT_NAME_LAST
RESUME_FILE = "resume.ckpt"


def newest_resume_point(folder: str | Path) -> Path | None:
    """The newest of ``folder``'s ``last*.ckpt`` and ``resume.ckpt``; None if there is none."""
    folder = Path(folder)
    candidates = []
    for path in [*folder.glob(f"{LAST_STEM}*.ckpt"), folder / RESUME_FILE]:
        try:
            candidates.append((path.stat().st_mtime_ns, path.name != RESUME_FILE, path))
        except FileNotFoundError:
            continue
    return max(candidates)[2] if candidates else None
