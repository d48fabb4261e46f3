"""Reading a checkpoint a user hands in, without running code from it.

A Lightning ``.ckpt`` is a pickle; ``torch.load(..., weights_only=False)`` would execute any
callable the file names (``os.system`` among them) before anything else is checked. Every
checkpoint the project opens -- ``--ckpt_path``, ``init_trunk_from``, a sweep child's
``last.ckpt`` -- goes through :func:`read_checkpoint` (any other saved file through
:func:`read_weights_only`), which uses PyTorch's restricted unpickler
(``weights_only=True``: tensors, containers and plain values only) and turns its refusal into an
error naming the file, the option and the object that was refused.

:func:`checkpoint_classes` reads the model and data classes that LightningCLI stores in a
checkpoint's hyperparameters (``_class_path``), so a checkpoint of another method family can be
refused before any run is touched; :func:`saved_init_args` reads the arguments they were built
with, to build them again outside a fit (the probes in ``scripts/``).
"""

from __future__ import annotations

import pickle
import re
from pathlib import Path
from typing import Any


class UnsafeCheckpointError(ValueError):
    """The checkpoint holds Python objects that a weights-only load refuses to build."""


def read_weights_only(path: str | Path, field: str) -> Any:
    """The object saved at ``path``, loaded with ``torch.load(weights_only=True)``: tensors,
    containers and plain values only, nothing of the file run.

    Args:
        path: a file written by ``torch.save``.
        field: the option the user gave it with, for the error messages.

    Raises:
        FileNotFoundError: ``path`` is not a file.
        UnsafeCheckpointError: the pickle names a global outside PyTorch's safe list (nothing
            of it has run).
        ValueError: the file is not a readable torch file.
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{field}={path}: no such checkpoint file")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        text = str(err)
        found = re.search(r"GLOBAL\s+([\w.]+)", text) or re.search(
            r"[Uu]nsupported global:?\s*([\w.]+)", text
        )
        if found:
            raise UnsafeCheckpointError(
                f"{field}={path}: refused to load: the file asks to build {found.group(1)}, which a weights-only "
                "load does not allow (a checkpoint holds tensors and plain values; a pickle naming other callables "
                "can run code). Nothing from the file was executed. If the file is a checkpoint written by "
                "this project, it is damaged or was edited; do not load it with weights_only=False unless you "
                "trust whoever made it."
            ) from err
        detail = next(
            (line for line in text.splitlines()[3:] if line.strip()), text.splitlines()[0]
        )
        raise ValueError(
            f"{field}={path} is not a readable checkpoint (UnpicklingError: {detail.strip()})"
        ) from err
    except Exception as err:  # truncated file, not a torch file, ...
        raise ValueError(
            f"{field}={path} is not a readable checkpoint ({type(err).__name__}: {err})"
        ) from err


def read_checkpoint(path: str | Path, field: str = "ckpt_path") -> dict[str, Any]:
    """The Lightning checkpoint at ``path`` as a dict, read by :func:`read_weights_only`.

    Args:
        path: the ``.ckpt`` file.
        field: the option the user gave it with, for the error messages (``ckpt_path``,
            ``model.init_args.init_trunk_from``).

    Raises:
        FileNotFoundError, UnsafeCheckpointError: as :func:`read_weights_only`.
        ValueError: the file is not a readable torch file, or not a Lightning checkpoint.
    """
    checkpoint = read_weights_only(path, field)
    if not isinstance(checkpoint, dict) or "state_dict" not in checkpoint:
        raise ValueError(f"{field}={path} is not a Lightning checkpoint (no 'state_dict' in it)")
    return checkpoint


def checkpoint_classes(checkpoint: dict[str, Any]) -> tuple[str | None, str | None]:
    """``(model class path, data class path)`` recorded in a checkpoint, None where absent."""

    def class_path(key: str) -> str | None:
        hparams = checkpoint.get(key)
        value = hparams.get("_class_path") if isinstance(hparams, dict) else None
        return value if isinstance(value, str) else None

    return class_path("hyper_parameters"), class_path("datamodule_hyper_parameters")


def saved_init_args(checkpoint: dict[str, Any], key: str, path: str | Path) -> dict[str, Any]:
    """The init arguments stored under ``key`` (``hyper_parameters``, ``datamodule_hyper_parameters``),
    without LightningCLI's own entries (``_class_path``, ``_instantiator``).

    Raises:
        ValueError: ``key`` is not a dict in the checkpoint at ``path``.
    """
    saved = checkpoint.get(key)
    if not isinstance(saved, dict):
        raise ValueError(f"{path}: no {key!r} in the checkpoint; expected a Lightning fit's file")
    return {k: v for k, v in saved.items() if not k.startswith("_")}
