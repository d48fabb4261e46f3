"""BAIR-style pushing videos: generation is deterministic, executes noisy actions and pushes objects;
the towel_pick HDF5 layout round-trips and malformed files are named; the DataModule serves clips
from generated and from real files, with a rollout curriculum."""

import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from datamodules.formats.towel_pick_h5 import (
    TowelPickFile,
    TowelPickFormatError,
    read_towel_pick,
    write_towel_pick,
)
from datamodules.sims.push_policy import PushPolicySettings
from datamodules.sims.push_scene import TABLE_HALF, PushSceneSettings, executed_action
from datamodules.sims.video_dataset import generate_video_episodes
from datamodules.video import VideoDataModule

SCENE = PushSceneSettings(image_size=16)


def generate(episodes, frames, seed, scene=SCENE, **kw):
    return generate_video_episodes(
        scene, PushPolicySettings(), episodes, frames, seed=seed, progress=False, **kw
    )


@pytest.fixture(scope="module")
def episodes():
    return generate(6, 12, seed=3, record_states=True)


def test_time_major_shapes_and_dtypes(episodes):
    assert episodes["imgs"].shape == (12, 6, 16, 16, 3) and episodes["imgs"].dtype == np.uint8
    assert episodes["actions"].shape == (12, 6, 4) and episodes["actions"].dtype == np.float32
    assert np.abs(episodes["actions"]).max() <= 1.0
    assert episodes["imgs"].std(axis=0).max() > 0  # frames change


def test_same_seed_same_bytes_per_episode_and_another_seed_differs(episodes):
    again = generate(2, 6, seed=3)  # episode n depends on the seed and n only
    assert again["imgs"].tobytes() == episodes["imgs"][:6, :2].tobytes()
    assert again["actions"].tobytes() == episodes["actions"][:6, :2].tobytes()
    other = generate(2, 6, seed=4)
    assert other["imgs"].tobytes() != again["imgs"].tobytes()
    assert not np.array_equal(other["actions"], again["actions"])


def test_executed_actions_are_the_commanded_ones_plus_noise_of_the_configured_std(episodes):
    noise = (episodes["executed_actions"] - episodes["actions"]).reshape(-1)
    assert (
        abs(noise.std() - SCENE.action_noise) < 0.2 * SCENE.action_noise
        and abs(noise.mean()) < 0.01
    )
    draws = executed_action(np.zeros((20_000, 4)), 0.05, np.random.default_rng(0)) - 0.0
    assert abs(draws.std() - 0.05) < 0.002 and np.allclose(draws.std(axis=0), 0.05, atol=0.003)
    assert np.array_equal(executed_action(np.ones(4), 0.0, np.random.default_rng(0)), np.ones(4))


def test_the_pusher_moves_by_the_executed_not_the_commanded_action(episodes):
    tip, executed = (
        episodes["tip"].astype(np.float64),
        episodes["executed_actions"].astype(np.float64),
    )
    moved = tip[1:] - tip[:-1]
    lo = np.array([-SCENE.workspace[0], -SCENE.workspace[1], SCENE.tip_height[0]])
    hi = np.array([SCENE.workspace[0], SCENE.workspace[1], SCENE.tip_height[1]])
    inside = ((tip[1:] > lo + 1e-4) & (tip[1:] < hi - 1e-4)).all(-1)
    assert inside.mean() > 0.5
    expected = executed[:-1, :, :3] * SCENE.metres_per_action
    np.testing.assert_allclose(moved[inside], expected[inside], atol=1e-5)
    commanded = episodes["actions"][:-1, :, :3] * SCENE.metres_per_action
    assert np.abs(moved[inside] - commanded[inside]).max() > 1e-3


def test_objects_get_pushed_and_stay_on_the_table():
    data = generate(12, 30, seed=11, record_states=True)
    objects = data["object_positions"]  # [T, N, K, 3], NaN where an episode has fewer objects
    displacement = np.nanmax(np.linalg.norm(objects - objects[:1], axis=-1), axis=(0, 2))  # [N]
    # measured: 11 of these 12 (91.5 % of 200)
    assert (displacement > 0.005).mean() >= 0.6, displacement
    assert np.nanmax(np.abs(objects[..., :2])) < TABLE_HALF and np.nanmin(objects[..., 2]) > 0


def test_simple_variant_has_two_objects_and_plain_colours():
    data = generate(
        3, 2, seed=0, scene=PushSceneSettings(image_size=16, simple=True), record_states=True
    )
    assert (~np.isnan(data["object_positions"][0, :, :, 0])).sum(-1).tolist() == [2, 2, 2]


