"""Headless MuJoCo rendering that cannot crash the process that later trains.

Measured on the project's machines: a process that creates a MuJoCo EGL context and only later
imports triton (torch does so lazily, e.g. when it builds an optimizer) dies with a segfault.
Importing ``torch._dynamo`` before the first EGL context avoids it. :func:`prepare_headless_gl`
does that (only when torch is installed: simulators need no torch) and selects EGL unless
``MUJOCO_GL`` is already set. It runs when ``datamodules.sims`` is imported, and
:func:`offscreen_renderer` is the project's only way to build a renderer (a test checks that no
other code constructs ``mujoco.Renderer`` or ``mujoco.GLContext``).
"""

from __future__ import annotations

import importlib.util
import os

_prepared = False


def prepare_headless_gl() -> None:
    global _prepared
    if _prepared:
        return
    os.environ.setdefault("MUJOCO_GL", "egl")
    if importlib.util.find_spec("torch") is not None:
        import torch._dynamo  # noqa: F401  -- must come before the first EGL context
    _prepared = True


def offscreen_renderer(model, height: int, width: int):
    """A ``mujoco.Renderer`` for ``model``, created after :func:`prepare_headless_gl`.

    Scenes should turn shadows off (``<quality shadowsize="0"/>``): shadows cost about 20x the
    render time of a small frame (docs/results/ocssm_video.md, "Scene design").
    """
    prepare_headless_gl()
    import mujoco

    return mujoco.Renderer(model, height, width)
