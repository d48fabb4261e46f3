"""On-disk cache of a generated data set: one folder per generator setting.

``<root>/<name>-<key>/`` holds ``arrays.npz`` and ``manifest.json``. The key is a hash of the
generator's settings, so a changed setting gets a new folder. The manifest records the settings
and a SHA-256 over the array contents (names, dtypes, shapes, bytes: independent of zip
timestamps), and is written last, atomically: a folder without a valid manifest is a partial
write, and an array file whose checksum disagrees with the manifest is corrupted. Either way
:meth:`DatasetCache.ensure` regenerates it.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

MANIFEST = "manifest.json"
ARRAYS = "arrays.npz"
FORMAT_VERSION = 1


class CorruptCacheError(RuntimeError):
    """The cached arrays do not match their manifest (or either is missing)."""


def settings_key(settings: Mapping[str, Any]) -> str:
    blob = json.dumps({"format": FORMAT_VERSION, **settings}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def read_manifest(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise CorruptCacheError(f"{path}: missing or unreadable manifest ({err})") from err


def arrays_checksum(arrays: Mapping[str, np.ndarray]) -> str:
    digest = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        digest.update(a.tobytes())
    return digest.hexdigest()


def atomic_write(path: Path, write: Callable[[Any], None], mode: str = "wb") -> None:
    """Write ``path`` through ``write(handle)`` into a temporary file in the same folder, fsync, then
    ``os.replace``: readers see the old file or the whole new one, never a partial write."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would hide a shared cache from other users
    try:
        with os.fdopen(fd, mode) as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def report_repair(folder: Path, problem: str) -> None:
    """One line on stderr when an existing cache folder is found damaged and is regenerated (a
    folder that does not exist yet is simply generated)."""
    if folder.exists():
        print(
            f"cache {folder} is damaged ({problem}); generating it again",
            file=sys.stderr,
            flush=True,
        )


class DatasetCache:
    def __init__(self, root: str | Path, name: str, settings: Mapping[str, Any]) -> None:
        self.settings = dict(settings)
        self.key = settings_key(self.settings)
        self.folder = Path(root) / f"{name}-{self.key}"

    @property
    def manifest_path(self) -> Path:
        return self.folder / MANIFEST

    @property
    def arrays_path(self) -> Path:
        return self.folder / ARRAYS

    def manifest(self) -> dict[str, Any]:
        return read_manifest(self.manifest_path)

    def write(self, arrays: Mapping[str, np.ndarray]) -> str:
        self.folder.mkdir(parents=True, exist_ok=True)
        self.manifest_path.unlink(missing_ok=True)  # invalid until the new manifest lands
        checksum = arrays_checksum(arrays)
        atomic_write(self.arrays_path, lambda f: np.savez(f, **arrays))
        manifest = {
            "format": FORMAT_VERSION,
            "settings": self.settings,
            "checksum": checksum,
            "arrays": {
                k: {"dtype": v.dtype.str, "shape": list(v.shape)} for k, v in arrays.items()
            },
        }
        atomic_write(
            self.manifest_path, lambda f: json.dump(manifest, f, indent=2, default=str), mode="w"
        )
        return checksum

    def load(self) -> dict[str, np.ndarray]:
        """Load and verify; raises :class:`CorruptCacheError` on any mismatch."""
        manifest = self.manifest()
        try:
            with np.load(self.arrays_path) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except Exception as err:  # truncated zip, bad header, missing file, ...
            raise CorruptCacheError(f"{self.arrays_path}: unreadable ({err})") from err
        if arrays_checksum(arrays) != manifest.get("checksum"):
            raise CorruptCacheError(
                f"{self.arrays_path}: checksum does not match {self.manifest_path}"
            )
        return arrays

    def problem(self) -> str | None:
        """What is wrong with the cached copy (None: valid)."""
        try:
            self.load()
        except CorruptCacheError as err:
            return str(err)
        return None

    def is_valid(self) -> bool:
        return self.problem() is None

    def ensure(self, generate: Callable[[], Mapping[str, np.ndarray]]) -> str:
        """Generate and write the data set unless a valid copy exists; returns the checksum. A
        damaged copy (partial write, checksum mismatch) is reported in one line, then redone."""
        problem = self.problem()
        if problem is not None:
            report_repair(self.folder, problem)
            self.write(generate())
        return self.manifest()["checksum"]

    @property
    def fingerprint(self) -> str:
        """``<settings key>-<first 16 hex of the content checksum>``, logged with every run."""
        return f"{self.key}-{self.manifest()['checksum'][:16]}"