# -- towel_pick HDF5 --------------------------------------------------------------------------------


def towel_arrays(frames=7, episodes=5, size=8, seed=0):
    rng = np.random.default_rng(seed)
    return {
        "imgs": rng.integers(0, 256, (frames, episodes, size, size, 3), dtype=np.uint8),
        "actions": rng.normal(size=(frames, episodes, 4)).astype(np.float32),
    }


def test_towel_pick_round_trip_and_clip_reading(tmp_path):
    splits = {"train": towel_arrays(), "test": towel_arrays(frames=7, episodes=2, seed=1)}
    path = tmp_path / "towel.h5"
    write_towel_pick(path, splits)
    assert [p.name for p in tmp_path.iterdir()] == ["towel.h5"]  # no temporary file left
    for split, arrays in splits.items():
        imgs, actions = read_towel_pick(path, split)
        assert imgs.dtype == np.uint8 and actions.dtype == np.float32
        np.testing.assert_array_equal(imgs, arrays["imgs"])
        np.testing.assert_array_equal(actions, arrays["actions"])
    with TowelPickFile(path) as f, h5py.File(path) as raw:
        train = f.split("train")
        assert (train.frames, train.num_episodes, train.image_shape) == (7, 5, (8, 8, 3))
        imgs, actions = train.clip(3, 2, 4)
        np.testing.assert_array_equal(imgs, splits["train"]["imgs"][2:6, 3])
        np.testing.assert_array_equal(actions, splits["train"]["actions"][2:6, 3])
        assert list(raw) == ["test", "train"] and raw["train/imgs"].shape == (7, 5, 8, 8, 3)
        with pytest.raises(IndexError):
            train.clip(0, 5, 4)


def write_raw(path, groups):
    with h5py.File(path, "w") as f:
        for split, arrays in groups.items():
            group = f.create_group(split)
            for name, array in arrays.items():
                group.create_dataset(name, data=array)


def malformed(kind):
    good = towel_arrays()
    groups = {"train": dict(good), "test": dict(good)}
    if kind == "missing test group":
        del groups["test"]
    elif kind == "missing actions":
        del groups["train"]["actions"]
    elif kind == "action dim 3":
        groups["train"]["actions"] = good["actions"][..., :3]
    elif kind == "float images":
        groups["train"]["imgs"] = good["imgs"].astype(np.float32) / 255
    elif kind == "4 channels":
        groups["test"]["imgs"] = np.concatenate([good["imgs"], good["imgs"][..., :1]], axis=-1)
    elif kind == "4-d images":
        groups["train"]["imgs"] = good["imgs"][..., 0]
    elif kind == "frame count mismatch":
        groups["train"]["actions"] = good["actions"][:-1]
    elif kind == "episode count mismatch":
        groups["test"]["actions"] = good["actions"][:, :-1]
    elif kind in ("nan action", "infinite action"):
        actions = good["actions"].copy()
        actions[4, 3, 2] = np.nan if kind == "nan action" else np.inf
        actions[5, 4, 0] = np.nan
        groups["test" if kind == "infinite action" else "train"]["actions"] = actions
    return groups


@pytest.mark.parametrize(
    "kind, where, words",
    [
        ("missing test group", "/test", "group missing"),
        ("missing actions", "/train/actions", "dataset missing"),
        ("action dim 3", "/train/actions", "last dimension 3"),
        ("float images", "/train/imgs", "dtype float32"),
        ("4 channels", "/test/imgs", "4 channels"),
        ("4-d images", "/train/imgs", "4 dimensions"),
        ("frame count mismatch", "/train", "T (frames) differs"),
        ("episode count mismatch", "/test", "N (episodes) differs"),
        (
            "nan action",
            "/train/actions",
            "2 NaN or infinite value(s) (first: nan at frame 4, episode 3, component 2)",
        ),
        ("infinite action", "/test/actions", "(first: inf at frame 4, episode 3, component 2)"),
    ],
)
def test_malformed_files_name_the_dataset_and_the_problem(tmp_path, kind, where, words):
    path = tmp_path / "bad.h5"
    write_raw(path, malformed(kind))
    with pytest.raises(TowelPickFormatError) as err:
        TowelPickFile(path)
    message = str(err.value)
    assert str(path) in message and f"{where}:" in message and words in message, message
    with pytest.raises(TowelPickFormatError):
        VideoDataModule(towel_pick_file=str(path), context=2, rollout=3).prepare_data()


