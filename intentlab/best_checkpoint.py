"""``best.ckpt``: a checkpoint folder's best state under a fixed name.

The fit's checkpoint callback (:mod:`intentlab.model_checkpoint`) keeps ``best.ckpt`` the same
file as its best top-k checkpoint, the state the fit's test numbers come from; a sweep variant
that starts from another child (``checkpoints:``) reads it. Kept apart from the callback, without
torch or Lightning, so the sweep runner can check an upstream folder before it launches a child.
"""

from __future__ import annotations

import errno
import os
import re
import shutil
from pathlib import Path

BEST_FILE = "best.ckpt"
_NOT_TOP_K = re.compile(r"(last|best)(-v\d+)?|resume")  # stems of a folder's other files
_NO_HARD_LINK = {errno.EXDEV, errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK}


def link_or_copy(source: str | Path, target: str | Path) -> None:
    """``target`` a hard link to ``source``; a copy with its times (``shutil.copy2``) where the
    file system has no hard links. Any other error is raised."""
    try:
        os.link(source, target)
    except OSError as err:
        if err.errno not in _NO_HARD_LINK:
            raise
        shutil.copy2(source, target)


def link_best(source: Path) -> Path:
    """Make ``best.ckpt`` in ``source``'s folder the same file as ``source``, atomically (a
    reader sees the old best or the new one, never part of a file); nothing is written when it
    already is (the same file, or a copy of the same size and modification time). Returns its
    path."""
    target = source.parent / BEST_FILE
    if target.exists():
        now, then = source.stat(), target.stat()
        if os.path.samestat(now, then) or (now.st_size, now.st_mtime_ns) == (
            then.st_size,
            then.st_mtime_ns,
        ):
            return target
    partial = target.with_name(f".{BEST_FILE}.partial")
    partial.unlink(missing_ok=True)
    link_or_copy(source, partial)
    os.replace(partial, target)
    return target


def best_checkpoint(folder: Path) -> Path:
    """``folder``'s ``best.ckpt``; for a folder written before the callback kept it, made from
    the folder's one top-k file (``save_top_k: 1``, the configs' default).

    Raises:
        FileNotFoundError: no ``best.ckpt`` and not exactly one top-k file, naming the folder.
    """
    folder = Path(folder)
    target = folder / BEST_FILE
    if target.is_file():
        return target
    top_k = sorted(p for p in folder.glob("*.ckpt") if not _NOT_TOP_K.fullmatch(p.stem))
    if len(top_k) != 1:
        found = ", ".join(p.name for p in top_k) or "none"
        raise FileNotFoundError(
            f"{folder}: no {BEST_FILE} and {len(top_k)} top-k checkpoints ({found}), so the "
            f"best state is not known; link the one to start from as {folder / BEST_FILE}"
        )
    return link_best(top_k[0])
