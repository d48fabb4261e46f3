"""A random scripted pushing policy, in the spirit of the random pushing that collected BAIR's data.

Each segment either *pushes* (probability ``push_probability``): pick a random object, go to a
point just behind it (as seen from the pusher, the push direction turned by up to
``max_push_turn``) at fingertip height ``push_height``, then drive through it by
``push_through`` metres; or *wanders*: go to a random point of the workspace at a random height.
A segment ends when its last waypoint is reached or after ``max_segment_frames``.

Commands are smooth: a velocity towards the current waypoint (speed drawn per segment, plus small
noise) blended with the previous command by ``momentum``. The grip target flips between closed
(-1) and open (+1) with probability ``grip_flip_probability`` per frame and is smoothed the same
way. Outputs are in action units (a unit of (dx, dy, dz) moves ``metres_per_action`` metres), clipped
to [-1, 1]. numpy only; all randomness comes from the Generator passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PushPolicySettings:
    push_probability: float = 0.75
    speed: tuple[float, float] = (0.5, 0.9)  # action units per frame, drawn per segment
    momentum: float = 0.5  # weight of the previous command
    velocity_noise: float = 0.1  # std of the per-frame jitter added to the desired velocity
    push_height: tuple[float, float] = (0.005, 0.015)  # fingertip height while pushing, metres
    approach_offset: float = 0.04  # approach point: this far behind the object's footprint, metres
    # distance driven past the object's centre, metres
    push_through: tuple[float, float] = (
        0.03,
        0.1,
    )
    max_push_turn: float = 1.0  # radians between the pusher->object line and the push direction
    waypoint_tolerance: float = 0.015  # metres
    max_segment_frames: int = 25
    grip_flip_probability: float = 0.08


class PushPolicy:
    """Stateful policy for one episode at a time: :meth:`reset`, then :meth:`act` every frame."""

    def __init__(
        self,
        settings: PushPolicySettings,
        metres_per_action: float,
        workspace: tuple[float, float],
        tip_height: tuple[float, float],
        rng: np.random.Generator,
    ) -> None:
        self.settings, self.metres_per_action, self.rng = settings, metres_per_action, rng
        self.workspace, self.tip_height = np.asarray(workspace, dtype=np.float64), tip_height
        self.reset()

    def reset(self) -> None:
        self.previous = np.zeros(4)
        self.grip_target = float(self.rng.choice([-1.0, 1.0]))
        self.waypoints: list[np.ndarray] = []
        self.segment_frames = 0
        self.speed = 0.0

    def _plan(self, tip: np.ndarray, objects: np.ndarray, radii: np.ndarray) -> None:
        s, rng = self.settings, self.rng
        self.speed = rng.uniform(*s.speed)
        self.segment_frames = 0
        if len(objects) and rng.random() < s.push_probability:
            k = rng.integers(len(objects))
            centre = objects[k, :2]
            towards = centre - tip[:2]
            angle = np.arctan2(towards[1], towards[0]) + rng.uniform(
                -s.max_push_turn, s.max_push_turn
            )
            direction = np.array([np.cos(angle), np.sin(angle)])
            z = rng.uniform(*s.push_height)
            approach = centre - direction * (radii[k] + s.approach_offset)
            through = centre + direction * rng.uniform(*s.push_through)
            self.waypoints = [np.array([*approach, z]), np.array([*through, z])]
        else:
            xy = rng.uniform(-self.workspace, self.workspace)
            self.waypoints = [np.array([*xy, rng.uniform(*self.tip_height)])]
        self.waypoints = [self._inside(w) for w in self.waypoints]

    def _inside(self, point: np.ndarray) -> np.ndarray:
        lo, hi = self.tip_height
        return np.clip(point, (*-self.workspace, lo), (*self.workspace, hi))

    def act(self, tip: np.ndarray, objects: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Commanded action (dx, dy, dz, grip) for fingertip position ``tip`` [3] and the object
        centres ``objects`` [K, 3] with footprint radii ``radii`` [K]."""
        s, rng = self.settings, self.rng
        while self.waypoints and np.linalg.norm(self.waypoints[0] - tip) < s.waypoint_tolerance:
            self.waypoints.pop(0)
        if not self.waypoints or self.segment_frames >= s.max_segment_frames:
            self._plan(tip, objects, radii)
        self.segment_frames += 1
        offset = (self.waypoints[0] - tip) / self.metres_per_action  # action units to the waypoint
        distance = np.linalg.norm(offset)
        desired = offset * min(1.0, self.speed / max(distance, 1e-9))
        desired = desired + rng.normal(0.0, s.velocity_noise, size=3)
        if rng.random() < s.grip_flip_probability:
            self.grip_target = -self.grip_target
        command = np.empty(4)
        command[:3] = s.momentum * self.previous[:3] + (1 - s.momentum) * desired
        command[3] = s.momentum * self.previous[3] + (1 - s.momentum) * self.grip_target
        command = np.clip(command, -1.0, 1.0)
        self.previous = command
        return command
