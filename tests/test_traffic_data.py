"""Highway traffic data: the highway-env generator, the HighD files it writes and reads back, the
scene tensors (birth, death, null states, actions), DHW / TTC, the cache and the batching."""

import re

import numpy as np
import pandas as pd
import pytest
import torch

from datamodules.formats.dataset_cache import CorruptCacheError
from datamodules.formats.file_set_cache import FileSetCache
from datamodules.formats.highd import (
    RECORDING_META_COLUMNS,
    TRACKS_COLUMNS,
    TRACKS_META_COLUMNS,
    HighDFormatError,
    read_recording,
    write_recording,
)
from datamodules.sims.highway_traffic import TrafficSettings, simulate_recording
from datamodules.sims.traffic_to_highd import highd_tables
from datamodules.traffic import TrafficDataModule
from datamodules.traffic_scenes import (
    ALIVE,
    DEAD,
    NULL_VALUE,
    PRENATAL,
    scenes_from_recording,
    shared_frame,
)
from lightning_modules.metrics.traffic import headways

TINY = TrafficSettings(section_length=200.0, warmup=15.0, duration=12.0, flow=1.0, recordings=1)


@pytest.fixture(scope="module")
def recording_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("highd")
    recording = simulate_recording(TINY, seed=3, progress=False)
    write_recording(folder, 1, *highd_tables(recording, 1))
    return folder, recording


def test_generator_is_a_birth_death_process_with_per_driver_styles(recording_folder):
    _, recording = recording_folder
    assert recording.alive_per_frame.min() >= 3 and recording.alive_per_frame.std() > 0
    styles = np.array([[v.style[k] for k in sorted(v.style)] for v in recording.vehicles.values()])
    # every style varies by driver
    assert len(recording.vehicles) > 10 and (styles.std(axis=0) > 0).all()


def test_written_files_follow_highd_and_round_trip_through_the_reader(recording_folder):
    folder, recording = recording_folder
    tracks, meta, rec_meta = highd_tables(recording, 1)
    back = read_recording(folder, 1)
    assert list(back.tracks.columns) == list(TRACKS_COLUMNS)
    assert list(back.tracks_meta.columns[: len(TRACKS_META_COLUMNS)]) == list(TRACKS_META_COLUMNS)
    assert {
        "styleDesiredSpeed",
        "styleTimeHeadway",
        "stylePoliteness",
        "styleLaneChangeGain",
        "crashed",
    } <= set(back.tracks_meta.columns)
    assert list(pd.read_csv(folder / "01_recordingMeta.csv").columns) == list(
        RECORDING_META_COLUMNS
    )
    pd.testing.assert_frame_equal(
        back.tracks, tracks.reset_index(drop=True), check_dtype=False, atol=1e-3, rtol=0
    )
    pd.testing.assert_frame_equal(
        back.tracks_meta[meta.columns], meta, check_dtype=False, atol=1e-3, rtol=0
    )
    assert back.tracks["frame"].min() == 1 and back.frame_rate == 25
    np.testing.assert_allclose(back.lane_markings("lower"), [10.0, 14.0, 18.0, 22.0])
    # per-track meta agrees with the per-frame rows
    counts = back.tracks.groupby("id").size()
    assert (back.tracks_meta.set_index("id").loc[counts.index, "numFrames"] == counts).all()


def test_a_hand_written_file_with_a_missing_column_names_the_file_and_the_column(
    tmp_path, recording_folder
):
    folder, _ = recording_folder
    for name in ("01_tracksMeta.csv", "01_recordingMeta.csv"):
        (tmp_path / name).write_bytes((folder / name).read_bytes())
    pd.DataFrame(
        {
            "frame": [1, 2],
            "id": [1, 1],
            "x": [0.0, 1.0],
            "y": [12.0, 12.0],
            "width": [4.5, 4.5],
            "height": [1.8, 1.8],
            "yVelocity": [0.0, 0.0],
            "laneId": [2, 2],
        }
    ).to_csv(tmp_path / "01_tracks.csv", index=False)
    with pytest.raises(HighDFormatError, match=r"01_tracks\.csv: missing column\(s\) xVelocity"):
        read_recording(tmp_path, 1)
    bad = pd.read_csv(folder / "01_tracks.csv")
    bad["laneId"] = "left"
    bad.to_csv(tmp_path / "01_tracks.csv", index=False)
    with pytest.raises(HighDFormatError, match="column laneId must be numeric"):
        read_recording(tmp_path, 1)
    with pytest.raises(HighDFormatError, match="02_tracks.csv: missing"):
        read_recording(tmp_path, 2)


