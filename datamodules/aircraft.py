"""Aircraft scenes in terminal airspace for latent multi-agent AIRL (paper, sections 3 and 6.3).

By default the data are generated (BlueSky, :mod:`datamodules.sims.terminal_airspace`) and cached
as aircraft track files under ``<cache_dir>/aircraft-<key>/``; with ``tracks_dir`` pointing at a
folder of the documented files (:mod:`datamodules.formats.aircraft_tracks`), the same reader and
preprocessing load a user's own tracks.

Preprocessing (section 6.3): tracks in metres east / north / up of the airport, downsampled by
``frame_step``; a scene is a window of ``steps`` frames of one recording whose agents are all
aircraft alive at some frame of it, prenatal / alive / dead and the null state elsewhere (as the
highway scenes); its context vector is the weather in force at the window's first frame (wind
east and north, visibility, wind speed: :meth:`AircraftRecording.weather_at`).

Batches, B scenes padded to the batch's largest agent count N: ``state [B, T, N, 6]`` (x, y, z,
vx, vy, vz), ``action [B, T-1, N, 6]`` (s_t+1 - s_t where alive at both steps, the null action
elsewhere), ``alive``, ``ontology [B, T, N]``, ``train [B, N]`` (trajectories alive through the
window), ``takeoff [B, N]`` (FDE is reported on takeoffs, section 6.3), ``style [B, N, 3]``
(true pilot style, NaN if unknown), ``context [B, 4]`` (per scene: the weather), ``size [B, N,
2]`` zeros (aircraft are points; the model's encoders take sizes for vehicles' boxes).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import torch
from jsonargparse.typing import PositiveInt

from datamodules.formats.aircraft_tracks import (
    STYLE_COLUMNS,
    AircraftRecording,
    list_recordings,
    read_recording,
)
from datamodules.formats.file_set_cache import FileSetCache
from datamodules.sims.airspace_dataset import generation_settings, write_airspace_recordings
from datamodules.sims.terminal_airspace import AirspaceSettings
from datamodules.traffic import (
    RecordingSource,
    SceneLoaders,
    action_statistics,
    held_out_split,
)
from datamodules.traffic_scenes import ALIVE, NULL_VALUE, PRENATAL, AgentWindow, ontology_of

STATE_FIELDS = ("x", "y", "z", "vx", "vy", "vz")


@dataclass
class AircraftScene(AgentWindow):
    """One window: ``states [T, N, 6]``, ``ontology [T, N]``, ``train [N]``, ``takeoff [N]``,
    ``style [N, 3]`` (NaN where unknown), ``context [4]`` (weather), ``ids [N]``, ``recording``,
    ``first_frame``."""

    states: np.ndarray
    ontology: np.ndarray
    train: np.ndarray
    takeoff: np.ndarray
    style: np.ndarray
    context: np.ndarray
    ids: np.ndarray
    recording: int
    first_frame: int


def scenes_from_aircraft(
    recording: AircraftRecording, steps: int, frame_step: int, stride: int
) -> list[AircraftScene]:
    """Every window of ``steps`` downsampled frames, starting every ``stride`` of them."""
    tracks = recording.tracks
    frame = tracks["frame"].to_numpy(dtype=np.int64)
    ident = tracks["id"].to_numpy(dtype=np.int64)
    values = tracks[list(STATE_FIELDS)].to_numpy(dtype=np.float32)
    flights = recording.flights.set_index("id")
    takeoff_of = (flights["operation"] == "takeoff").to_dict()
    style_table = {
        name: flights[column].to_dict() if column in flights.columns else {}
        for name, column in STYLE_COLUMNS.items()
    }
    frames = np.arange(frame.min(), frame.max() + 1, frame_step) if len(frame) else []
    scenes = []
    for start in range(0, len(frames) - steps + 1, max(1, stride)):
        window = frames[start : start + steps]
        rows = np.flatnonzero(np.isin(frame, window))
        ids = np.unique(ident[rows])
        if len(ids) == 0:
            continue
        t, n = len(window), len(ids)
        ti = np.searchsorted(window, frame[rows])
        ai = np.searchsorted(ids, ident[rows])
        states = np.full((t, n, len(STATE_FIELDS)), NULL_VALUE, dtype=np.float32)
        alive = np.zeros((t, n), dtype=bool)
        states[ti, ai] = values[rows]
        alive[ti, ai] = True
        ontology = ontology_of(alive)
        style = np.array(
            [[style_table[name].get(i, np.nan) for name in STYLE_COLUMNS] for i in ids],
            dtype=np.float32,
        ).reshape(n, len(STYLE_COLUMNS))
        seconds = (window[0] - frame.min()) / recording.frame_rate
        scenes.append(
            AircraftScene(
                states=states,
                ontology=ontology,
                train=alive.all(0),
                takeoff=np.array([bool(takeoff_of.get(i, False)) for i in ids]),
                style=style,
                context=recording.weather_at(np.array([seconds]))[0].astype(np.float32),
                ids=ids,
                recording=recording.index,
                first_frame=int(window[0]),
            )
        )
    return scenes


def collate_aircraft(scenes: list[AircraftScene]) -> dict[str, torch.Tensor]:
    """Pad B scenes to the largest agent count among them (padding agents are never alive)."""
    b, t = len(scenes), scenes[0].states.shape[0]
    n, f = max(s.num_agents for s in scenes), len(STATE_FIELDS)
    state = torch.full((b, t, n, f), NULL_VALUE)
    ontology = torch.full((b, t, n), PRENATAL, dtype=torch.int8)
    train = torch.zeros(b, n, dtype=torch.bool)
    takeoff = torch.zeros(b, n, dtype=torch.bool)
    style = torch.full((b, n, len(STYLE_COLUMNS)), float("nan"))
    for i, s in enumerate(scenes):
        m = s.num_agents
        state[i, :, :m] = torch.from_numpy(s.states)
        ontology[i, :, :m] = torch.from_numpy(s.ontology)
        train[i, :m] = torch.from_numpy(s.train)
        takeoff[i, :m] = torch.from_numpy(s.takeoff)
        style[i, :m] = torch.from_numpy(s.style)
    alive = ontology == ALIVE
    both = alive[:, 1:] & alive[:, :-1]
    action = torch.where(both[..., None], state[:, 1:] - state[:, :-1], torch.tensor(NULL_VALUE))
    return {
        "state": state,
        "action": action,
        "alive": alive,
        "ontology": ontology,
        "train": train,
        "takeoff": takeoff,
        "style": style,
        "context": torch.from_numpy(np.stack([s.context for s in scenes])),
        "size": torch.zeros(b, n, 2),  # aircraft are points: no bounding boxes
    }


class AircraftDataModule(RecordingSource, SceneLoaders, pl.LightningDataModule):
    """Aircraft scenes around one airport, generated in BlueSky or read from track files.

    Args:
        tracks_dir: a folder of aircraft track files (``NN_tracks.csv`` or ``.parquet``,
            ``NN_flights``, ``NN_weather``, ``NN_recordingMeta``; columns in
            ``datamodules/formats/aircraft_tracks.py``); None generates into ``cache_dir``.
        recordings: recordings to generate.
        duration: seconds recorded per generated recording.
        departure_rate: departures per hour (Poisson).
        arrival_rate: arrivals per hour (Poisson).
        airport: ICAO code of the generated airport (BlueSky's navigation database).
        frame_rate: Hz of the generated tracks.
        seed: generation seed.
        steps: frames per scene after downsampling.
        frame_step: keep every k-th frame (1 Hz / k for generated data).
        scene_stride: scenes start every that many downsampled frames.
        val_recordings: recordings held out for validation, the ones before the test recordings.
        test_recordings: recordings held out for the test: the last ones.
        batch_size: scenes per batch.
        cache_dir: cache root of generated data (``cache_dir/aircraft-<key>/``).
    """

    #: the pilot-style parameters of ``batch["style"]``'s last axis, in order
    style_names = tuple(STYLE_COLUMNS)
    #: x, y, z, vx, vy, vz
    state_dim = len(STATE_FIELDS)
    #: the weather: wind east, wind north, visibility, wind speed
    context_dim = 4

    def __init__(
        self,
        tracks_dir: str | None = None,
        recordings: PositiveInt = 4,
        duration: float = 3600.0,
        departure_rate: float = 20.0,
        arrival_rate: float = 20.0,
        airport: str = "KJFK",
        frame_rate: float = 1.0,
        seed: int = 0,
        steps: PositiveInt = 20,
        frame_step: PositiveInt = 10,
        scene_stride: PositiveInt = 5,
        val_recordings: PositiveInt = 1,
        test_recordings: PositiveInt = 1,
        batch_size: PositiveInt = 8,
        cache_dir: str = "data",
    ) -> None:
        super().__init__()
        if tracks_dir is None and val_recordings + test_recordings >= recordings:
            raise ValueError(
                f"data.val_recordings + data.test_recordings = {val_recordings} + {test_recordings} "
                f"must be below data.recordings={recordings} (some must remain for training)"
            )
        self.save_hyperparameters(logger=False)
        self.settings = AirspaceSettings(
            airport=airport,
            departure_rate=departure_rate,
            arrival_rate=arrival_rate,
            duration=duration,
            recordings=recordings,
            frame_rate=frame_rate,
        )
        if tracks_dir is None:
            self.settings.validate()  # bad settings fail here, before any simulation
        self.cache = (
            None
            if tracks_dir
            else FileSetCache(Path(cache_dir), "aircraft", generation_settings(self.settings, seed))
        )
        self.scenes: dict[str, list[AircraftScene]] = {}
        self.action_mean: torch.Tensor | None = None
        self.action_std: torch.Tensor | None = None

    user_folder = "tracks_dir"
    folder_kind = "aircraft"

    def write_recordings(self, folder: Path) -> None:
        write_airspace_recordings(self.settings, self.hparams.seed, folder)

    list_recordings = staticmethod(list_recordings)

    def setup(self, stage: str | None = None) -> None:
        if self.scenes:
            return
        h = self.hparams
        if self.cache is not None:
            self.cache.verify()
        indices = [i for i, _ in list_recordings(self.data_folder)]
        split = held_out_split(indices, h.val_recordings, h.test_recordings, self.data_folder)
        for name, chosen in split.items():
            scenes = []
            for index in chosen:
                recording = read_recording(self.data_folder, index)
                scenes += scenes_from_aircraft(recording, h.steps, h.frame_step, h.scene_stride)
            if not scenes:
                raise ValueError(
                    f"{self.data_folder}: no scenes of {h.steps} x {h.frame_step} frames in "
                    f"recordings {chosen}; lower data.steps or data.frame_step"
                )
            self.scenes[name] = scenes
        self.action_mean, self.action_std = action_statistics(self.scenes["train"])

    def collate(self, scenes: list[AircraftScene]) -> dict[str, torch.Tensor]:
        return collate_aircraft(scenes)
