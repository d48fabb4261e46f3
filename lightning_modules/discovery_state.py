"""The discovery part of a trained object-centric SSM, read from a file a user hands in.

Discovery (section 3's iterative amortized inference of a frame from the t = 0 prior) is the part
of the model that has to segment the scene, and on this machine it costs the most training:
``scripts/discovery_probe.py`` trains it alone, on single frames. ``model.discovery_from`` starts a
world model from such a state, so the dynamics and the rollout objective (BMR or OP3-style) are
trained on slots that already take the objects.

The discovery part is the spatial broadcast decoder, the refinement network and lambda_0 (the t = 0
guess's mean and the static discovery variance sigma_O^2); the interaction network (dynamics) and
GECO's state are not part of it.
"""

from __future__ import annotations

from pathlib import Path

import torch

from lightning_modules.checkpoint_file import read_weights_only

DISCOVERY_PARTS = ("decoder.", "refinement.", "initial_mean", "discovery_raw_variance")


def discovery_weights(path: str | Path, field: str) -> tuple[dict[str, torch.Tensor], str]:
    """The discovery weights (names starting with :data:`DISCOVERY_PARTS`) saved at ``path``, and
    what the file is (``a discovery probe's state after step 24748``), for the log.

    Args:
        path: a discovery probe's state file (``scripts/discovery_probe.py --resume``: the model's
            weights under ``model``) or a Lightning checkpoint of an object-centric SSM (under
            ``state_dict``); read weights-only, so nothing of the file runs.
        field: the option the user gave it with, for the error messages.

    Raises:
        FileNotFoundError, UnsafeCheckpointError: as
            :func:`~lightning_modules.checkpoint_file.read_weights_only`.
        ValueError: the file holds neither layout, no discovery weights, or non-finite ones.
    """
    saved = read_weights_only(path, field)
    weights, origin = None, ""
    if isinstance(saved, dict):
        for key, kind in (("state_dict", "a checkpoint"), ("model", "a discovery probe's state")):
            if isinstance(saved.get(key), dict):
                weights = saved[key]
                step = saved.get("global_step", saved.get("step"))
                origin = kind + (f" after step {step}" if isinstance(step, int) else "")
                break
    if weights is None:
        raise ValueError(
            f"{field}={path}: neither a discovery probe's state (weights under 'model') nor a "
            "Lightning checkpoint (weights under 'state_dict'); give a file written by "
            "scripts/discovery_probe.py (--resume) or by an object-centric SSM's fit"
        )
    part = {
        k: v
        for k, v in weights.items()
        if isinstance(k, str) and k.startswith(DISCOVERY_PARTS) and isinstance(v, torch.Tensor)
    }
    if not part:
        raise ValueError(
            f"{field}={path}: no discovery weights in it (none named {', '.join(DISCOVERY_PARTS)}"
            "...); is it an object-centric SSM's?"
        )
    broken = [k for k, v in part.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if broken:
        raise ValueError(
            f"{field}={path}: non-finite values in {', '.join(sorted(broken)[:3])}: a diverged "
            "state; start from an earlier one"
        )
    return part, origin
