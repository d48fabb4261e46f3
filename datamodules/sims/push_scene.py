"""A BAIR-style robot-pushing scene in MuJoCo: a pusher moves over a table and shoves objects.

Modelled on the BAIR robot-pushing / towel_pick recordings (Ebert et al., 2017; Finn & Levine,
2017) that object-centric video world models train on: a fixed camera looks down at a table at an
angle, a gripper-like pusher driven by 4-D actions (dx, dy, dz, grip) moves over it, and free
objects of varied shapes (box, cylinder, capsule, ellipsoid), sizes and colours are pushed by
contact. A low rim keeps them on the table. Rendering is image_size x image_size RGB, headless,
shadows off.

Coordinates are metres: x to the right, y away from the camera, z up; the table top is z = 0.
The pusher (a vertical rod, a palm and two fingers) is a gravity-compensated free body welded
(soft equality constraint) to a mocap target. Each frame the target's fingertip point moves by
``action[:3] * metres_per_action``, clipped to the workspace and above the table, interpolated over the
frame's physics substeps. The soft weld and the light pusher (0.2 kg) keep contact forces
bounded: a kinematic pusher, or a stiff weld to a heavy one, that presses an object into the table
launches it (measured: objects thrown off the table). ``grip`` in [-1, 1] really moves the fingers:
two position-controlled slide joints close (-1) or open (+1) them, and they touch objects.

Stochasticity as in the paper: the policy's (commanded) action is what the data set stores; the
scene executes ``commanded + N(0, action_noise^2)`` per component (:func:`executed_action`).

The object set varies per episode without recompiling the model (a new renderer per episode
would cost about a third of the episode's time; docs/results/ocssm_video.md, "Scene design"):
the MJCF holds a pool of object slots of different shapes and proportions; an episode activates
a few, scales each uniformly (geometry, bounding volumes, mass and inertia) and recolours it,
and parks the rest far away without collisions.

No cloth: a towel as a MuJoCo flex (``benchmarks/video_throughput.py --cloth``) costs several
times the frame time of the rigid scene, far over a 2x budget, so it is left out (measured in
docs/results/ocssm_video.md, "Scene design").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# name -> (MuJoCo geom type, size, euler of the geom in its body, half extents in the body frame)
OBJECT_SLOTS = {
    "cube": ("box", (0.022, 0.022, 0.022), None, (0.022, 0.022, 0.022)),
    "brick": ("box", (0.04, 0.02, 0.015), None, (0.04, 0.02, 0.015)),
    "puck": ("cylinder", (0.03, 0.012), None, (0.03, 0.03, 0.012)),
    "can": ("cylinder", (0.018, 0.032), None, (0.018, 0.018, 0.032)),
    "capsule": ("capsule", (0.014, 0.028), (0, 90, 0), (0.042, 0.014, 0.014)),  # lying along x
    "ellipsoid": ("ellipsoid", (0.035, 0.022, 0.016), None, (0.035, 0.022, 0.016)),
    "tall_block": ("box", (0.016, 0.016, 0.034), None, (0.016, 0.016, 0.034)),
}
SLOT_NAMES = tuple(OBJECT_SLOTS)
PUSHER_LABEL = len(SLOT_NAMES) + 1  # the pusher's label in the segmentation ground truth

# RGB palettes: neither contains the pusher's greys and blacks or the table's colours
FULL_PALETTE = np.array(
    [
        (0.85, 0.15, 0.12),
        (0.1, 0.35, 0.85),
        (0.15, 0.65, 0.2),
        (0.95, 0.8, 0.1),
        (0.6, 0.2, 0.75),
        (0.1, 0.75, 0.8),
        (0.95, 0.45, 0.1),
        (0.95, 0.5, 0.7),
        (0.45, 0.8, 0.35),
        (0.2, 0.2, 0.55),
    ]
)
SIMPLE_PALETTE = np.array(
    [
        (0.9, 0.1, 0.1),
        (0.1, 0.3, 0.95),
        (0.1, 0.8, 0.15),
        (0.95, 0.85, 0.05),
        (0.85, 0.1, 0.85),
        (0.05, 0.85, 0.9),
    ]
)

TABLE_HALF = 0.34  # table top half extent (x and y); the rim stands on its edge
RIM_HEIGHT = 0.025
# (headlight, overhead light) attributes of each ``PushSceneSettings.lighting``
LIGHT_ATTRIBUTES = {
    "directional": (
        'ambient="0.45 0.45 0.45" diffuse="0.45 0.45 0.45"',
        'diffuse="0.45 0.45 0.45"',
    ),
    "flat": ('ambient="1 1 1" diffuse="0 0 0"', 'diffuse="0 0 0" specular="0 0 0"'),
}
LIGHTINGS = tuple(LIGHT_ATTRIBUTES)
PARK_Y = -6.0  # unused slots wait here, behind the camera


@dataclass(frozen=True)
class PushSceneSettings:
    """Scene, physics and action settings.

    ``simple``: two large plain-coloured objects on a uniform table and background and a thicker
    pusher, for small images (32 x 32, 16 x 16). ``num_objects`` (inclusive range) and
    ``object_scale`` (uniform size factor range) default to the variant's values when None.
    ``antialias``: MuJoCo's default 4-sample multisampling, which blends the colours of the geoms
    a pixel straddles; False renders without it (``offsamples="0"``), so that every pixel shows
    the colour of the one geom its segmentation label names (at 16 x 16 about a quarter of an
    object's pixels are such blends).
    ``pusher_rgb``: one RGB colour (0-1) for every part of the pusher (rod, palm, fingers); None
    keeps the variant's (simple: near-black 0.05, on the grey 0.62 table; full: a grey rod and a
    near-black hand). A coloured pusher differs from the table in hue, not only in brightness,
    but is shaded face by face where the near-black one is not: on the 16 x 16 simple scene every
    colour measured (purple, orange, lime, white) lowers the nearest-colour fg-ARI of
    ``scripts/colour_ceiling.py`` (0.61-0.75 against 0.78; docs/results/ocssm_video.md).
    ``lighting``: ``"directional"`` (a headlight and one overhead light, so that faces are shaded
    by their angle to them) or ``"flat"`` (ambient light only: every geom is drawn in its own
    colour, whatever its faces' angles, as in flat-shaded multi-object scenes such as
    multi-dSprites). Flat lighting leaves segments that differ from one another only in colour.
    """

    image_size: int = 64
    simple: bool = False
    num_objects: tuple[int, int] | None = None  # full: (3, 5); simple: (2, 2)
    object_scale: tuple[float, float] | None = None  # full: (0.8, 1.25); simple: (1.5, 1.9)
    timestep: float = 0.002  # physics step, seconds
    substeps: int = 25  # physics steps per frame (frame skip): 20 frames per second
    metres_per_action: float = 0.03  # metres of pusher motion per frame for a unit (dx, dy, dz)
    action_noise: float = 0.05  # std of the executed action's noise, in action units
    workspace: tuple[float, float] = (0.2, 0.2)  # half extents (x, y) of where the pusher may go
    object_area: tuple[float, float] = (0.15, 0.15)  # half extents of where objects start
    tip_height: tuple[float, float] = (0.004, 0.15)  # fingertip height range above the table
    start_height: tuple[float, float] = (0.08, 0.12)  # initial fingertip height (above any object)
    settle_time: float = 0.1  # seconds of physics before the first frame (objects come to rest)
    camera_lookat: tuple[float, float, float] | None = None  # full: (0, 0.05, 0); simple: (0, 0, 0)
    camera_distance: float | None = None  # full: 0.6; simple: 0.5 (closer, steeper: larger objects)
    camera_elevation: float | None = (
        None  # degrees; full: -55 (BAIR-like oblique view); simple: -75
    )
    camera_azimuth: float = 90.0
    antialias: bool = True
    pusher_rgb: tuple[float, float, float] | None = None
    lighting: str = "directional"

    def __post_init__(self) -> None:
        if self.lighting not in LIGHTINGS:
            raise ValueError(
                f"lighting must be one of {', '.join(map(repr, LIGHTINGS))}, got {self.lighting!r}"
            )

    @property
    def camera(self) -> tuple[tuple[float, float, float], float, float]:
        """(lookat, distance, elevation) with the variant's defaults where unset."""
        lookat, distance, elevation = (
            ((0.0, 0.0, 0.0), 0.5, -75.0) if self.simple else ((0.0, 0.05, 0.0), 0.6, -55.0)
        )
        return (
            tuple(self.camera_lookat) if self.camera_lookat is not None else lookat,
            self.camera_distance if self.camera_distance is not None else distance,
            self.camera_elevation if self.camera_elevation is not None else elevation,
        )

    @property
    def object_count_range(self) -> tuple[int, int]:
        if self.num_objects is not None:
            return tuple(self.num_objects)
        return (2, 2) if self.simple else (3, 5)

    @property
    def object_scale_range(self) -> tuple[float, float]:
        if self.object_scale is not None:
            return tuple(self.object_scale)
        return (1.5, 1.9) if self.simple else (0.8, 1.25)


