"""Which file in a fit's checkpoint folder ``--ckpt_path last`` resumes from.

Two files can hold a fit's latest training state: ``last.ckpt``, which the checkpoint callback
writes when it validates, and ``resume.ckpt``, which :mod:`intentlab.periodic_checkpoint` writes
every few minutes of training between validations and removes when the fit ends. The newer of
the two (by modification time, as Lightning picks among its own "last" files) is the resume
point. Light (no torch, no Lightning): the sweep runner uses it before it starts a child.
"""

from __future__ import annotations

from pathlib import Path

LAST_FILE = "last.ckpt"
RESUME_FILE = "resume.ckpt"


def newest_resume_point(folder: str | Path) -> Path | None:
    """The newer of ``folder/last.ckpt`` and ``folder/resume.ckpt``, or None if neither exists."""
    candidates = []
    for name in (LAST_FILE, RESUME_FILE):
        path = Path(folder) / name
        try:
            candidates.append((path.stat().st_mtime_ns, name == RESUME_FILE, path))
        except FileNotFoundError:
            continue
    return max(candidates)[2] if candidates else None
