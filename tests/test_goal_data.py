import json
import os

import numpy as np
import pytest

from datamodules.formats.dataset_cache import CorruptCacheError, DatasetCache
from datamodules.predict_the_goal import PredictTheGoalDataModule
from datamodules.sims.goal_images import PALETTE, GoalImageSettings, generate


def tiny(tmp_path, **overrides):
    args = dict(
        num_targets=3,
        image_size=16,
        num_train=40,
        num_val=8,
        num_test=8,
        batch_size=16,
        cache_dir=str(tmp_path),
        target_radius=0.1,
        min_separation=0.25,
    )
    args.update(overrides)
    return PredictTheGoalDataModule(**args)


def test_images_show_each_target_in_its_colour_at_its_position():
    settings = GoalImageSettings(
        num_targets=3, image_size=32, target_radius=0.08, min_separation=0.3, background_noise=0.0
    )
    data = generate(settings, 5, seed=3)
    for image, targets, label_index, label in zip(
        data["images"], data["targets"], data["label_index"], data["labels"]
    ):
        np.testing.assert_array_equal(label, targets[label_index])
        for k, (x, y) in enumerate(targets):
            pixel = image[int(y * 32), int(x * 32)]  # the pixel holding the centre
            np.testing.assert_array_equal(pixel, PALETTE[k])
        assert (image.reshape(-1, 3) == 0).all(axis=1).mean() > 0.5  # mostly background
        d = np.linalg.norm(targets[:, None] - targets[None], axis=-1) + np.eye(3)
        assert d.min() >= 0.3 - 1e-6


def test_labels_are_spread_uniformly_over_targets():
    data = generate(GoalImageSettings(num_targets=5, image_size=8), 5000, seed=0)
    counts = np.bincount(data["label_index"], minlength=5)
    assert counts.min() > 900 and counts.max() < 1100


def test_same_seed_same_bytes_and_other_seed_differs(tmp_path):
    a, b = tiny(tmp_path / "a"), tiny(tmp_path / "b")
    a.prepare_data()
    b.prepare_data()
    la, lb = a.cache.load(), b.cache.load()
    assert la.keys() == lb.keys()
    for k in la:
        assert la[k].tobytes() == lb[k].tobytes()
    assert a.fingerprint == b.fingerprint
    c = tiny(tmp_path / "c", seed=1)
    c.prepare_data()
    assert not np.array_equal(c.cache.load()["train/images"], la["train/images"])


def test_changed_setting_gets_a_new_cache_and_unchanged_reuses_it(tmp_path):
    dm = tiny(tmp_path)
    dm.prepare_data()
    mtime = dm.cache.arrays_path.stat().st_mtime_ns
    again = tiny(tmp_path)
    again.prepare_data()
    assert (
        again.cache.folder == dm.cache.folder
        and again.cache.arrays_path.stat().st_mtime_ns == mtime
    )
    other = tiny(tmp_path, num_targets=2)
    assert other.cache.folder != dm.cache.folder


def test_corrupted_or_partial_cache_is_detected_and_regenerated(tmp_path, capsys):
    dm = tiny(tmp_path)
    dm.prepare_data()
    assert "damaged" not in capsys.readouterr().err  # a first generation is not a repair
    good = dm.cache.load()
    raw = bytearray(dm.cache.arrays_path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    dm.cache.arrays_path.write_bytes(bytes(raw))
    with pytest.raises(CorruptCacheError):
        dm.cache.load()
    dm.prepare_data()  # regenerates, and says so in one line
    lines = [line for line in capsys.readouterr().err.splitlines() if "damaged" in line]
    assert (
        len(lines) == 1
        and f"cache {dm.cache.folder} is damaged ({dm.cache.arrays_path}: unreadable" in lines[0]
    )
    assert lines[0].endswith("generating it again")
    np.testing.assert_array_equal(dm.cache.load()["train/images"], good["train/images"])
    dm.cache.manifest_path.unlink()  # a write that died before its manifest
    assert not dm.cache.is_valid()


def test_manifest_records_settings_and_checksum(tmp_path):
    cache = DatasetCache(tmp_path, "x", {"a": 1})
    checksum = cache.write({"v": np.arange(4)})
    umask = os.umask(0)
    os.umask(umask)
    # readable like any other file
    assert cache.arrays_path.stat().st_mode & 0o777 == 0o666 & ~umask
    manifest = json.loads(cache.manifest_path.read_text())
    assert manifest["settings"] == {"a": 1} and manifest["checksum"] == checksum
    assert manifest["arrays"]["v"]["shape"] == [4]


def test_batches_have_the_documented_shapes(tmp_path):
    dm = tiny(tmp_path)
    dm.prepare_data()
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert batch["image"].shape == (16, 1, 3, 16, 16) and batch["image"].dtype.is_floating_point
    assert 0.0 <= batch["image"].min() and batch["image"].max() <= 1.0
    assert batch["action"].shape == (16, 1, 2) and batch["targets"].shape == (16, 3, 2)
    rows = np.arange(16)
    np.testing.assert_allclose(
        batch["action"][:, 0].numpy(), batch["targets"].numpy()[rows, batch["label_index"].numpy()]
    )


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"num_targets": 9}, "num_targets"),
        ({"target_radius": 0.3}, "target_radius"),
        ({"min_separation": 0.01}, "min_separation"),
    ],
)
def test_bad_settings_fail_at_construction_naming_the_field(tmp_path, overrides, field):
    with pytest.raises(ValueError, match=field):
        tiny(tmp_path, **overrides)


def test_data_subcommand_generates_the_cache_and_names_bad_fields(tmp_path, capsys):
    from intentlab.data import main

    main(
        [
            "goal",
            "--num_train",
            "12",
            "--num_val",
            "4",
            "--num_test",
            "4",
            "--cache_dir",
            str(tmp_path),
        ]
    )
    out = capsys.readouterr().out
    folder = next(tmp_path.glob("predict_the_goal-*"))
    assert str(folder) in out and (folder / "manifest.json").is_file()
    with pytest.raises(SystemExit):
        main(["goal", "--num_trian", "12"])
    assert "num_trian" in capsys.readouterr().err
