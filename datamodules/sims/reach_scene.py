"""The multi-object reaching scene (I-SNN paper, section 5.2), simulated in MuJoCo.

A work bench with three objects of clearly different appearance -- a soap box (a flat
yellow-white box), a blue electronics box and a measuring cup (a red cylinder) -- and an
end-effector moved by a bounded 3-D Cartesian displacement u_t = (dx, dy, dz) per step. A fixed
camera looks at the bench at an angle and renders 64 x 64 RGB (headless EGL, shadows off).
The observation is the image plus the 3-D end-effector position.

Coordinates are metres in the bench frame: x to the right, y away from the camera, z up; the
bench top is z = 0. The end-effector is a mocap body, so a step is exact kinematics (no
dynamics to integrate): the scene needs only ``mj_forward`` before each render.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

OBJECT_NAMES = ("soap_box", "electronics_box", "measuring_cup")

# half extents (box) or (radius, half height) (cylinder), and RGBA
OBJECT_GEOMS = {
    "soap_box": ("box", (0.045, 0.03, 0.02), (0.95, 0.9, 0.55, 1.0)),
    "electronics_box": ("box", (0.035, 0.035, 0.03), (0.1, 0.25, 0.9, 1.0)),
    "measuring_cup": ("cylinder", (0.03, 0.04), (0.9, 0.15, 0.1, 1.0)),
}


@dataclass(frozen=True)
class ReachSceneSettings:
    image_size: int = 64
    workspace: tuple[float, float] = (0.22, 0.16)  # half extents in x, y of where objects may stand
    min_object_distance: float = 0.12  # between object centres
    hover_height: float = 0.06  # the reach target is this far above an object's top
    start_height: tuple[float, float] = (0.15, 0.25)  # initial end-effector height range
    max_step: float = 0.02  # |u_t| bound per axis, metres per step
    camera_distance: float = 0.75
    camera_elevation: float = -65.0  # degrees
    camera_azimuth: float = 90.0

    def object_top(self, name: str) -> float:
        kind, size, _ = OBJECT_GEOMS[name]
        return 2 * size[-1] if kind == "box" else 2 * size[1]


@dataclass(frozen=True)
class TaskConfig:
    """Object placements (x, y) and the initial end-effector position, fixed for an episode."""

    object_xy: np.ndarray  # [3, 2]
    start: np.ndarray  # [3]
    names: tuple[str, ...] = field(default=OBJECT_NAMES)

    def targets(self, settings: ReachSceneSettings) -> np.ndarray:
        """Reach targets [3, 3]: a point ``hover_height`` above each object's top."""
        z = np.array([settings.object_top(n) + settings.hover_height for n in self.names])
        return np.column_stack([self.object_xy, z])


def sample_task(rng: np.random.Generator, settings: ReachSceneSettings) -> TaskConfig:
    """Non-overlapping placements inside the workspace (and so inside the camera's view)."""
    wx, wy = settings.workspace
    for _ in range(10_000):
        xy = rng.uniform((-wx, -wy), (wx, wy), size=(3, 2))
        d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(3)
        if d.min() >= settings.min_object_distance:
            break
    else:
        raise ValueError(
            "could not place the objects; lower min_object_distance or enlarge the workspace"
        )
    start = np.array([*rng.uniform((-wx, -wy), (wx, wy)), rng.uniform(*settings.start_height)])
    return TaskConfig(object_xy=xy, start=start)


