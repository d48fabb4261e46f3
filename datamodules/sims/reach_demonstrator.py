"""A scripted demonstrator for the reach scene that behaves like a person with a space-mouse
(I-SNN paper, section 5.2): it picks one object, moves towards a point above it along a smooth
but varied path, slows down as it approaches, stops within a tolerance and holds there for
``hold_steps`` steps, servoing on the point against its own jitter. The held steps show a
policy what to do once it has arrived (stay); without them no demonstration ever contains a
state at the goal, and a cloned policy that reaches it keeps going.

Variation between demonstrations (none of it visible in the observation): the cruise speed, the
bend of the path (a quadratic Bezier curve through a via-point displaced sideways and upwards
from the straight line) and small per-step noise in the command.

The hand is not exact: the executed displacement is the command plus ``execution_noise``
(a person's tremor, the arm's tracking error). The demonstrator sees where it really is and
corrects on the next step, so the recorded data contain states off the ideal path, and at the
goal, each labelled with the command that leads back (the disturbance-injection idea of DART,
Laskey et al. 2017). Without it a cloned policy that drifts a centimetre off the demonstrated
states is somewhere no demonstration has been, and overshoots the goal. The speed along the path is
``min(cruise, approach_gain * remaining + min_speed)``: a function of the distance still to go,
which the policy can see once it knows the intention. Keeping the unobservable part small
(narrow ``speed``, small ``bend``) is what makes the intention learnable from ~1,400 demonstrations;
widen it to make the task harder.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from datamodules.sims.reach_scene import ReachScene, TaskConfig


@dataclass(frozen=True)
class DemonstratorSettings:
    speed: tuple[float, float] = (0.015, 0.017)  # cruise speed along the path, metres per step
    bend: tuple[float, float] = (-0.05, 0.05)  # sideways via-point offset, fraction of the distance
    lift: tuple[float, float] = (0.0, 0.03)  # upward via-point offset, fraction of the distance
    approach_gain: float = (
        0.5  # speed near the goal: approach_gain * remaining distance + min_speed
    )
    min_speed: float = 0.004
    noise: float = 0.0005  # std of the per-step Gaussian jitter of the command, metres
    execution_noise: float = (
        0.003  # std of the per-axis error between command and executed step, metres
    )
    tolerance: float = 0.015  # success radius around the target point
    max_steps: int = 120
    hold_steps: int = 8  # recorded steps at the goal after arriving
    hold_gain: float = 0.5  # servo gain towards the goal while holding

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Demonstration:
    images: np.ndarray  # [T, H, W, 3] uint8, the observation before each action
    poses: np.ndarray  # [T, 3] end-effector position before each action
    actions: np.ndarray  # [T, 3] the commanded displacement (the label)
    final_position: np.ndarray  # [3] where the last executed step ended
    target_index: int
    success: bool


class BentPath:
    """A quadratic Bezier curve from ``start`` to ``goal`` through a randomly displaced via-point,
    sampled densely and parameterised by arc length."""

    def __init__(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        rng: np.random.Generator,
        settings: DemonstratorSettings,
        samples: int = 200,
    ) -> None:
        delta = goal - start
        distance = float(np.linalg.norm(delta))
        side = np.array([-delta[1], delta[0], 0.0])
        side /= max(np.linalg.norm(side), 1e-9)
        via = (start + goal) / 2 + side * rng.uniform(*settings.bend) * distance
        via[2] += rng.uniform(*settings.lift) * distance
        s = np.linspace(0.0, 1.0, samples)[:, None]
        self.points = (1 - s) ** 2 * start + 2 * (1 - s) * s * via + s**2 * goal
        self.arc = np.concatenate(
            [[0.0], np.cumsum(np.linalg.norm(np.diff(self.points, axis=0), axis=1))]
        )

    @property
    def length(self) -> float:
        return float(self.arc[-1])

    def at(self, arc_length: float) -> np.ndarray:
        return np.array([np.interp(arc_length, self.arc, self.points[:, i]) for i in range(3)])


def demonstrate(
    scene: ReachScene,
    task: TaskConfig,
    target_index: int,
    rng: np.random.Generator,
    settings: DemonstratorSettings,
) -> Demonstration:
    """Record one demonstration towards object ``target_index`` of ``task``."""
    goal = task.targets(scene.settings)[target_index]
    position = scene.reset(task)
    path = BentPath(position, goal, rng, settings)
    cruise = rng.uniform(*settings.speed)
    travelled = 0.0
    images, poses, actions = [], [], []
    held = 0
    for _ in range(settings.max_steps + settings.hold_steps):
        arrived = np.linalg.norm(position - goal) <= settings.tolerance
        # held long enough, and ends inside the tolerance
        if held >= settings.hold_steps and arrived:
            break
        if arrived or held:  # holding: servo on the goal
            u = settings.hold_gain * (goal - position) + rng.normal(0.0, settings.noise, size=3)
            held += 1
        else:
            remaining = path.length - travelled
            travelled = min(
                path.length,
                travelled + min(cruise, settings.approach_gain * remaining + settings.min_speed),
            )
            u = path.at(travelled) - position + rng.normal(0.0, settings.noise, size=3)
        u = np.clip(u, -scene.settings.max_step, scene.settings.max_step)
        images.append(scene.render())
        poses.append(position.copy())
        actions.append(u)
        position = scene.step(u + rng.normal(0.0, settings.execution_noise, size=3))
    success = bool(np.linalg.norm(position - goal) <= settings.tolerance)
    return Demonstration(
        images=np.stack(images),
        poses=np.asarray(poses, dtype=np.float32),
        actions=np.asarray(actions, dtype=np.float32),
        final_position=position.astype(np.float32),
        target_index=target_index,
        success=success,
    )
