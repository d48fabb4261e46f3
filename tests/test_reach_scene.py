"""The MuJoCo reach scene: it renders, the objects appear where the camera model says, steps are bounded."""

import numpy as np
import pytest

from datamodules.sims.reach_scene import (
    OBJECT_GEOMS,
    OBJECT_NAMES,
    ReachScene,
    ReachSceneSettings,
    sample_task,
)


@pytest.fixture(scope="module")
def scene():
    s = ReachScene(ReachSceneSettings())
    yield s
    s.close()


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_each_object_colour_appears_at_its_projected_position(scene, seed):
    task = sample_task(np.random.default_rng(seed), scene.settings)
    scene.reset(task)
    image = scene.render().astype(int)
    assert image.shape == (64, 64, 3) and image.std() > 10  # not blank
    centres = np.column_stack([task.object_xy, [OBJECT_GEOMS[n][1][-1] for n in OBJECT_NAMES]])
    looks_like = {
        "electronics_box": lambda r, g, b: (b > r + 40) & (b > g + 40),
        "measuring_cup": lambda r, g, b: (r > g + 60) & (r > b + 60),
        "soap_box": lambda r, g, b: (r > 150) & (g > 150) & (r > b + 30),  # light yellow
    }
    for name, (col, row) in zip(OBJECT_NAMES, scene.project(centres)):
        assert 0 <= col < 64 and 0 <= row < 64, (name, col, row)
        c, r = int(round(col)), int(round(row))
        # within 2 pixels
        window = image[max(r - 2, 0) : r + 3, max(c - 2, 0) : c + 3].reshape(-1, 3)
        assert looks_like[name](*window.T).any(), (name, window.tolist())


def test_tasks_are_non_overlapping_and_inside_the_workspace():
    settings = ReachSceneSettings()
    rng = np.random.default_rng(0)
    for _ in range(50):
        task = sample_task(rng, settings)
        d = np.linalg.norm(task.object_xy[:, None] - task.object_xy[None], axis=-1) + np.eye(3)
        assert d.min() >= settings.min_object_distance
        assert (np.abs(task.object_xy) <= settings.workspace).all()
        assert settings.start_height[0] <= task.start[2] <= settings.start_height[1]


def test_steps_are_clipped_and_kept_above_the_bench(scene):
    task = sample_task(np.random.default_rng(5), scene.settings)
    start = scene.reset(task)
    pos = scene.step([1.0, -1.0, 0.005])
    np.testing.assert_allclose(pos - start, [0.02, -0.02, 0.005])
    for _ in range(100):
        pos = scene.step([0.0, 0.0, -1.0])
    assert pos[2] == pytest.approx(0.02)


def test_the_end_effector_moves_in_the_image(scene):
    task = sample_task(np.random.default_rng(7), scene.settings)
    scene.reset(task)
    before = scene.render().astype(int)
    for _ in range(5):
        scene.step([0.02, 0.0, 0.0])
    after = scene.render().astype(int)
    assert np.abs(after - before).sum() > 0
