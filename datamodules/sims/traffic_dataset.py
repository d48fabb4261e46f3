"""Generate simulated highway recordings as a HighD-style folder (``NN_tracks.csv``,
``NN_tracksMeta.csv``, ``NN_recordingMeta.csv`` per recording), so that the traffic DataModule
reads generated and real HighD data through the same reader."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from datamodules.formats.highd import write_recording
from datamodules.sims.highway_traffic import TrafficSettings, simulate_recording
from datamodules.sims.traffic_to_highd import highd_tables

GENERATOR_VERSION = 1  # bump when the simulation or the conversion changes what is written


def generation_settings(settings: TrafficSettings, seed: int) -> dict:
    """Everything the files depend on: the cache key."""
    import highway_env

    traffic = asdict(settings)
    if traffic["entry_speed"] is None:  # the key of caches written before the option existed
        del traffic["entry_speed"]
    return {
        "traffic": traffic,
        "seed": seed,
        "generator_version": GENERATOR_VERSION,
        "highway_env": getattr(highway_env, "__version__", "unknown"),
    }


def write_traffic_recordings(
    settings: TrafficSettings, seed: int, folder: Path, progress: bool = True
) -> None:
    """Recording k (from 1, as HighD) is simulated with seed ``seed * 1000 + k``."""
    for k in range(1, settings.recordings + 1):
        recording = simulate_recording(settings, seed * 1000 + k, progress=progress)
        write_recording(folder, k, *highd_tables(recording, k))