@dataclass(frozen=True)
class PusherGeometry:
    """Half sizes of the pusher's parts (metres)."""

    rod_radius: float
    palm: tuple[float, float, float]
    finger: tuple[float, float, float]
    finger_closed: float  # finger centre's |x| when closed
    finger_travel: float  # how much further out each finger goes when open

    @property
    def tip_offset(self) -> float:
        """Palm centre minus fingertip height."""
        return self.palm[2] + 2 * self.finger[2]


def pusher_geometry(simple: bool) -> PusherGeometry:
    if simple:
        return PusherGeometry(0.016, (0.042, 0.02, 0.01), (0.01, 0.02, 0.022), 0.016, 0.02)
    return PusherGeometry(0.009, (0.03, 0.012, 0.006), (0.005, 0.011, 0.018), 0.01, 0.016)


def executed_action(
    commanded: np.ndarray, noise_std: float, rng: np.random.Generator
) -> np.ndarray:
    """The action the scene executes: ``commanded + N(0, noise_std^2)`` per component."""
    commanded = np.asarray(commanded, dtype=np.float64)
    if noise_std <= 0:
        return commanded.copy()
    return commanded + rng.normal(0.0, noise_std, size=commanded.shape)


def _fmt(values) -> str:
    return " ".join(f"{v:g}" for v in values)


