"""Simulators and demonstrators. They depend on numpy (and MuJoCo), never on torch.

Importing this package prepares headless rendering (see :mod:`datamodules.sims.rendering`).
"""

from datamodules.sims.rendering import prepare_headless_gl

prepare_headless_gl()
