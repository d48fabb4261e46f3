"""MuJoCo EGL rendering followed by torch's lazy triton import must not crash the process."""

import re
import subprocess
import sys

from conftest import REPO

SCENE = (
    '<mujoco><visual><quality shadowsize="0"/></visual><worldbody><light pos="0 0 3"/>'
    '<geom type="box" size=".1 .1 .1" rgba="1 0 0 1"/></worldbody></mujoco>'
)

SCRIPT = f"""
import mujoco
from datamodules.sims.rendering import offscreen_renderer
model = mujoco.MjModel.from_xml_string('{SCENE}')
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
renderer = offscreen_renderer(model, 64, 64)
renderer.update_scene(data)
image = renderer.render()
assert image.shape == (64, 64, 3) and image[..., 0].max() > 100, image.max()
import torch
optimizer = torch.optim.Adam([torch.nn.Parameter(torch.zeros(3))])  # imports triton lazily
optimizer.step()
print("ok")
"""


def test_render_then_build_an_optimizer_in_one_process():
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT], cwd=REPO, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0 and proc.stdout.strip().endswith("ok"), (
        proc.returncode,
        proc.stderr[-2000:],
    )


def test_no_code_builds_a_gl_context_except_through_the_guarded_helper():
    pattern = re.compile(r"mujoco\.(Renderer|GLContext)\s*\(")
    offenders = [
        str(path.relative_to(REPO))
        for folder in ("intentlab", "lightning_modules", "datamodules", "benchmarks")
        for path in (REPO / folder).rglob("*.py")
        if pattern.search(path.read_text()) and path.name != "rendering.py"
    ]
    assert offenders == []
