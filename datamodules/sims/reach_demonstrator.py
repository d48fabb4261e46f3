"""A scripted demonstrator for the reach scene that behaves like a person with a space-mouse
(I-SNN paper, section 5.2): it picks one object, moves towards a point above it along a smooth
but varied path, and stops within a tolerance.

Variation between demonstrations: the cruise speed, the bend of the path (a quadratic Bezier
curve through a via-point displaced sideways and upwards from the straight line), a
minimum-jerk speed profile and small per-step noise. Settings with little unobservable variation
(small ``bend``) make the intention easier to learn from images.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from datamodules.sims.reach_scene import ReachScene, TaskConfig


@dataclass(frozen=True)
class DemonstratorSettings:
    speed: tuple[float, float] = (0.010, 0.018)  # mean speed along the path, metres per step
    bend: tuple[float, float] = (-0.15, 0.15)  # sideways via-point offset, fraction of the distance
    lift: tuple[float, float] = (0.0, 0.1)  # upward via-point offset, fraction of the distance
    noise: float = 0.0015  # std of the per-step Gaussian jitter, metres
    tolerance: float = 0.015  # success radius around the target point
    max_steps: int = 120

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Demonstration:
    images: np.ndarray  # [T, H, W, 3] uint8, the observation before each action
    poses: np.ndarray  # [T, 3] end-effector position before each action
    actions: np.ndarray  # [T, 3] the commanded displacement
    target_index: int
    success: bool


def planned_path(start: np.ndarray, goal: np.ndarray, rng: np.random.Generator, settings: DemonstratorSettings):
    """Waypoints along a bent path with a minimum-jerk timing, one per step."""
    delta = goal - start
    distance = float(np.linalg.norm(delta))
    side = np.array([-delta[1], delta[0], 0.0])
    side /= max(np.linalg.norm(side), 1e-9)
    via = (start + goal) / 2 + side * rng.uniform(*settings.bend) * distance
    via[2] += rng.uniform(*settings.lift) * distance
    steps = max(2, int(np.ceil(distance / rng.uniform(*settings.speed))))
    tau = np.arange(1, steps + 1) / steps
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5  # minimum-jerk progress in [0, 1]
    s = s[:, None]
    return (1 - s) ** 2 * start + 2 * (1 - s) * s * via + s**2 * goal


def demonstrate(
    scene: ReachScene, task: TaskConfig, target_index: int, rng: np.random.Generator, settings: DemonstratorSettings
) -> Demonstration:
    """Record one demonstration towards object ``target_index`` of ``task``."""
    goal = task.targets(scene.settings)[target_index]
    position = scene.reset(task)
    waypoints = planned_path(position, goal, rng, settings)
    images, poses, actions = [], [], []
    for step in range(settings.max_steps):
        if np.linalg.norm(position - goal) <= settings.tolerance:
            break
        aim = waypoints[min(step, len(waypoints) - 1)]
        u = aim - position + rng.normal(0.0, settings.noise, size=3)
        u = np.clip(u, -scene.settings.max_step, scene.settings.max_step)
        images.append(scene.render())
        poses.append(position.copy())
        actions.append(u)
        position = scene.step(u)
    success = bool(np.linalg.norm(position - goal) <= settings.tolerance)
    return Demonstration(
        images=np.stack(images),
        poses=np.asarray(poses, dtype=np.float32),
        actions=np.asarray(actions, dtype=np.float32),
        target_index=target_index,
        success=success,
    )
