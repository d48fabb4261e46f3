"""Aircraft tracks around one airport: the file format of the MA-AIRL paper's second data set
(section 6.3: takeoffs and landings within 40 km laterally and 3 km in altitude of the airport,
velocities by differences, joined with hourly weather as the context vector).

Point a reader at a folder holding, per recording ``NN`` (two digits, from 01), either as CSV or
as Parquet (``.parquet`` instead of ``.csv``; the tracks file decides, the others follow it):

``NN_tracks.csv`` -- one row per aircraft and frame:
    ``frame`` (int, from 1, at the recording's ``frameRate``), ``id`` (int, from 1),
    ``x``, ``y``, ``z`` (metres east, north and up of the airport reference point: ``z`` is
    height above the airport's elevation), ``vx``, ``vy``, ``vz`` (m/s in the same axes).
``NN_flights.csv`` -- one row per aircraft:
    ``id``, ``operation`` (``takeoff`` or ``landing``: FDE is reported on takeoffs, section 6.3);
    optional ``aircraftType`` (ICAO type designator), ``runway`` and, for generated data, the
    pilot's true style ``styleClimbRate`` (m/s), ``styleTurnPoint`` (m), ``styleSpeedScale``.
``NN_weather.csv`` -- hourly (or finer) rows covering the whole recording:
    ``time`` (seconds from the recording's first frame), ``windSpeed`` (m/s),
    ``windDirection`` (degrees, where the wind blows from, 0-360), ``visibility`` (m).
``NN_recordingMeta.csv`` -- one row:
    ``id``, ``frameRate`` (Hz), ``airport`` (ICAO code), ``latitude``, ``longitude`` (degrees),
    ``elevation`` (m).

Every file and column a model needs is checked on opening; an error names the file, the column
and the first bad line.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from datamodules.formats.table_checks import check_unique_rows, read_table, row_name

TRACKS_COLUMNS = ("frame", "id", "x", "y", "z", "vx", "vy", "vz")
FLIGHTS_COLUMNS = ("id", "operation")
WEATHER_COLUMNS = ("time", "windSpeed", "windDirection", "visibility")
RECORDING_META_COLUMNS = ("id", "frameRate", "airport", "latitude", "longitude", "elevation")
STYLE_COLUMNS = {
    "climb_rate": "styleClimbRate",
    "turn_point": "styleTurnPoint",
    "speed_scale": "styleSpeedScale",
}
OPERATIONS = ("takeoff", "landing")
FILES = ("tracks", "flights", "weather", "recordingMeta")


class AircraftFormatError(ValueError):
    """An aircraft track file is missing, or lacks a column, or holds values of the wrong kind."""


@dataclass
class AircraftRecording:
    index: int
    tracks: pd.DataFrame
    flights: pd.DataFrame
    weather: pd.DataFrame
    meta: pd.Series

    @property
    def frame_rate(self) -> float:
        return float(self.meta["frameRate"])

    def weather_at(self, seconds: np.ndarray) -> np.ndarray:
        """``[len(seconds), 4]`` context vectors (wind east, wind north (m/s, the direction the air
        moves to), visibility (km), wind speed (m/s)) from the weather row in force at each time
        (the latest row at or before it)."""
        times = self.weather["time"].to_numpy(dtype=float)
        rows = np.clip(np.searchsorted(times, seconds, side="right") - 1, 0, len(times) - 1)
        speed = self.weather["windSpeed"].to_numpy(dtype=float)[rows]
        towards = np.deg2rad(self.weather["windDirection"].to_numpy(dtype=float)[rows] + 180.0)
        visibility = self.weather["visibility"].to_numpy(dtype=float)[rows] / 1000.0
        return np.stack([speed * np.sin(towards), speed * np.cos(towards), visibility, speed], -1)


def recording_files(folder: Path, index: int, suffix: str = ".csv") -> dict[str, Path]:
    return {kind: folder / f"{index:02d}_{kind}{suffix}" for kind in FILES}


def list_recordings(folder: str | Path) -> list[tuple[int, str]]:
    """``(index, suffix)`` of the recordings in ``folder`` (those with an ``NN_tracks`` file)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise AircraftFormatError(
            f"{folder}: not a directory; point data.tracks_dir at the folder of NN_tracks.csv files"
        )
    found = sorted(
        (int(m.group(1)), m.group(2))
        for p in folder.iterdir()
        if (m := re.fullmatch(r"(\d+)_tracks(\.csv|\.parquet)", p.name))
    )
    if not found:
        raise AircraftFormatError(
            f"{folder}: no NN_tracks.csv or NN_tracks.parquet files (see "
            "datamodules/formats/aircraft_tracks.py for the columns)"
        )
    return found