@pytest.mark.parametrize(
    "value, words",
    [
        ("nan", "is empty (or NaN) in 1 row(s), first at line 5 (data row 3)"),
        ("inf", "is not finite (inf) in 1 row(s), first at line 5"),
        ("-inf", "is not finite (-inf) in 1 row(s), first at line 5"),
    ],
)
def test_a_tracks_file_with_a_non_finite_value_names_the_file_column_and_line(
    tmp_path, recording_folder, value, words
):
    folder, _ = recording_folder
    for name in ("01_tracksMeta.csv", "01_recordingMeta.csv"):
        (tmp_path / name).write_bytes((folder / name).read_bytes())
    lines = (folder / "01_tracks.csv").read_text().splitlines()
    header = lines[0].split(",")
    row = lines[4].split(",")  # line 5 of the file
    row[header.index("xVelocity")] = value
    lines[4] = ",".join(row)
    (tmp_path / "01_tracks.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(
        HighDFormatError, match=rf"01_tracks\.csv: column xVelocity {re.escape(words)}"
    ):
        read_recording(tmp_path, 1)


def test_a_tracks_file_with_a_repeated_frame_and_id_is_refused_naming_both_lines(
    tmp_path, recording_folder
):
    folder, _ = recording_folder
    for name in ("01_tracksMeta.csv", "01_recordingMeta.csv"):
        (tmp_path / name).write_bytes((folder / name).read_bytes())
    lines = (folder / "01_tracks.csv").read_text().splitlines()
    frame, vehicle = lines[3].split(",")[:2]
    # line 4 again at the end
    (tmp_path / "01_tracks.csv").write_text("\n".join([*lines, lines[3]]) + "\n")
    with pytest.raises(
        HighDFormatError,
        match=rf"1 repeated \(frame, id\) row\(s\); the first is frame {frame}, id "
        rf"{vehicle} at line {len(lines) + 1}, already given at line 4",
    ):
        read_recording(tmp_path, 1)


def test_birth_and_death_are_in_the_masks_exactly_where_the_tracks_start_and_end(recording_folder):
    folder, _ = recording_folder
    back = read_recording(folder, 1)
    scenes = scenes_from_recording(
        back,
        steps=10,
        frame_step=5,
        stride=3,
        lane_change_fraction=0.0,
        rng=np.random.default_rng(0),
    )
    meta = back.tracks_meta.set_index("id")
    checked = 0
    for scene in scenes:
        frames = scene.first_frame + 5 * np.arange(scene.states.shape[0])
        for a, vid in enumerate(scene.ids):
            first, last = meta.loc[vid, "initialFrame"], meta.loc[vid, "finalFrame"]
            expected = np.where(frames < first, PRENATAL, np.where(frames > last, DEAD, ALIVE))
            np.testing.assert_array_equal(scene.ontology[:, a], expected)
            assert (scene.states[scene.ontology[:, a] != ALIVE, a] == NULL_VALUE).all()
            checked += 1
    assert (
        checked > 50
        and any((s.ontology == PRENATAL).any() for s in scenes)
        and any((s.ontology == DEAD).any() for s in scenes)
    )


def test_project_dhw_and_ttc_agree_with_the_generators_columns(recording_folder):
    folder, _ = recording_folder
    back = read_recording(folder, 1)
    cols, markings = shared_frame(back, 2)
    frames = np.unique(cols["frame"])
    ours_dhw, ours_ttc, theirs_dhw, theirs_ttc = [], [], [], []
    t = back.tracks
    for f in frames[::2]:
        rows = np.flatnonzero(cols["frame"] == f)
        state = torch.tensor(
            np.stack([cols["x"][rows], cols["y"][rows], cols["vx"][rows], cols["vy"][rows]], -1)
        )
        dhw, ttc, _ = headways(
            state,
            torch.ones(len(rows), dtype=torch.bool),
            torch.tensor(cols["length"][rows]),
            torch.tensor(markings),
        )
        ours_dhw.append(dhw.numpy())
        ours_ttc.append(ttc.numpy())
        written = t[t["frame"] == f].set_index("id").loc[cols["id"][rows]]
        theirs_dhw.append(written["dhw"].to_numpy())
        theirs_ttc.append(written["ttc"].to_numpy())
    ours_dhw, ours_ttc = np.concatenate(ours_dhw), np.concatenate(ours_ttc)
    theirs_dhw, theirs_ttc = np.concatenate(theirs_dhw), np.concatenate(theirs_ttc)
    # the simulator counts a vehicle in two lanes while it changes lanes; we use its centre's lane
    assert (np.isfinite(ours_dhw) == (theirs_dhw > 0)).mean() > 0.95
    defined = np.isfinite(ours_dhw) & (theirs_dhw > 0)
    assert defined.sum() > 100
    agree = np.abs(ours_dhw[defined] - theirs_dhw[defined]) < 0.01
    assert agree.mean() > 0.95
    both_ttc = np.isfinite(ours_ttc) & (theirs_ttc > 0) & defined
    assert both_ttc.sum() > 10
    np.testing.assert_allclose(np.median(ours_ttc[both_ttc] / theirs_ttc[both_ttc]), 1.0, atol=1e-3)