def test_the_writer_refuses_arrays_outside_the_layout(tmp_path):
    bad = towel_arrays()
    bad["actions"] = bad["actions"][..., :2]
    with pytest.raises(TowelPickFormatError, match="/train/actions"):
        write_towel_pick(tmp_path / "x.h5", {"train": bad})
    assert list(tmp_path.iterdir()) == []


# -- DataModule ---------------------------------------------------------------------------------------


def tiny(tmp_path, **kw):
    return VideoDataModule(
        **{
            "episodes": 4,
            "test_episodes": 2,
            "frames": 8,
            "image_size": 16,
            "context": 2,
            "rollout": 3,
            "batch_size": 4,
            "val_fraction": 0.25,
            "cache_dir": str(tmp_path),
            **kw,
        }
    )


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    dm = tiny(tmp_path_factory.mktemp("video"))
    dm.prepare_data()
    dm.setup("fit")
    return dm


def test_generated_clips_have_the_right_shapes_and_match_the_file(prepared):
    assert prepared.h5_file.is_file() and prepared.h5_file.parent == prepared.data_folder
    assert set(prepared.split_episodes["train"]).isdisjoint(prepared.split_episodes["val"])
    assert len(prepared.split_episodes["train"]) == 3 and len(prepared.split_episodes["val"]) == 1
    assert [len(prepared.datasets[s]) for s in ("train", "val", "test")] == [3 * 4, 1 * 4, 2 * 4]
    batch = next(iter(prepared.train_dataloader()))
    assert batch["image"].shape == (4, 5, 3, 16, 16) and batch["image"].dtype == torch.float32
    assert batch["action"].shape == (4, 5, 4) and batch["action"].dtype == torch.float32
    assert 0.0 <= batch["image"].min() and batch["image"].max() <= 1.0
    imgs, actions = read_towel_pick(prepared.h5_file, "test")
    first = next(iter(prepared.test_dataloader()))  # test clips in order: episode 0, starts 0..3
    for k in range(4):
        expected = torch.from_numpy(imgs[k : k + 5, 0]).permute(0, 3, 1, 2).float() / 255
        torch.testing.assert_close(first["image"][k], expected)
        torch.testing.assert_close(first["action"][k], torch.from_numpy(actions[k : k + 5, 0]))