def read_recording(folder: str | Path, index: int) -> AircraftRecording:
    """Read and check one recording; errors name the file and the column."""
    folder = Path(folder)
    suffix = ".parquet" if (folder / f"{index:02d}_tracks.parquet").is_file() else ".csv"
    files = recording_files(folder, index, suffix)
    need = f"every recording needs {', '.join(p.name for p in files.values())}"
    tracks = read_table(
        files["tracks"], TRACKS_COLUMNS, AircraftFormatError, "aircraft tracks", missing_hint=need
    )
    check_unique_rows(
        tracks, ("frame", "id"), files["tracks"], AircraftFormatError, "aircraft and frame"
    )
    flights = read_table(
        files["flights"],
        FLIGHTS_COLUMNS,
        AircraftFormatError,
        "aircraft flights",
        ("operation",),
        need,
    )
    weather = read_table(
        files["weather"], WEATHER_COLUMNS, AircraftFormatError, "weather", (), need
    )
    meta = read_table(
        files["recordingMeta"],
        RECORDING_META_COLUMNS,
        AircraftFormatError,
        "recording meta",
        ("airport",),
        need,
    )
    if len(meta) != 1:
        raise AircraftFormatError(f"{files['recordingMeta']}: expected one row, found {len(meta)}")
    meta = meta.iloc[0]
    if not meta["frameRate"] > 0:
        raise AircraftFormatError(
            f"{files['recordingMeta']}: column frameRate must be > 0, got {meta['frameRate']}"
        )
    _check_flights(flights, tracks, files)
    _check_weather(weather, files["weather"])
    return AircraftRecording(index, tracks, flights, weather, meta)


def _check_flights(flights: pd.DataFrame, tracks: pd.DataFrame, files: dict[str, Path]) -> None:
    path = files["flights"]
    bad = np.flatnonzero(~flights["operation"].isin(OPERATIONS).to_numpy())
    if len(bad):
        raise AircraftFormatError(
            f"{path}: column operation must be one of {', '.join(OPERATIONS)}, found "
            f"{flights['operation'].iloc[bad[0]]!r} at {row_name(path, bad[0], False)}"
        )
    check_unique_rows(flights, ("id",), path, AircraftFormatError, "aircraft")
    unknown = sorted(int(i) for i in set(tracks["id"].unique()) - set(flights["id"]))
    if unknown:
        raise AircraftFormatError(
            f"{files['tracks']}: ids {unknown[:5]} have no row in {path.name}; every aircraft "
            "needs its operation"
        )


def _check_weather(weather: pd.DataFrame, path: Path) -> None:
    times = weather["time"].to_numpy(dtype=float)
    if len(times) == 0:
        raise AircraftFormatError(f"{path}: no rows; the weather must cover the recording")
    if (np.diff(times) <= 0).any():
        row = int(np.flatnonzero(np.diff(times) <= 0)[0]) + 1
        raise AircraftFormatError(
            f"{path}: column time must increase from row to row, not at {row_name(path, row, False)}"
        )
    if times[0] > 0:  # from the first row on, each row holds until the next (the last to the end)
        raise AircraftFormatError(
            f"{path}: the first row is at time {times[0]} s, after the recording's start (0 s); "
            "the weather must cover the whole recording"
        )
    direction = weather["windDirection"].to_numpy(dtype=float)
    for column, ok in (
        ("windDirection", (direction >= 0) & (direction <= 360)),
        ("windSpeed", weather["windSpeed"].to_numpy(dtype=float) >= 0),
        ("visibility", weather["visibility"].to_numpy(dtype=float) >= 0),
    ):
        if not ok.all():
            row = int(np.flatnonzero(~ok)[0])
            limits = "in [0, 360] degrees" if column == "windDirection" else ">= 0"
            raise AircraftFormatError(
                f"{path}: column {column} must be {limits}, found {weather[column].iloc[row]} at "
                f"{row_name(path, row, False)}"
            )


def write_recording(
    folder: str | Path,
    index: int,
    tracks: pd.DataFrame,
    flights: pd.DataFrame,
    weather: pd.DataFrame,
    meta: dict,
    suffix: str = ".csv",
) -> dict[str, Path]:
    """Write the four files (documented columns first, extra columns after them; a table may lack
    documented columns, which the reader then names)."""
    folder = Path(folder)
    files = recording_files(folder, index, suffix)
    tables = {
        "tracks": (tracks, TRACKS_COLUMNS),
        "flights": (flights, FLIGHTS_COLUMNS),
        "weather": (weather, WEATHER_COLUMNS),
        "recordingMeta": (pd.DataFrame([meta]), RECORDING_META_COLUMNS),
    }
    for kind, (frame, columns) in tables.items():
        first = [c for c in columns if c in frame.columns]
        ordered = frame[[*first, *[c for c in frame.columns if c not in columns]]]
        if suffix == ".parquet":
            ordered.to_parquet(files[kind], index=False)
        else:
            # millimetres and mm/s; the airport's latitude and longitude to about 1 cm
            precision = "%.7f" if kind == "recordingMeta" else "%.3f"
            ordered.to_csv(files[kind], index=False, float_format=precision)
    return files
