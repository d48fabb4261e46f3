"""Generated terminal-airspace recordings as the aircraft track files
(:mod:`datamodules.formats.aircraft_tracks`: ``NN_tracks``, ``NN_flights``, ``NN_weather``,
``NN_recordingMeta`` per recording), so that generated and user-supplied tracks go through one
reader."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import pandas as pd

from datamodules.formats.aircraft_tracks import STYLE_COLUMNS, write_recording
from datamodules.sims.terminal_airspace import (
    TRACK_COLUMNS,
    AirspaceRecording,
    AirspaceSettings,
    simulate_airspace,
)

GENERATOR_VERSION = 2  # bump when the simulation or the conversion changes what is written


def generation_settings(settings: AirspaceSettings, seed: int) -> dict:
    """Everything the files depend on: the cache key (BlueSky's and OpenAP's versions included:
    their performance models fly the aircraft)."""
    from importlib.metadata import PackageNotFoundError, version

    versions = {}
    for package in ("bluesky-simulator", "openap"):
        try:
            versions[package] = version(package)
        except PackageNotFoundError:
            versions[package] = "missing"
    return {
        "airspace": asdict(settings),
        "seed": seed,
        "generator_version": GENERATOR_VERSION,
        **versions,
    }


def recording_tables(recording: AirspaceRecording, index: int):
    """``(tracks, flights, weather, meta)`` in the file format's columns."""
    tracks = pd.DataFrame(recording.tracks, columns=TRACK_COLUMNS)
    tracks[["frame", "id"]] = tracks[["frame", "id"]].astype(int)
    flights = pd.DataFrame(
        [
            {
                "id": f.id,
                "operation": f.operation,
                "aircraftType": f.aircraft_type,
                "runway": f.runway,
                "route": f.route,
                "ended": f.ended or "recording end",
                **{column: f.style[name] for name, column in STYLE_COLUMNS.items()},
            }
            for f in sorted(recording.flights.values(), key=lambda f: f.id)
        ]
    )
    weather = pd.DataFrame(
        recording.weather, columns=["time", "windSpeed", "windDirection", "visibility"]
    )
    meta = {
        "id": index,
        "frameRate": recording.settings.frame_rate,
        **recording.airport,
    }
    return tracks, flights, weather, meta


def write_airspace_recordings(
    settings: AirspaceSettings, seed: int, folder: Path, progress: bool = True
) -> None:
    """Recording k (from 1) is simulated with seed ``seed * 1000 + k``."""
    for k in range(1, settings.recordings + 1):
        recording = simulate_airspace(settings, seed * 1000 + k, progress=progress)
        write_recording(folder, k, *recording_tables(recording, k))
