"""One runner per sweep: an exclusive lock held for as long as ``intentlab sweep`` runs.

Two runners of the same sweep at once would both launch every child (twice the runs, every seed
counted twice) and, on a fresh store, race to create its schema. :class:`SweepLock` is an
``fcntl.flock`` on ``<store folder>/locks/sweep-<name>.lock`` (for a ``sqlite:///`` store; other
stores use ``logs/<name>/runner.lock``), taken before the runner opens the store. The operating
system releases it when the process ends, however it ends, so a crashed runner never leaves a
stale lock. The file holds the holder's host, pid, start time and command, which the refusal names.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
import time
from pathlib import Path


class SweepAlreadyRunning(RuntimeError):
    """Another process holds the sweep's lock."""


def lock_path(sweep_name: str, tracking_uri: str) -> Path:
    """Where the lock of ``sweep_name`` lives for the store at ``tracking_uri``."""
    from intentlab.tracking_store import safe_name, sqlite_store_dir

    safe = safe_name(sweep_name)
    folder = sqlite_store_dir(tracking_uri)
    return (folder / "locks" if folder is not None else Path("logs") / safe) / f"sweep-{safe}.lock"


class SweepLock:
    """``with SweepLock(path):`` -- raises :class:`SweepAlreadyRunning` naming the holder."""

    def __init__(self, path: Path, sweep_name: str) -> None:
        self.path, self.sweep_name = Path(path), sweep_name
        self._handle = None

    def holder(self) -> str:
        """The running holder as text, from the lock file."""
        try:
            info = json.loads(self.path.read_text() or "{}")
        except (OSError, ValueError):
            info = {}
        if not info:
            return "another process (no details in the lock file)"
        started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(info.get("started", 0)))
        return f"pid {info.get('pid')} on {info.get('host')} since {started} ({info.get('command', '')})"

    def acquire(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        handle = open(self.path, "a+")
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            raise SweepAlreadyRunning(
                f"sweep {self.sweep_name!r} is already being run by {self.holder()}; wait for it to finish or "
                f"stop it, then run this command again (lock: {self.path})"
            ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(
            json.dumps(
                {
                    "pid": os.getpid(),
                    "host": socket.gethostname(),
                    "started": time.time(),
                    "command": " ".join(["intentlab", *sys.argv[1:]])[:300],
                }
            )
        )
        handle.flush()
        self._handle = handle

    def release(self) -> None:
        if self._handle is not None:
            self._handle.seek(0)
            self._handle.truncate()
            fcntl.flock(self._handle.fileno(), fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None

    def __enter__(self) -> SweepLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()