def scene_xml(settings: ReachSceneSettings) -> str:
    """MJCF of the bench, the three objects (placed per task through their mocap bodies) and the end-effector."""
    objects = []
    for name in OBJECT_NAMES:
        kind, size, rgba = OBJECT_GEOMS[name]
        size_s = " ".join(f"{s:g}" for s in size)
        rgba_s = " ".join(f"{c:g}" for c in rgba)
        objects.append(
            f'<body name="{name}" mocap="true" pos="0 0 {size[-1]:g}">'
            f'<geom type="{kind}" size="{size_s}" rgba="{rgba_s}" contype="0" conaffinity="0"/></body>'
        )
    return f"""
<mujoco model="reach">
  <visual>
    <quality shadowsize="0"/>
    <global offwidth="{settings.image_size}" offheight="{settings.image_size}"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <worldbody>
    <light pos="0 -0.3 1.2" dir="0 0.2 -1" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <geom name="bench" type="box" pos="0 0 -0.02" size="0.7 0.6 0.02" rgba="0.33 0.33 0.35 1"
          contype="0" conaffinity="0"/>
    {"".join(objects)}
    <body name="end_effector" mocap="true" pos="0 0 0.2">
      <geom type="sphere" size="0.018" rgba="0.2 0.2 0.2 1" contype="0" conaffinity="0"/>
      <geom type="capsule" fromto="0 0 0.018 0 0 0.12" size="0.008" rgba="0.6 0.6 0.6 1"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
"""


class ReachScene:
    """One MuJoCo model and renderer, reused across task configurations and episodes."""

    def __init__(self, settings: ReachSceneSettings | None = None) -> None:
        import mujoco

        from datamodules.sims.rendering import offscreen_renderer

        self.settings = settings or ReachSceneSettings()
        self.model = mujoco.MjModel.from_xml_string(scene_xml(self.settings))
        self.data = mujoco.MjData(self.model)
        size = self.settings.image_size
        self.renderer = offscreen_renderer(self.model, size, size)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.lookat[:] = (0.0, 0.03, 0.08)
        self.camera.distance = self.settings.camera_distance
        self.camera.elevation = self.settings.camera_elevation
        self.camera.azimuth = self.settings.camera_azimuth
        self._mocap = {
            name: self.model.body_mocapid[
                mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
            ]
            for name in (*OBJECT_NAMES, "end_effector")
        }
        self.task: TaskConfig | None = None

    def reset(self, task: TaskConfig) -> np.ndarray:
        """Place the objects and the end-effector; returns the end-effector position."""
        self.task = task
        for name, (x, y) in zip(task.names, task.object_xy):
            z = OBJECT_GEOMS[name][1][-1]
            self.data.mocap_pos[self._mocap[name]] = (x, y, z)
        self.data.mocap_pos[self._mocap["end_effector"]] = task.start
        return self.end_effector.copy()

    @property
    def end_effector(self) -> np.ndarray:
        return self.data.mocap_pos[self._mocap["end_effector"]]

    def set_end_effector(self, position: np.ndarray) -> None:
        """Move the end-effector to ``position`` (used to render many trials with one model)."""
        self.data.mocap_pos[self._mocap["end_effector"]] = position

    def step(self, u: np.ndarray) -> np.ndarray:
        """Apply a displacement, clipped to ``max_step`` per axis and kept above the bench."""
        bound = self.settings.max_step
        pos = self.end_effector + np.clip(np.asarray(u, dtype=np.float64), -bound, bound)
        pos[2] = max(pos[2], 0.02)
        self.data.mocap_pos[self._mocap["end_effector"]] = pos
        return pos.copy()

    def render(self) -> np.ndarray:
        """64 x 64 x 3 uint8 image of the current state."""
        import mujoco

        mujoco.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera=self.camera)
        return self.renderer.render()

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (column, row) of world points [K, 3] in the camera image."""
        import mujoco

        mujoco.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera=self.camera)
        cam = self.renderer.scene.camera[0]
        forward, up = np.asarray(cam.forward), np.asarray(cam.up)
        right = np.cross(forward, up)
        eye = np.asarray(cam.pos)
        rel = np.asarray(points, dtype=np.float64) - eye
        depth = rel @ forward
        x, y = rel @ right / depth, rel @ up / depth
        y = y - (cam.frustum_top + cam.frustum_bottom) / 2 / cam.frustum_near
        half_h = (cam.frustum_top - cam.frustum_bottom) / 2 / cam.frustum_near
        half_w = half_h  # square images: MuJoCo sets left/right from the viewport's aspect ratio
        x = x - cam.frustum_center / cam.frustum_near
        size = self.settings.image_size
        col = (x / half_w + 1) / 2 * size
        row = (1 - y / half_h) / 2 * size
        return np.column_stack([col, row])

    def close(self) -> None:
        self.renderer.close()
