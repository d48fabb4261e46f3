"""Reach demonstrations: generation is deterministic and cached; windows stay inside one trajectory;
the split is by task configuration; actions are normalised."""

import numpy as np
import pytest
import torch

from datamodules.reach import ReachDataModule


def tiny(tmp_path, **kw):
    # exact execution, so that consecutive poses differ by exactly the recorded command (the
    # execution noise itself is tested with the demonstrator)
    return ReachDataModule(
        **{
            "num_configs": 6,
            "window": 4,
            "val_fraction": 0.34,
            "batch_size": 8,
            "demo_execution_noise": 0.0,
            "cache_dir": str(tmp_path),
            **kw,
        }
    )


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    dm = tiny(tmp_path_factory.mktemp("reach"))
    dm.prepare_data()
    dm.setup("fit")
    return dm


def test_three_demonstrations_per_configuration_each_reaching_its_object(prepared):
    arrays = prepared.cache.load()
    assert len(arrays["traj_start"]) == 18
    assert np.bincount(arrays["traj_config"]).tolist() == [3] * 6
    assert sorted(arrays["traj_target"][arrays["traj_config"] == 0].tolist()) == [0, 1, 2]
    for start, length, config, target in zip(
        arrays["traj_start"], arrays["traj_length"], arrays["traj_config"], arrays["traj_target"]
    ):
        final = arrays["poses"][start + length - 1] + arrays["actions"][start + length - 1]
        assert (
            np.linalg.norm(final - arrays["targets"][config, target])
            <= prepared.hparams.tolerance + 1e-6
        )


def test_split_is_by_configuration(prepared):
    train, val = prepared.split_configs["train"], prepared.split_configs["val"]
    assert set(train).isdisjoint(val) and len(train) + len(val) == 6 and len(val) == 2


def test_windows_stay_inside_one_trajectory_and_actions_and_poses_are_normalised(prepared):
    batch = next(iter(prepared.train_dataloader()))
    assert batch["image"].shape == (8, 4, 3, 64, 64) and batch["pose"].shape == (8, 4, 3)
    actions = prepared.denormalize(batch["action"])
    poses = prepared.pose_standardizer.denormalize(batch["pose"])
    torch.testing.assert_close(prepared.normalize_pose(poses), batch["pose"], atol=1e-5, rtol=0)
    # consecutive poses of a window differ by the recorded displacement: one trajectory
    torch.testing.assert_close(poses[:, 1:], poses[:, :-1] + actions[:, :-1], atol=1e-5, rtol=0)
    for key in ("action", "pose"):
        all_train = torch.cat([b[key].flatten(0, 1) for b in prepared.train_dataloader()])
        assert all_train.mean(0).abs().max() < 0.3 and (all_train.std(0) - 1).abs().max() < 0.3, key


def test_same_seed_same_bytes_and_a_changed_setting_gets_a_new_cache(prepared, tmp_path):
    again = tiny(tmp_path)
    again.prepare_data()
    a, b = prepared.cache.load(), again.cache.load()
    assert all(a[k].tobytes() == b[k].tobytes() for k in a)
    assert tiny(tmp_path, demo_noise=0.002).cache.folder != again.cache.folder
    # windowing is not generation
    assert tiny(tmp_path, window=6).cache.folder == again.cache.folder


def test_a_scene_edit_that_no_setting_names_still_gets_a_new_cache(tmp_path, monkeypatch):
    from datamodules.sims import reach_dataset

    before = tiny(tmp_path).cache.folder
    original = reach_dataset.scene_xml
    monkeypatch.setattr(
        reach_dataset,
        "scene_xml",
        lambda settings: original(settings).replace("0.33 0.33 0.35", "0.5 0.5 0.5"),
    )
    assert tiny(tmp_path).cache.folder != before


def test_corrupted_cache_is_detected_and_regenerated(tmp_path):
    dm = tiny(tmp_path, num_configs=2)
    dm.prepare_data()
    path = dm.cache.arrays_path
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 3] ^= 0x55
    path.write_bytes(bytes(raw))
    assert not dm.cache.is_valid()
    dm.prepare_data()
    assert dm.cache.is_valid()
