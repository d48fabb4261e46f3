"""On-disk cache of a generated data set that is a folder of files (e.g. HighD-style CSVs).

Like :class:`~datamodules.formats.dataset_cache.DatasetCache`, one folder per generator setting
(``<root>/<name>-<key>/``, the key a hash of the settings) with a ``manifest.json`` holding the
settings and a SHA-256 per file. The generator writes into a hidden temporary folder next to it,
the manifest is written there last, and the folder is renamed into place: a crash leaves either
the old valid folder or none. A file that disagrees with the manifest is detected and the data
set regenerated.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from datamodules.formats.dataset_cache import (
    FORMAT_VERSION,
    MANIFEST,
    CorruptCacheError,
    read_manifest,
    report_repair,
    settings_key,
)


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class FileSetCache:
    def __init__(self, root: str | Path, name: str, settings: Mapping[str, Any]) -> None:
        self.settings = dict(settings)
        self.key = settings_key(self.settings)
        self.root = Path(root)
        self.folder = self.root / f"{name}-{self.key}"

    def manifest(self) -> dict[str, Any]:
        return read_manifest(self.folder / MANIFEST)

    def verify(self) -> dict[str, Any]:
        """The manifest, after checking every listed file; raises :class:`CorruptCacheError`."""
        manifest = self.manifest()
        for name, expected in manifest.get("files", {}).items():
            path = self.folder / name
            if not path.is_file():
                raise CorruptCacheError(f"{path}: listed in the manifest but missing")
            if file_sha256(path) != expected:
                raise CorruptCacheError(f"{path}: checksum does not match {self.folder / MANIFEST}")
        return manifest

    def problem(self) -> str | None:
        """What is wrong with the cached copy (None: valid)."""
        try:
            self.verify()
        except CorruptCacheError as err:
            return str(err)
        return None

    def is_valid(self) -> bool:
        return self.problem() is None

    def ensure(self, generate: Callable[[Path], None]) -> dict[str, Any]:
        """Unless a valid copy exists, run ``generate(folder)`` (it writes its files there) and
        publish the folder atomically. Returns the manifest. A damaged copy is reported in one
        line, then redone."""
        problem = self.problem()
        if problem is None:
            return self.manifest()
        report_repair(self.folder, problem)
        self.root.mkdir(parents=True, exist_ok=True)
        partial = Path(
            tempfile.mkdtemp(dir=self.root, prefix=f".{self.folder.name}.", suffix=".partial")
        )
        try:
            generate(partial)
            files = {p.name: file_sha256(p) for p in sorted(partial.iterdir()) if p.is_file()}
            manifest = {"format": FORMAT_VERSION, "settings": self.settings, "files": files}
            (partial / MANIFEST).write_text(json.dumps(manifest, indent=2, default=str))
            partial.chmod(0o755)
            if self.folder.exists():
                shutil.rmtree(self.folder)
            partial.rename(self.folder)
        except BaseException:
            shutil.rmtree(partial, ignore_errors=True)
            raise
        return manifest

    @property
    def fingerprint(self) -> str:
        """``<settings key>-<hash of the file checksums>``, logged with every run."""
        files = self.manifest()["files"]
        combined = hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()
        return f"{self.key}-{combined[:16]}"