def test_cache_is_reused_verified_and_regenerated_when_corrupt(prepared, tmp_path):
    again = tiny(tmp_path)
    again.prepare_data()
    assert again.fingerprint.split("-")[0] == prepared.fingerprint.split("-")[0]
    assert again.h5_file.read_bytes() == prepared.h5_file.read_bytes()  # deterministic generation
    assert tiny(tmp_path, action_noise=0.1).data_folder != again.data_folder
    assert tiny(tmp_path, rollout=4).data_folder == again.data_folder  # clipping is not generation
    raw = bytearray(again.h5_file.read_bytes())
    raw[len(raw) // 2] ^= 0x55
    again.h5_file.write_bytes(bytes(raw))
    assert not again.cache.is_valid()
    again.prepare_data()
    assert again.cache.is_valid() and again.h5_file.read_bytes() == prepared.h5_file.read_bytes()


@pytest.mark.parametrize("in_memory", [True, False])
def test_clips_from_a_hand_written_file(tmp_path, in_memory):
    frames, episodes = 6, 5
    t, n = np.meshgrid(np.arange(frames), np.arange(episodes), indexing="ij")
    imgs = np.zeros((frames, episodes, 8, 8, 3), dtype=np.uint8)
    imgs[..., 0], imgs[..., 1] = (10 * t)[..., None, None], (10 * n)[..., None, None]
    actions = np.stack([t, n, t + n, -t], axis=-1).astype(np.float32)
    path = tmp_path / "real.h5"
    write_raw(
        path,
        {
            "train": {"imgs": imgs, "actions": actions},
            "test": {"imgs": imgs[:, :2], "actions": actions[:, :2]},
        },
    )
    dm = VideoDataModule(
        towel_pick_file=str(path),
        context=2,
        rollout=2,
        clip_stride=2,
        batch_size=3,
        val_fraction=0.2,
        cache_dir=str(tmp_path / "unused"),
        in_memory=in_memory,
    )
    dm.prepare_data()
    dm.setup()
    assert dm.fingerprint == f"towel_pick:{path.resolve()}" and not (tmp_path / "unused").exists()
    assert (
        len(dm.datasets["train"]) == 4 * 2
        and len(dm.datasets["val"]) == 1 * 2
        and len(dm.datasets["test"]) == 2 * 2
    )
    for batch in dm.train_dataloader():
        assert batch["image"].shape[1:] == (4, 3, 8, 8) and batch["action"].shape[1:] == (4, 4)
        start, episode = batch["action"][:, 0, 0], batch["action"][:, 0, 1]
        assert set(start.tolist()) <= {0.0, 2.0} and not set(episode.tolist()) & set(
            dm.split_episodes["val"].tolist()
        )
        frame = start[:, None] + torch.arange(4)
        torch.testing.assert_close(batch["action"][..., 0], frame)
        torch.testing.assert_close(batch["image"][:, :, 0, 0, 0], 10 * frame / 255)
        torch.testing.assert_close(
            batch["image"][:, :, 1, 0, 0], (10 * episode[:, None] / 255).expand(-1, 4)
        )


def test_a_file_with_too_few_frames_for_the_clip_is_refused(tmp_path):
    path = tmp_path / "short.h5"
    write_towel_pick(path, {"train": towel_arrays(frames=4), "test": towel_arrays(frames=4)})
    with pytest.raises(ValueError, match="data.context"):
        VideoDataModule(towel_pick_file=str(path), context=2, rollout=3).prepare_data()


def test_curriculum_rollout_lengths(tmp_path):
    dm = tiny(
        tmp_path,
        frames=30,
        context=2,
        rollout=8,
        curriculum=[[0, 1], [200000, 3], [250000, 5], [300000, 8]],
    )
    steps = [0, 199_999, 200_000, 249_999, 250_000, 299_999, 300_000, 10**7]
    assert [dm.rollout_length(s) for s in steps] == [1, 1, 3, 3, 5, 5, 8, 8]
    assert tiny(tmp_path).rollout_length(5) == 3  # no curriculum: always the full rollout


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"context": 0}, "data.context"),
        ({"rollout": 0}, "data.rollout"),
        ({"context": 4, "rollout": 5}, "data.frames"),
        ({"curriculum": [[0, 1], [100, 4]]}, "data.curriculum"),  # longer than rollout=3
        ({"curriculum": [[0, 1], [100, 2], [50, 3]]}, "data.curriculum"),  # steps not increasing
        ({"curriculum": [[0, 2], [100, 1]]}, "data.curriculum"),  # lengths decreasing
        ({"curriculum": [[10, 1]]}, "data.curriculum"),  # does not start at step 0
        ({"val_fraction": 1.0}, "data.val_fraction"),
        ({"val_fraction": 0.9}, "data.val_fraction"),  # 4 episodes: none left for training
        ({"clip_stride": 0}, "data.clip_stride"),
        ({"action_noise": -0.1}, "data.action_noise"),
        ({"object_scale": [2.0, 1.5]}, "data.object_scale"),
        ({"object_scale": [0.0, 1.5]}, "data.object_scale"),
        ({"camera_distance": 0.0}, "data.camera_distance"),
    ],
)
def test_bad_arguments_raise_before_any_generation(tmp_path, kw, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        tiny(tmp_path, **kw)
    assert list(tmp_path.iterdir()) == []


def test_intentlab_data_video_generates_the_cache(tmp_path, capsys):
    from intentlab.data import main

    main(
        [
            "video",
            "--episodes",
            "2",
            "--test_episodes",
            "1",
            "--frames",
            "4",
            "--image_size",
            "8",
            "--context",
            "1",
            "--rollout",
            "2",
            "--cache_dir",
            str(tmp_path),
        ]
    )
    out = capsys.readouterr().out
    folders = [p for p in tmp_path.iterdir() if p.name.startswith("video-")]
    assert len(folders) == 1 and str(folders[0]) in out and "fingerprint" in out
    imgs, actions = read_towel_pick(folders[0] / "video.h5", "train")
    assert imgs.shape == (4, 2, 8, 8, 3) and actions.shape == (4, 2, 4)


def test_generated_frames_carry_their_ground_truth_segmentation(prepared):
    """Masks come from MuJoCo's segmentation rendering: each object where its colour is, the
    pusher, and the table as background; batches carry them beside the images."""
    from datamodules.sims.push_scene import PUSHER_LABEL, PushScene, PushSceneSettings

    scene = PushScene(PushSceneSettings(image_size=32, simple=True))
    try:
        scene.reset(np.random.default_rng(3))
        image, labels = scene.render(), scene.render_segmentation()
    finally:
        scene.close()
    assert labels.shape == (32, 32) and labels.dtype == np.uint8
    present = set(np.unique(labels).tolist())
    assert (
        {0, *(scene.active + 1).tolist()}
        <= present
        <= {0, PUSHER_LABEL, *(scene.active + 1).tolist()}
    )
    # a plain-coloured object: its pixels share one colour, unlike the background's
    for slot in scene.active:
        pixels = image[labels == slot + 1].astype(float)
        assert len(pixels) > 4 and pixels.std(0).max() < pixels.mean(0).max() * 0.5
        assert np.abs(pixels.mean(0) - image[labels == 0].astype(float).mean(0)).max() > 20
    batch = next(iter(prepared.train_dataloader()))
    assert batch["mask"].shape == (4, 5, 16, 16) and batch["mask"].dtype == torch.long
    with h5py.File(prepared.h5_file) as f:
        assert f["train/masks"].shape == f["train/imgs"].shape[:4]


def test_masks_of_the_wrong_shape_are_refused_naming_the_dataset(tmp_path):
    arrays = towel_arrays()
    arrays["masks"] = np.zeros((7, 5, 8, 4), dtype=np.uint8)
    with pytest.raises(TowelPickFormatError, match=r"/train/masks: has shape \(7, 5, 8, 4\)"):
        write_towel_pick(tmp_path / "bad.h5", {"train": arrays, "test": towel_arrays()})
    arrays["masks"] = np.zeros((7, 5, 8, 8), dtype=np.uint8)
    write_towel_pick(tmp_path / "good.h5", {"train": arrays, "test": towel_arrays()})
    with TowelPickFile(tmp_path / "good.h5") as f:
        assert (
            f.split("train").clip_masks(1, 2, 3).shape == (3, 8, 8)
            and f.split("test").masks is None
        )


def test_larger_objects_cover_more_pixels_and_key_their_own_cache(tmp_path):
    from datamodules.sims.push_scene import PUSHER_LABEL

    default, larger = tiny(tmp_path), tiny(tmp_path, object_scale=[2.0, 2.0], camera_distance=0.4)
    # the defaults are the settings (so the cache key) as before the options existed
    assert default.scene_settings == PushSceneSettings(image_size=16, action_noise=0.05)
    assert larger.scene_settings.object_scale_range == (2.0, 2.0)
    assert larger.scene_settings.camera[1] == 0.4
    assert default.cache.key != larger.cache.key
    fraction = []
    for settings in (default.scene_settings, larger.scene_settings):
        masks = generate(3, 2, seed=4, scene=settings)["masks"]
        fraction.append(((masks > 0) & (masks != PUSHER_LABEL)).mean())  # objects only
    assert fraction[1] > 1.3 * fraction[0], fraction


def test_without_antialiasing_every_pixel_shows_its_labelled_geom_and_keys_its_own_cache(tmp_path):
    """Multisampling blends an object's edge pixels with the table while the segmentation labels
    them object; ``antialias=False`` renders each pixel in its geom's colour. The default keeps
    the cache key it had before the option existed."""
    from datamodules.sims.push_scene import scene_xml
    from datamodules.sims.video_dataset import generation_settings

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import colour_ceiling

    sharp_settings = PushSceneSettings(image_size=16, simple=True, antialias=False)
    smooth = generate(3, 4, seed=5, scene=PushSceneSettings(image_size=16, simple=True))
    sharp = generate(3, 4, seed=5, scene=sharp_settings)
    assert np.array_equal(smooth["masks"], sharp["masks"])  # the same scenes, the same labels

    def blended_share(video):
        """Share of the objects' pixels lying less than halfway from the table's colour to their
        object's own (scripts/colour_ceiling.py's alpha): pixels that show mostly table."""
        frames = video["imgs"].reshape(-1, 16, 16, 3).astype(float) / 255.0
        alphas = [
            colour_ceiling.frame_scores(img, labels)[0]["objects"]
            for img, labels in zip(frames, video["masks"].reshape(-1, 16, 16))
        ]
        return (np.concatenate(alphas) < 0.5).mean()

    assert blended_share(smooth) > 0.04
    assert blended_share(sharp) < 0.02
    assert 'offsamples="0"' in scene_xml(sharp_settings)
    assert "offsamples" not in scene_xml(PushSceneSettings(simple=True))
    default, aliased = tiny(tmp_path), tiny(tmp_path, antialias=False)
    default_key = generation_settings(default.scene_settings, PushPolicySettings(), 4, 2, 8, 0)
    assert "antialias" not in default_key["scene"]
    assert not aliased.scene_settings.antialias and default.cache.key != aliased.cache.key


def test_pusher_colour_paints_every_pusher_pixel_and_keys_its_own_cache(tmp_path):
    """``pusher_rgb`` recolours the rod, palm and fingers and nothing else; the default keeps the
    cache key it had before the option existed; a colour out of range is refused by name."""
    from datamodules.sims.push_scene import PUSHER_LABEL, scene_xml
    from datamodules.sims.video_dataset import generation_settings

    orange = (1.0, 0.55, 0.0)
    plain = PushSceneSettings(image_size=16, simple=True, antialias=False)
    painted = PushSceneSettings(image_size=16, simple=True, antialias=False, pusher_rgb=orange)
    before, after = (generate(3, 4, seed=6, scene=s) for s in (plain, painted))
    assert np.array_equal(before["masks"], after["masks"])  # the same scenes, the same labels
    pusher = before["masks"] == PUSHER_LABEL
    assert pusher.sum() > 20
    old, new = (v["imgs"].astype(float) / 255.0 for v in (before, after))
    # near-black before; shaded orange after: red well above green, green well above blue
    assert old[pusher].max() < 0.2
    red, green, blue = new[pusher].T
    assert np.median(red) > 0.6 and np.all(red > green + 0.15) and np.all(green > blue + 0.15)
    assert np.array_equal(old[~pusher], new[~pusher])  # every other pixel as it was
    assert scene_xml(painted).count('rgba="1 0.55 0 1"') == 4  # rod, palm, two fingers
    default, coloured = tiny(tmp_path), tiny(tmp_path, pusher_rgb=list(orange))
    default_key = generation_settings(default.scene_settings, PushPolicySettings(), 4, 2, 8, 0)
    assert "pusher_rgb" not in default_key["scene"]
    assert coloured.scene_settings.pusher_rgb == orange
    assert default.cache.key != coloured.cache.key
    with pytest.raises(ValueError, match="data.pusher_rgb must be three values in"):
        tiny(tmp_path, pusher_rgb=[1.0, 0.5, 2.0])


def test_flat_lighting_draws_each_segment_in_one_colour_and_keys_its_own_cache(tmp_path):
    """``lighting="flat"`` (ambient light only) draws every pixel of a segment in the same colour,
    the table's its own rgba (0.62 grey), where the default lighting shades faces apart; the
    default keeps its MJCF and cache key; an unknown lighting is refused by name."""
    from datamodules.sims.push_scene import scene_xml
    from datamodules.sims.video_dataset import generation_settings

    def spreads(lighting):
        """Per episode and segment, the largest per-channel std of its pixels' colours (0-1)."""
        settings = PushSceneSettings(image_size=16, simple=True, antialias=False, lighting=lighting)
        video = generate(3, 4, seed=6, scene=settings)
        imgs, masks = video["imgs"].astype(float) / 255.0, video["masks"]
        out = {}
        for e in range(imgs.shape[1]):
            for label in np.unique(masks[:, e]).tolist():
                pixels = imgs[:, e][masks[:, e] == label]
                out[e, label] = (pixels.std(0).max(), pixels.mean(0))
        return out, masks

    lit, lit_masks = spreads("directional")
    flat, flat_masks = spreads("flat")
    assert np.array_equal(lit_masks, flat_masks)  # the same scenes, the same labels
    assert max(std for std, _ in flat.values()) < 0.01
    assert max(std for std, _ in lit.values()) > 0.05  # shaded faces differ
    tables = [mean for (_, label), (_, mean) in flat.items() if label == 0]
    assert np.allclose(tables, 0.62, atol=0.01)
    flat_settings = PushSceneSettings(simple=True, lighting="flat")
    assert 'ambient="1 1 1" diffuse="0 0 0"' in scene_xml(flat_settings)
    assert 'ambient="0.45 0.45 0.45"' in scene_xml(PushSceneSettings(simple=True))
    default, flattened = tiny(tmp_path), tiny(tmp_path, lighting="flat")
    default_key = generation_settings(default.scene_settings, PushPolicySettings(), 4, 2, 8, 0)
    assert "lighting" not in default_key["scene"]
    assert default.cache.key != flattened.cache.key
    with pytest.raises(ValueError, match="data.lighting must be one of directional, flat"):
        tiny(tmp_path, lighting="soft")
    with pytest.raises(ValueError, match="lighting must be one of 'directional', 'flat'"):
        PushSceneSettings(lighting="soft")
