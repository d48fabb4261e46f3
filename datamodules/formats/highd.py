"""The HighD file schema (highd-dataset.com, format v1.0): per recording ``NN_tracks.csv``,
``NN_tracksMeta.csv`` and ``NN_recordingMeta.csv``.

HighD conventions kept here:
* frames count from 1 at ``frameRate`` (25 Hz); vehicle ids count from 1 within a recording;
* ``x``, ``y`` are the upper-left corner of the bounding box in metres, image-style axes (y down);
  ``width`` is the vehicle's length along x and ``height`` its width;
* ``drivingDirection`` 1 drives towards -x on the upper lanes, 2 towards +x on the lower lanes;
* neighbour ids (preceding, following, left/right preceding/alongside/following) are 0 for none;
  ``dhw`` (bumper-to-bumper gap to the preceding vehicle, m), ``thw`` (dhw / speed, s) and
  ``ttc`` (dhw / closing speed, s) are 0 when undefined (no preceding vehicle, not closing in);
* lane markings are ``;``-separated y positions in the recording meta; lane ids number the lanes
  from the top of the image, starting at 2 (HighD leaves 1 for the upper road edge).

Extra ``tracksMeta`` columns written by the simulator (a reader of real HighD ignores their absence):
``styleDesiredSpeed``, ``styleTimeHeadway``, ``stylePoliteness``, ``styleLaneChangeGain``, ``crashed``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from datamodules.formats.table_checks import check_unique_rows, read_table

TRACKS_COLUMNS = (
    "frame",
    "id",
    "x",
    "y",
    "width",
    "height",
    "xVelocity",
    "yVelocity",
    "xAcceleration",
    "yAcceleration",
    "frontSightDistance",
    "backSightDistance",
    "dhw",
    "thw",
    "ttc",
    "precedingXVelocity",
    "precedingId",
    "followingId",
    "leftPrecedingId",
    "leftAlongsideId",
    "leftFollowingId",
    "rightPrecedingId",
    "rightAlongsideId",
    "rightFollowingId",
    "laneId",
)
TRACKS_META_COLUMNS = (
    "id",
    "width",
    "height",
    "initialFrame",
    "finalFrame",
    "numFrames",
    "class",
    "drivingDirection",
    "traveledDistance",
    "minXVelocity",
    "maxXVelocity",
    "meanXVelocity",
    "minDHW",
    "minTHW",
    "minTTC",
    "numLaneChanges",
)
RECORDING_META_COLUMNS = (
    "id",
    "frameRate",
    "locationId",
    "speedLimit",
    "month",
    "weekDay",
    "startTime",
    "duration",
    "totalDrivenDistance",
    "totalDrivenTime",
    "numVehicles",
    "numCars",
    "numTrucks",
    "upperLaneMarkings",
    "lowerLaneMarkings",
)
STYLE_COLUMNS = {
    "desired_speed": "styleDesiredSpeed",
    "time_headway": "styleTimeHeadway",
    "politeness": "stylePoliteness",
    "lane_change_gain": "styleLaneChangeGain",
}
# columns a model needs; the reader checks them (the rest of HighD's columns are optional)
REQUIRED = {
    "tracks": ("frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity", "laneId"),
    "tracksMeta": (
        "id",
        "width",
        "height",
        "initialFrame",
        "finalFrame",
        "class",
        "drivingDirection",
    ),
    "recordingMeta": ("id", "frameRate", "upperLaneMarkings", "lowerLaneMarkings"),
}
FILE_SUFFIX = {
    "tracks": "_tracks.csv",
    "tracksMeta": "_tracksMeta.csv",
    "recordingMeta": "_recordingMeta.csv",
}


class HighDFormatError(ValueError):
    """A HighD-style file is missing, or lacks a column, or holds values of the wrong kind."""


@dataclass
class HighDRecording:
    index: int
    tracks: pd.DataFrame
    tracks_meta: pd.DataFrame
    recording_meta: pd.Series

    @property
    def frame_rate(self) -> float:
        return float(self.recording_meta["frameRate"])

    def lane_markings(self, which: str) -> np.ndarray:
        """``upper`` or ``lower`` lane markings (y, metres), empty when that side has no lanes."""
        text = self.recording_meta[f"{which}LaneMarkings"]
        if not isinstance(text, str) or not text.strip():
            return np.zeros(0)
        return np.array([float(v) for v in text.split(";") if v.strip()])


def recording_files(folder: Path, index: int) -> dict[str, Path]:
    return {kind: folder / f"{index:02d}{suffix}" for kind, suffix in FILE_SUFFIX.items()}


def list_recordings(folder: str | Path) -> list[int]:
    """Indices of the recordings in a HighD ``data/`` folder (those with a ``NN_tracks.csv``)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise HighDFormatError(
            f"{folder}: not a directory; point data.highd_dir at HighD's data/ folder"
        )
    found = sorted(
        int(m.group(1))
        for p in folder.iterdir()
        if (m := re.fullmatch(r"(\d+)_tracks\.csv", p.name))
    )
    if not found:
        raise HighDFormatError(
            f"{folder}: no NN_tracks.csv files; point data.highd_dir at HighD's data/ folder"
        )
    return found


def _read_csv(path: Path, kind: str) -> pd.DataFrame:
    return read_table(
        path,
        REQUIRED[kind],
        HighDFormatError,
        f"HighD {kind}",
        text_columns=("class", "upperLaneMarkings", "lowerLaneMarkings"),
        missing_hint=f"every recording needs {', '.join(FILE_SUFFIX.values())}",
    )


def read_recording(folder: str | Path, index: int) -> HighDRecording:
    """Read and check one recording; errors name the file and the column."""
    files = recording_files(Path(folder), index)
    tracks = _read_csv(files["tracks"], "tracks")
    check_unique_rows(tracks, ("frame", "id"), files["tracks"], HighDFormatError)
    meta = _read_csv(files["tracksMeta"], "tracksMeta")
    recording = _read_csv(files["recordingMeta"], "recordingMeta")
    if len(recording) != 1:
        raise HighDFormatError(
            f"{files['recordingMeta']}: expected one row, found {len(recording)}"
        )
    unknown = set(tracks["id"].unique()) - set(meta["id"])
    if unknown:
        raise HighDFormatError(
            f"{files['tracks']}: ids {sorted(unknown)[:5]} have no row in {files['tracksMeta'].name}"
        )
    bad_direction = ~meta["drivingDirection"].isin([1, 2])
    if bad_direction.any():
        raise HighDFormatError(f"{files['tracksMeta']}: column drivingDirection must be 1 or 2")
    return HighDRecording(index, tracks, meta, recording.iloc[0])


def write_recording(
    folder: str | Path,
    index: int,
    tracks: pd.DataFrame,
    tracks_meta: pd.DataFrame,
    recording_meta: dict,
) -> dict[str, Path]:
    """Write the three CSV files (columns in HighD's order, extra columns after them)."""
    files = recording_files(Path(folder), index)
    ordered = lambda df, cols: df[[*cols, *[c for c in df.columns if c not in cols]]]  # noqa: E731
    ordered(tracks, TRACKS_COLUMNS).to_csv(files["tracks"], index=False, float_format="%.3f")
    ordered(tracks_meta, TRACKS_META_COLUMNS).to_csv(
        files["tracksMeta"], index=False, float_format="%.4f"
    )
    pd.DataFrame([recording_meta])[list(RECORDING_META_COLUMNS)].to_csv(
        files["recordingMeta"], index=False
    )
    return files