def scene_xml(settings: PushSceneSettings) -> str:
    """MJCF of the table (with rim), the pusher and the pool of object slots (all parked)."""
    simple = settings.simple
    g = pusher_geometry(simple)
    if simple:
        table_rgb, rim_rgb, floor_rgb = (0.62, 0.62, 0.62), (0.62, 0.62, 0.62), (0.3, 0.3, 0.3)
        rod_rgb, hand_rgb = (0.05, 0.05, 0.05), (0.05, 0.05, 0.05)
        table_material = f'rgba="{_fmt(table_rgb)} 1"'
        floor_material = f'rgba="{_fmt(floor_rgb)} 1"'
        assets = ""
    else:
        rim_rgb, rod_rgb, hand_rgb = (0.45, 0.33, 0.22), (0.7, 0.72, 0.75), (0.12, 0.12, 0.14)
        assets = """
  <asset>
    <texture name="table" type="2d" builtin="checker" rgb1="0.78 0.66 0.5" rgb2="0.72 0.6 0.45" width="64" height="64"/>
    <material name="table" texture="table" texrepeat="6 6" specular="0" shininess="0"/>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.32 0.36 0.42" rgb2="0.28 0.31 0.36"
             width="64" height="64"/>
    <material name="floor" texture="floor" texrepeat="8 8" specular="0"/>
  </asset>"""
        table_material = 'material="table"'
        floor_material = 'material="floor"'
    if settings.pusher_rgb is not None:
        rod_rgb = hand_rgb = tuple(settings.pusher_rgb)
    h = TABLE_HALF
    rim = []
    for i, (pos, size) in enumerate(
        [
            ((0, h, RIM_HEIGHT / 2), (h, 0.008, RIM_HEIGHT / 2)),
            ((0, -h, RIM_HEIGHT / 2), (h, 0.008, RIM_HEIGHT / 2)),
            ((h, 0, RIM_HEIGHT / 2), (0.008, h, RIM_HEIGHT / 2)),
            ((-h, 0, RIM_HEIGHT / 2), (0.008, h, RIM_HEIGHT / 2)),
        ]
    ):
        rim.append(
            f'<geom name="rim{i}" type="box" pos="{_fmt(pos)}" size="{_fmt(size)}" rgba="{_fmt(rim_rgb)} 1"'
            ' contype="1" conaffinity="1"/>'
        )
    objects = []
    for i, name in enumerate(SLOT_NAMES):
        kind, size, euler, _ = OBJECT_SLOTS[name]
        euler_s = f' euler="{_fmt(euler)}"' if euler else ""
        objects.append(
            f'<body name="{name}" pos="{i * 0.3:g} {PARK_Y:g} 0.5"><freejoint name="{name}"/>'
            f'<geom name="{name}" type="{kind}" size="{_fmt(size)}"{euler_s} rgba="0.5 0.5 0.5 1" density="600"'
            ' friction="0.7 0.005 0.0001" contype="1" conaffinity="3"/></body>'
        )
    fx, fy, fz = g.finger
    finger_z = -g.palm[2] - fz
    fingers = []
    for side, sign in (("left", -1), ("right", 1)):
        fingers.append(
            f'<body name="finger_{side}" pos="{sign * g.finger_closed:g} 0 {finger_z:g}" gravcomp="1">'
            f'<joint name="finger_{side}" type="slide" axis="{sign} 0 0" range="0 {g.finger_travel:g}"'
            ' damping="0.5" armature="0.001"/>'
            f'<geom type="box" size="{_fmt(g.finger)}" rgba="{_fmt(hand_rgb)} 1" contype="2" conaffinity="0"'
            ' density="800"/></body>'
        )
    actuators = "".join(
        f'<position name="finger_{side}" joint="finger_{side}" kp="50" ctrlrange="0 {g.finger_travel:g}"/>'
        for side in ("left", "right")
    )
    size = settings.image_size
    samples = "" if settings.antialias else ' offsamples="0"'
    headlight, light = LIGHT_ATTRIBUTES[settings.lighting]
    return f"""
<mujoco model="push">
  <option timestep="{settings.timestep:g}"/>
  <visual>
    <quality shadowsize="0"{samples}/>
    <global offwidth="{size}" offheight="{size}"/>
    <headlight {headlight} specular="0 0 0"/>
  </visual>{assets}
  <worldbody>
    <light pos="0 -0.4 1.2" dir="0 0.3 -1" {light} castshadow="false"/>
    <geom name="floor" type="plane" pos="0 0 -0.6" size="4 4 0.1" {floor_material} contype="0" conaffinity="0"/>
    <geom name="table" type="box" pos="0 0 -0.02" size="{h:g} {h:g} 0.02" {table_material}
          contype="1" conaffinity="1"/>
    {"".join(rim)}
    {"".join(objects)}
    <body name="pusher_target" mocap="true" pos="0 0 0.3"/>
    <body name="pusher" pos="0 0 0.3" gravcomp="1">
      <freejoint name="pusher"/>
      <inertial pos="0 0 0" mass="0.2" diaginertia="0.002 0.002 0.002"/>
      <geom type="box" size="{_fmt(g.palm)}" rgba="{_fmt(hand_rgb)} 1" contype="2" conaffinity="0"/>
      <geom type="capsule" fromto="0 0 {g.palm[2]:g} 0 0 0.5" size="{g.rod_radius:g}" rgba="{_fmt(rod_rgb)} 1"
            contype="2" conaffinity="0"/>
      {"".join(fingers)}
    </body>
  </worldbody>
  <equality><weld body1="pusher_target" body2="pusher" solref="0.02 1"/></equality>
  <actuator>{actuators}</actuator>
</mujoco>
"""


