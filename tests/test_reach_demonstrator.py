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
            final = demo.poses[-1] + demo.actions[-1]
            goal = task.targets(scene.settings)[k]
            assert demo.success and np.linalg.norm(final - goal) <= settings.tolerance
            assert np.abs(demo.actions).max() <= scene.settings.max_step + 1e-7
            assert demo.images.shape == (len(demo.actions), 64, 64, 3)
            np.testing.assert_allclose(demo.poses[1:], demo.poses[:-1] + demo.actions[:-1], atol=1e-6)
            lengths.append(len(demo.actions))
    assert len(set(lengths)) > 5  # speed and path vary between demonstrations


def test_the_same_seed_gives_the_same_demonstration(scene):
    task = sample_task(np.random.default_rng(1), scene.settings)
    a = demonstrate(scene, task, 2, np.random.default_rng(9), DemonstratorSettings())
    b = demonstrate(scene, task, 2, np.random.default_rng(9), DemonstratorSettings())
    assert a.images.tobytes() == b.images.tobytes() and a.actions.tobytes() == b.actions.tobytes()
