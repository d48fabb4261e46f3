"""The aircraft track files (MA-AIRL paper, section 6.3's data set): written and read back as CSV
and Parquet, the weather context, and errors that name the file, the column and the line."""

import numpy as np
import pandas as pd
import pytest

from datamodules.formats.aircraft_tracks import (
    AircraftFormatError,
    list_recordings,
    read_recording,
    write_recording,
)


def tables():
    frames = np.repeat(np.arange(1, 6), 2)
    ids = np.tile([1, 2], 5)
    tracks = pd.DataFrame(
        {
            "frame": frames,
            "id": ids,
            "x": frames * 80.0 * np.where(ids == 1, 1, -1),
            "y": 10.0 * ids,
            "z": np.where(ids == 1, frames * 8.0, 900.0 - frames * 4.0),
            "vx": 80.0 * np.where(ids == 1, 1, -1),
            "vy": 0.0,
            "vz": np.where(ids == 1, 8.0, -4.0),
        }
    )
    flights = pd.DataFrame(
        {"id": [1, 2], "operation": ["takeoff", "landing"], "aircraftType": ["A320", "B738"]}
    )
    weather = pd.DataFrame(
        {
            "time": [0.0, 3.0],
            "windSpeed": [5.0, 10.0],
            "windDirection": [270.0, 0.0],
            "visibility": [10000.0, 2000.0],
        }
    )
    meta = {
        "id": 1,
        "frameRate": 1.0,
        "airport": "KJFK",
        "latitude": 40.64,
        "longitude": -73.779,
        "elevation": 4.0,
    }
    return tracks, flights, weather, meta


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_recording_round_trips_and_gives_the_weather_in_force(tmp_path, suffix):
    tracks, flights, weather, meta = tables()
    write_recording(tmp_path, 3, tracks, flights, weather, meta, suffix)
    assert list_recordings(tmp_path) == [(3, suffix)]
    recording = read_recording(tmp_path, 3)
    pd.testing.assert_frame_equal(recording.tracks, tracks, check_dtype=False)
    assert recording.flights["operation"].tolist() == ["takeoff", "landing"]
    assert recording.meta["airport"] == "KJFK" and recording.frame_rate == 1.0
    context = recording.weather_at(np.array([0.0, 2.9, 3.0, 100.0]))
    # a west wind (from 270 degrees) of 5 m/s blows towards the east: (+5, 0); at 3 s a north wind
    # of 10 m/s blows towards the south: (0, -10); the last row holds to the end
    np.testing.assert_allclose(context[0], [5.0, 0.0, 10.0, 5.0], atol=1e-9)
    np.testing.assert_allclose(context[1], context[0])
    np.testing.assert_allclose(context[2], [0.0, -10.0, 2.0, 10.0], atol=1e-9)
    np.testing.assert_allclose(context[3], context[2])


def test_a_missing_column_names_the_file_and_the_column(tmp_path):
    tracks, flights, weather, meta = tables()
    write_recording(tmp_path, 1, tracks.drop(columns="vz"), flights, weather, meta)
    with pytest.raises(AircraftFormatError, match=r"01_tracks\.csv: missing column\(s\) vz"):
        read_recording(tmp_path, 1)


def test_a_non_finite_value_names_the_file_column_and_line(tmp_path):
    tracks, flights, weather, meta = tables()
    tracks.loc[4, "z"] = np.nan
    write_recording(tmp_path, 1, tracks, flights, weather, meta)
    with pytest.raises(
        AircraftFormatError,
        match=r"01_tracks\.csv: column z is empty \(or NaN\) in 1 row\(s\), first at line 6",
    ):
        read_recording(tmp_path, 1)


def test_a_repeated_frame_and_id_is_refused(tmp_path):
    tracks, flights, weather, meta = tables()
    write_recording(tmp_path, 1, pd.concat([tracks, tracks.iloc[[2]]]), flights, weather, meta)
    with pytest.raises(
        AircraftFormatError, match=r"frame 2, id 1 at line 12, already given at line 4"
    ):
        read_recording(tmp_path, 1)


def test_flights_name_an_operation_for_every_aircraft(tmp_path):
    tracks, flights, weather, meta = tables()
    bad = flights.assign(operation=["takeoff", "go-around"])
    write_recording(tmp_path, 1, tracks, bad, weather, meta)
    with pytest.raises(
        AircraftFormatError,
        match=r"01_flights\.csv: column operation must be one of takeoff, landing, found 'go-around' at line 3",
    ):
        read_recording(tmp_path, 1)
    write_recording(tmp_path, 1, tracks, flights.iloc[:1], weather, meta)
    with pytest.raises(AircraftFormatError, match=r"ids \[2\] have no row in 01_flights\.csv"):
        read_recording(tmp_path, 1)


def test_the_weather_must_cover_the_recording_with_valid_values(tmp_path):
    tracks, flights, weather, meta = tables()
    write_recording(tmp_path, 1, tracks, flights, weather.assign(time=[60.0, 120.0]), meta)
    with pytest.raises(
        AircraftFormatError, match=r"01_weather\.csv: the first row is at time 60\.0 s"
    ):
        read_recording(tmp_path, 1)
    write_recording(
        tmp_path, 1, tracks, flights, weather.assign(windDirection=[270.0, 400.0]), meta
    )
    with pytest.raises(
        AircraftFormatError,
        match=r"column windDirection must be in \[0, 360\] degrees, found 400\.0 at line 3",
    ):
        read_recording(tmp_path, 1)
    write_recording(tmp_path, 1, tracks, flights, weather.assign(time=[0.0, 0.0]), meta)
    with pytest.raises(AircraftFormatError, match=r"column time must increase"):
        read_recording(tmp_path, 1)


def test_a_missing_file_or_folder_says_what_is_needed(tmp_path):
    tracks, flights, weather, meta = tables()
    files = write_recording(tmp_path, 1, tracks, flights, weather, meta)
    files["weather"].unlink()
    with pytest.raises(
        AircraftFormatError,
        match=r"01_weather\.csv: missing \(every recording needs 01_tracks\.csv",
    ):
        read_recording(tmp_path, 1)
    with pytest.raises(AircraftFormatError, match="not a directory"):
        list_recordings(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(AircraftFormatError, match="no NN_tracks.csv or NN_tracks.parquet"):
        list_recordings(tmp_path / "empty")