class PushScene:
    """One MuJoCo model and renderer, reused across episodes; :meth:`reset` samples an episode."""

    def __init__(self, settings: PushSceneSettings | None = None, xml: str | None = None) -> None:
        """``xml`` replaces ``scene_xml(settings)`` (measurements of scene variants only)."""
        import mujoco

        from datamodules.sims.rendering import offscreen_renderer

        self._mujoco = mujoco
        self.settings = settings or PushSceneSettings()
        self.geometry = pusher_geometry(self.settings.simple)
        self.model = mujoco.MjModel.from_xml_string(xml or scene_xml(self.settings))
        self.data = mujoco.MjData(self.model)
        size = self.settings.image_size
        self.renderer = offscreen_renderer(self.model, size, size)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        lookat, distance, elevation = self.settings.camera
        self.camera.lookat[:] = lookat
        self.camera.distance = distance
        self.camera.elevation = elevation
        self.camera.azimuth = self.settings.camera_azimuth
        body = lambda name: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
        self._pusher_mocap = self.model.body_mocapid[body("pusher_target")]
        self._pusher_body = body("pusher")
        self._pusher_qpos = self.model.jnt_qposadr[self.model.body_jntadr[self._pusher_body]]
        self._slot_body = np.array([body(n) for n in SLOT_NAMES])
        self._slot_geom = np.array(
            [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in SLOT_NAMES]
        )
        self._slot_qpos = np.array(
            [self.model.jnt_qposadr[self.model.body_jntadr[b]] for b in self._slot_body]
        )
        self._base = {
            "size": self.model.geom_size[self._slot_geom].copy(),
            "rbound": self.model.geom_rbound[self._slot_geom].copy(),
            "aabb": self.model.geom_aabb[self._slot_geom].copy(),
            "mass": self.model.body_mass[self._slot_body].copy(),
            "inertia": self.model.body_inertia[self._slot_body].copy(),
            "half_extents": np.array([OBJECT_SLOTS[n][3] for n in SLOT_NAMES]),
        }
        m = self.model
        self._base["bvh_nodes"] = [
            slice(m.body_bvhadr[b], m.body_bvhadr[b] + m.body_bvhnum[b]) for b in self._slot_body
        ]
        self._base["bvh_aabb"] = {
            b: m.bvh_aabb[n].copy() for b, n in zip(self._slot_body, self._base["bvh_nodes"])
        }
        self.active = np.zeros(0, dtype=np.int64)  # slot indices of this episode's objects
        self.scales = np.ones(len(SLOT_NAMES))
        self.segment_labels = self._segment_labels()

    # -- episode sampling --------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator) -> None:
        """Sample and place this episode's objects (shapes, sizes, colours, poses) and the pusher,
        then let the objects settle."""
        mujoco, s = self._mujoco, self.settings
        lo, hi = s.object_count_range
        count = int(rng.integers(lo, hi + 1))
        if not 1 <= count <= len(SLOT_NAMES):
            raise ValueError(f"num_objects must lie in [1, {len(SLOT_NAMES)}], got {count}")
        active = np.sort(rng.choice(len(SLOT_NAMES), size=count, replace=False))
        scales = np.ones(len(SLOT_NAMES))
        scales[active] = rng.uniform(*s.object_scale_range, size=count)
        palette = SIMPLE_PALETTE if s.simple else FULL_PALETTE
        colours = palette[rng.choice(len(palette), size=count, replace=False)]
        if not s.simple:
            colours = np.clip(colours + rng.uniform(-0.07, 0.07, size=colours.shape), 0.0, 1.0)
        xy, yaw = self._sample_placements(rng, active, scales[active])
        start_xy = rng.uniform(-np.asarray(s.workspace), s.workspace)
        tallest = 2 * (self._base["half_extents"][active, 2] * scales[active]).max()
        # above every object
        start_z = min(max(rng.uniform(*s.start_height), tallest + 0.01), s.tip_height[1])

        self._apply_scales(scales)
        live = np.isin(np.arange(len(SLOT_NAMES)), active)
        m, geoms, bodies = self.model, self._slot_geom, self._slot_body
        # the broad phase filters by the body fields, so they change with the geoms'
        m.geom_contype[geoms] = m.body_contype[bodies] = np.where(live, 1, 0)
        m.geom_conaffinity[geoms] = m.body_conaffinity[bodies] = np.where(live, 3, 0)
        m.body_gravcomp[bodies] = np.where(live, 0.0, 1.0)  # parked slots float still
        self.model.geom_rgba[self._slot_geom[active], :3] = colours
        # masses changed; this also resets the state to qpos0
        mujoco.mj_setConst(self.model, self.data)
        mujoco.mj_resetData(self.model, self.data)
        for k, slot in enumerate(active):
            adr = self._slot_qpos[slot]
            rest = self._base["half_extents"][slot, 2] * scales[slot]
            self.data.qpos[adr : adr + 3] = (xy[k, 0], xy[k, 1], rest + 0.001)
            self.data.qpos[adr + 3 : adr + 7] = (np.cos(yaw[k] / 2), 0, 0, np.sin(yaw[k] / 2))
        self.active, self.scales = active, scales
        start_tip = np.array([start_xy[0], start_xy[1], start_z])
        self.set_target(start_tip)
        self.data.qpos[self._pusher_qpos : self._pusher_qpos + 3] = start_tip + (
            0.0,
            0.0,
            self.geometry.tip_offset,
        )
        self.data.ctrl[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        for _ in range(int(round(s.settle_time / s.timestep))):
            mujoco.mj_step(self.model, self.data)

    def _apply_scales(self, scales: np.ndarray) -> None:
        b, geoms, bodies = self._base, self._slot_geom, self._slot_body
        self.model.geom_size[geoms] = b["size"] * scales[:, None]
        self.model.geom_rbound[geoms] = b["rbound"] * scales
        self.model.geom_aabb[geoms] = b["aabb"] * scales[:, None]
        self.model.body_mass[bodies] = b["mass"] * scales**3
        self.model.body_inertia[bodies] = b["inertia"] * scales[:, None] ** 5
        for body, nodes, scale in zip(bodies, b["bvh_nodes"], scales):
            self.model.bvh_aabb[nodes] = b["bvh_aabb"][body] * scale

    def _sample_placements(self, rng: np.random.Generator, slots: np.ndarray, scales: np.ndarray):
        """Non-overlapping object positions (footprint circles 1 cm apart) and yaw angles."""
        radius = np.hypot(*self._base["half_extents"][slots, :2].T) * scales
        area = np.asarray(self.settings.object_area)
        for _ in range(10_000):
            xy = rng.uniform(-area, area, size=(len(slots), 2))
            gap = np.linalg.norm(xy[:, None] - xy[None], axis=-1) - radius[:, None] - radius[None]
            if len(slots) == 1 or (gap + 1e3 * np.eye(len(slots))).min() >= 0.01:
                break
        else:
            raise ValueError(
                "could not place the objects; use fewer or smaller objects or a larger object_area"
            )
        return xy, rng.uniform(-np.pi, np.pi, size=len(slots))

    # -- state -------------------------------------------------------------------------------------
    @property
    def target(self) -> np.ndarray:
        """Commanded fingertip centre (the mocap target), metres: the sum of the clipped executed
        displacements."""
        return self.data.mocap_pos[self._pusher_mocap] - (0.0, 0.0, self.geometry.tip_offset)

    @property
    def tip(self) -> np.ndarray:
        """Actual fingertip centre (it lags the target, and an object under it holds it up)."""
        return self.data.xpos[self._pusher_body] - (0.0, 0.0, self.geometry.tip_offset)

    def set_target(self, tip: np.ndarray) -> None:
        """Move the commanded fingertip point (the mocap target) without stepping physics."""
        self.data.mocap_pos[self._pusher_mocap] = tip + (0.0, 0.0, self.geometry.tip_offset)

    def clip_tip(self, tip: np.ndarray) -> np.ndarray:
        """Keep the fingertips inside the workspace and above the table."""
        wx, wy = self.settings.workspace
        lo, hi = self.settings.tip_height
        return np.clip(tip, (-wx, -wy, lo), (wx, wy, hi))

    def object_positions(self) -> np.ndarray:
        """Centres [K, 3] of this episode's objects (in slot order)."""
        return np.stack([self.data.qpos[a : a + 3] for a in self._slot_qpos[self.active]]).copy()

    def object_radii(self) -> np.ndarray:
        """Footprint radii [K] (metres) of this episode's objects."""
        return np.hypot(*self._base["half_extents"][self.active, :2].T) * self.scales[self.active]

    # -- dynamics and rendering --------------------------------------------------------------------
    def step(self, action: np.ndarray) -> None:
        """Execute one frame of an (already noisy) action (dx, dy, dz, grip) in action units."""
        mujoco, s = self._mujoco, self.settings
        action = np.asarray(action, dtype=np.float64)
        start = self.target.copy()
        target = self.clip_tip(start + action[:3] * s.metres_per_action)
        self.data.ctrl[:] = (
            (np.clip(action[3], -1.0, 1.0) + 1.0) / 2.0 * self.geometry.finger_travel
        )
        for k in range(1, s.substeps + 1):
            self.set_target(start + (target - start) * (k / s.substeps))
            mujoco.mj_step(self.model, self.data)

    def render(self) -> np.ndarray:
        """image_size x image_size x 3 uint8 image of the current state."""
        self._mujoco.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera=self.camera)
        return self.renderer.render()

    def _segment_labels(self) -> np.ndarray:
        """Label per geom for :meth:`render_segmentation`: object slot k -> k + 1, every geom of
        the pusher (palm, rod, fingers) -> ``PUSHER_LABEL``, the rest (table, rim, floor) -> 0."""
        m = self.model
        labels = np.zeros(m.ngeom, dtype=np.uint8)
        labels[self._slot_geom] = np.arange(1, len(SLOT_NAMES) + 1)
        for geom in range(m.ngeom):
            body = int(m.geom_bodyid[geom])
            while body > 0:
                if body == self._pusher_body:
                    labels[geom] = PUSHER_LABEL
                    break
                body = int(m.body_parentid[body])
        return labels

    def render_segmentation(self) -> np.ndarray:
        """image_size x image_size uint8 ground truth of the current state, from MuJoCo's
        segmentation rendering: 0 background (table, rim, floor), k + 1 for object slot k,
        ``PUSHER_LABEL`` for the pusher. Call after :meth:`render` (same scene)."""
        self.renderer.enable_segmentation_rendering()
        try:
            self.renderer.update_scene(self.data, camera=self.camera)
            ids = self.renderer.render()  # [H, W, 2]: object id, object type (-1: nothing)
        finally:
            self.renderer.disable_segmentation_rendering()
        geom = (ids[..., 1] == self._mujoco.mjtObj.mjOBJ_GEOM) & (ids[..., 0] >= 0)
        out = np.zeros(ids.shape[:2], dtype=np.uint8)
        out[geom] = self.segment_labels[ids[..., 0][geom]]
        return out

    def close(self) -> None:
        self.renderer.close()