def test_file_cache_detects_corruption_regenerates_and_keys_on_settings(tmp_path, capsys):
    calls = []

    def generate(folder):
        calls.append(folder)
        (folder / "01_tracks.csv").write_text("frame,id\n1,1\n")

    cache = FileSetCache(tmp_path, "traffic", {"flow": 1.0})
    cache.ensure(generate)
    assert cache.is_valid() and len(calls) == 1
    cache.ensure(generate)
    assert len(calls) == 1  # valid: not regenerated
    (cache.folder / "01_tracks.csv").write_text("frame,id\n1,2\n")
    with pytest.raises(CorruptCacheError, match="checksum"):
        cache.verify()
    cache.ensure(generate)
    assert len(calls) == 2 and cache.is_valid()
    assert (
        f"cache {cache.folder} is damaged ({cache.folder / '01_tracks.csv'}: checksum does not match"
        in (capsys.readouterr().err)
    )
    assert not any(p.name.endswith(".partial") for p in tmp_path.iterdir())
    assert FileSetCache(tmp_path, "traffic", {"flow": 2.0}).folder != cache.folder


def test_datamodule_batches_scenes_with_masks_actions_and_little_padding(tmp_path):
    dm = TrafficDataModule(
        recordings=3,
        duration=12.0,
        section_length=200.0,
        flow=1.0,
        steps=8,
        frame_step=5,
        scene_stride=1,
        batch_size=4,
        cache_dir=str(tmp_path),
    )
    dm.prepare_data()
    dm.setup()
    assert set(dm.scenes) == {"train", "val", "test"}
    # one recording each: validation (checkpoint selection) and test never share a scene
    recordings = {name: {sc.recording for sc in scenes} for name, scenes in dm.scenes.items()}
    assert recordings == {"train": {1}, "val": {2}, "test": {3}}
    with pytest.raises(ValueError, match=r"data.val_recordings \+ data.test_recordings"):
        TrafficDataModule(recordings=2)
    np.testing.assert_allclose(dm.context.numpy(), [0.0, 4.0, 8.0, 12.0])
    padded, used = 0, 0
    for batch in dm.train_dataloader():
        b, t, n, _ = batch["state"].shape
        assert batch["action"].shape == (b, t - 1, n, 4) and batch["alive"].shape == (b, t, n)
        both = batch["alive"][:, 1:] & batch["alive"][:, :-1]
        torch.testing.assert_close(
            batch["action"][both], (batch["state"][:, 1:] - batch["state"][:, :-1])[both]
        )
        assert (batch["action"][~both] == NULL_VALUE).all()
        assert (batch["state"][~batch["alive"]] == NULL_VALUE).all()
        assert not (batch["train"] & ~batch["alive"].all(1)).any()  # trained trajectories are whole
        agents = (batch["ontology"] != PRENATAL).any(1) | batch["alive"].any(1)
        padded += b * n
        used += int(agents.sum())
    assert used / padded > 0.9  # batching by agent count keeps padding small


def test_a_missing_highd_folder_fails_before_any_work(tmp_path):
    dm = TrafficDataModule(highd_dir=str(tmp_path / "nowhere"))
    with pytest.raises(HighDFormatError, match="not a directory; point data.highd_dir"):
        dm.prepare_data()


def test_entry_speed_sets_the_speed_a_car_is_born_at_and_enters_the_cache_key_only_when_set():
    from datamodules.sims.traffic_dataset import generation_settings

    slow = TrafficSettings(
        section_length=200.0,
        warmup=5.0,
        duration=10.0,
        flow=1.0,
        recordings=1,
        entry_speed=(15, 16),
    )
    recording = simulate_recording(slow, seed=3, progress=False)
    frames = recording.frames
    births = [frames[frames[:, 1] == i][0] for i in np.unique(frames[:, 1])]
    born_in_view = [
        row for row in births if row[0] > frames[:, 0].min()
    ]  # first frame: warm-up cars
    assert len(born_in_view) >= 5
    # at most one 25 Hz step of IDM acceleration (<= 6 m/s^2) above the range's top
    assert max(row[4] for row in born_in_view) <= 16.0 + 6.0 / 25 + 1e-6
    # while the drivers' desired speeds are all above it
    assert min(v.style["desired_speed"] for v in recording.vehicles.values()) > 16.0
    assert "entry_speed" not in generation_settings(TINY, 0)["traffic"]  # older caches stay valid
    assert generation_settings(slow, 0)["traffic"]["entry_speed"] == (15, 16)
    with pytest.raises(ValueError, match="entry_speed"):
        TrafficSettings(entry_speed=(20.0, 10.0)).validate()
