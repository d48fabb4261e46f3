"""Terminal-airspace generator throughput against BlueSky's raw stepping of the same traffic.

* full generator: aircraft-steps per second of :func:`simulate_airspace` (births and deaths,
  the pilots' commands through BlueSky's stack, one BlueSky step per frame, per-frame recording)
  plus the conversion to the aircraft track tables;
* raw: the same simulation warmed up to the same traffic, then only ``bs.sim.step()`` for the
  same number of frames (no births, deaths, commands or recording).

    .venv/bin/python benchmarks/aircraft_throughput.py [--duration 1800] [--rate 30] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

from datamodules.sims.airspace_dataset import recording_tables
from datamodules.sims.terminal_airspace import (
    AirspaceSettings,
    TerminalAirspace,
    bluesky,
    quiet_bluesky,
    simulate_airspace,
)


def full_generation(settings: AirspaceSettings, seed: int) -> tuple[float, float]:
    t0 = time.perf_counter()
    recording = simulate_airspace(settings, seed, progress=False)
    recording_tables(recording, 1)
    elapsed = time.perf_counter() - t0
    # warm-up steps are flown too; count them at the recording's mean traffic
    frames = (settings.warmup + settings.duration) * settings.frame_rate
    aircraft_steps = recording.alive_per_frame.mean() * frames
    return aircraft_steps / elapsed, float(recording.alive_per_frame.mean())


def raw_stepping(settings: AirspaceSettings, seed: int) -> float:
    sim = TerminalAirspace(settings, seed)
    for _ in range(int(settings.warmup * settings.frame_rate)):
        sim.step()
    bs, aircraft_steps = sim.bs, 0
    t0 = time.perf_counter()
    with quiet_bluesky():
        for _ in range(int(settings.duration * settings.frame_rate)):
            bs.sim.step()
            aircraft_steps += bs.traf.ntraf
    return aircraft_steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=1800.0, help="recorded seconds")
    parser.add_argument("--rate", type=float, default=30.0, help="departures and arrivals per hour")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    settings = AirspaceSettings(
        duration=args.duration, departure_rate=args.rate, arrival_rate=args.rate
    )
    bluesky()  # its start (about 6 s) is not part of either rate
    full, raw, alive = [], [], 0.0
    for k in range(args.repeats):
        rate, alive = full_generation(settings, seed=k + 1)
        full.append(rate)
        raw.append(raw_stepping(settings, seed=k + 1))
    full_rate, raw_rate = statistics.median(full), statistics.median(raw)
    print(
        f"traffic: {args.rate:.0f} departures + {args.rate:.0f} arrivals per hour, about {alive:.1f} aircraft alive"
    )
    print(f"raw BlueSky stepping: {raw_rate:,.0f} aircraft-steps/s (median of {args.repeats})")
    print(
        f"full generator:       {full_rate:,.0f} aircraft-steps/s (pilots, births, deaths, recording, tables)"
    )
    print(f"ratio full/raw = {full_rate / raw_rate:.2f}")


if __name__ == "__main__":
    main()
