"""The scripted reach demonstrator: it always arrives, paths vary, and a seed fixes everything."""

import numpy as np
import pytest

from datamodules.sims.reach_demonstrator import DemonstratorSettings, demonstrate
from datamodules.sims.reach_scene import ReachScene, ReachSceneSettings, sample_task


@pytest.fixture(scope="module")
def scene():
    s = ReachScene(ReachSceneSettings())
    yield s
    s.close()


def test_every_demonstration_ends_within_tolerance_of_its_object(scene):
    settings = DemonstratorSettings()
    rng = np.random.default_rng(0)
    lengths = []
    for _ in range(8):
        task = sample_task(rng, scene.settings)
        for k in range(3):
            demo = demonstrate(scene, task, k, rng, settings)
            goal = task.targets(scene.settings)[k]
            assert demo.success and np.linalg.norm(demo.final_position - goal) <= settings.tolerance
            assert np.abs(demo.actions).max() <= scene.settings.max_step + 1e-7
            assert demo.images.shape == (len(demo.actions), 64, 64, 3)
            lengths.append(len(demo.actions))
    assert len(set(lengths)) > 5  # speed and path vary between demonstrations


def test_executed_steps_differ_from_commands_by_the_execution_noise(scene):
    """The label is the command; the hand executes it with an error of std ``execution_noise``
    per axis, which the next command corrects."""
    rng = np.random.default_rng(3)
    for noise in (0.0, 0.003):
        settings = DemonstratorSettings(execution_noise=noise)
        errors = []
        for _ in range(6):
            task = sample_task(rng, scene.settings)
            for k in range(3):
                demo = demonstrate(scene, task, k, rng, settings)
                executed = np.diff(np.vstack([demo.poses, demo.final_position]), axis=0)
                # not clipped by the scene
                inside = np.abs(executed).max(axis=1) < scene.settings.max_step - 1e-4
                errors.append((executed - demo.actions)[inside])
        errors = np.concatenate(errors)
        assert (
            abs(errors.std() - noise) < 0.15 * noise + 1e-6
            and abs(errors.mean()) < 0.1 * noise + 1e-6
        )


def test_holds_at_the_goal_and_ends_inside_the_tolerance(scene):
    """The last ``hold_steps`` recorded states are at the goal, and the commands there lead back to it."""
    settings = DemonstratorSettings()
    rng = np.random.default_rng(4)
    task = sample_task(rng, scene.settings)
    demo = demonstrate(scene, task, 1, rng, settings)
    goal = task.targets(scene.settings)[1]
    hold = demo.poses[-settings.hold_steps :]
    assert np.linalg.norm(hold - goal, axis=1).max() < 3 * settings.tolerance
    towards = np.sum(demo.actions[-settings.hold_steps :] * (goal - hold), axis=1)
    assert (towards > 0).mean() >= 0.75


def test_the_same_seed_gives_the_same_demonstration(scene):
    task = sample_task(np.random.default_rng(1), scene.settings)
    a = demonstrate(scene, task, 2, np.random.default_rng(9), DemonstratorSettings())
    b = demonstrate(scene, task, 2, np.random.default_rng(9), DemonstratorSettings())
    assert a.images.tobytes() == b.images.tobytes() and a.actions.tobytes() == b.actions.tobytes()
