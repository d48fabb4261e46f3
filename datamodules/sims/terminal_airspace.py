"""Aircraft in terminal airspace as a birth-death process, flown in BlueSky, the open air-traffic
simulator (OpenAP performance models, its autopilot and its wind field), around one airport of
its navigation database (latent MA-AIRL paper, section 6.3: takeoffs and landings within 40 km
laterally and 3 km in altitude of JFK, hourly weather as the context).

Births and deaths. Departures are born on the active departure runway's threshold by a Poisson
process (``departure_rate`` per hour; an arrival of the process waits until the runway has been
free for ``runway_separation`` s) and die when they leave the 40 km cylinder or climb through its
3 km ceiling. Arrivals are born on the cylinder's edge at one of the ``arrival_entries`` bearings
(``arrival_rate`` per hour), below the ceiling, and die when they touch down on the active arrival
runway (or overshoot it).

Pilots. Every pilot has a style, drawn at birth and never observed by a model (the ground-truth
latent, written as ``style*`` columns):

* ``climb_rate`` (m/s): the vertical speed it flies, climbing out or descending in;
* ``turn_point`` (m): a departure flies the runway heading until this far from the threshold, then
  turns onto its departure route (one of ``departure_routes``, bearings from the airport); an
  arrival turns onto the final approach this far out on the extended centreline;
* ``speed_scale``: its speeds are the schedule's (``climb_speed``, ``approach_speed``, ``final_speed``)
  times this factor.

The pilot gives BlueSky's autopilot heading, altitude, vertical speed and speed commands through
its command stack every ``command_interval`` s; BlueSky flies them (turn rates, accelerations and
climb performance of the aircraft type, the wind). An arrival descends to ``final_altitude`` by its
turn onto final, then follows the glide path (``glide_slope`` degrees) to the threshold.

Weather. Hourly rows: wind speed and direction as a random walk, visibility (context only). The
wind is BlueSky's (a uniform field set with its ``WIND`` command), so ground tracks drift with it,
and every hour the runway direction most into the wind becomes active (departures on the left
runway of the pair, arrivals on the right).

Recorded at ``frame_rate`` (Hz) after ``warmup`` s, in metres east / north / up of the airport
reference point (flat-earth local frame; 0.1 % error at 40 km): ``x, y, z, vx, vy, vz`` with the
ground-speed components (the wind included) and BlueSky's vertical speed.
"""

from __future__ import annotations

import contextlib
import io
import math
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

EARTH_RADIUS = 6_371_000.0  # m
KNOT = 0.514444  # m/s
FOOT = 0.3048  # m
TRACK_COLUMNS = ("frame", "id", "x", "y", "z", "vx", "vy", "vz")
#: an arrival has landed below this height (m) within this distance (m) of its threshold (or past
#: 1.5 km before it): BlueSky's autopilot levels off some 15 m above the field instead of touching
#: down, so a lower bound circled the runway
TOUCHDOWN_HEIGHT = 30.0
TOUCHDOWN_RADIUS = 3_000.0


@dataclass(frozen=True)
class PilotStyleRanges:
    """Uniform ranges the per-pilot style is drawn from."""

    climb_rate: tuple[float, float] = (6.0, 14.0)  # m/s
    turn_point: tuple[float, float] = (3_000.0, 12_000.0)  # m
    speed_scale: tuple[float, float] = (0.9, 1.1)


@dataclass(frozen=True)
class AirspaceSettings:
    airport: str = "KJFK"  # ICAO code in BlueSky's navigation database
    radius: float = 40_000.0  # m, the recorded cylinder (paper: 40 km)
    ceiling: float = 3_000.0  # m above the airport (paper: 3 km)
    departure_rate: float = 20.0  # per hour
    arrival_rate: float = 20.0  # per hour
    runway_separation: float = 60.0  # s between two departures on one runway
    departure_routes: tuple[float, ...] = (20.0, 100.0, 190.0, 280.0)  # bearings, degrees
    arrival_entries: tuple[float, ...] = (45.0, 135.0, 225.0, 315.0)  # bearings, degrees
    aircraft_types: tuple[str, ...] = ("A320", "A321", "B738", "E190", "B772")
    climb_speed: float = 250.0  # kts CAS below 10,000 ft
    approach_speed: float = 210.0  # kts CAS until final
    final_speed: float = 145.0  # kts CAS on final
    final_altitude: float = 900.0  # m, the altitude an arrival reaches by its turn onto final
    glide_slope: float = 3.0  # degrees
    entry_altitude: tuple[float, float] = (2_200.0, 2_900.0)  # m, arrivals' altitude at birth
    command_interval: float = 5.0  # s between a pilot's commands
    frame_rate: float = 1.0  # Hz; BlueSky steps at this rate too
    warmup: float = 900.0  # s simulated before recording starts, so the airspace is full
    duration: float = 3_600.0  # s recorded per recording
    recordings: int = 2
    wind_speed: tuple[float, float] = (0.0, 12.0)  # m/s, range of the hourly random walk
    wind_change: float = 2.0  # m/s and 30 degrees per hour: std of the walk's steps (speed)
    visibility: tuple[float, float] = (2_000.0, 16_000.0)  # m
    styles: PilotStyleRanges = field(default_factory=PilotStyleRanges)

    def to_dict(self) -> dict:
        return asdict(self)

    def validate(self) -> None:
        checks = {
            "radius": self.radius > 5_000,
            "ceiling": self.ceiling > self.final_altitude > 0,
            "departure_rate": self.departure_rate >= 0,
            "arrival_rate": self.arrival_rate >= 0,
            "departure_routes": len(self.departure_routes) >= 1,
            "arrival_entries": len(self.arrival_entries) >= 1,
            "aircraft_types": len(self.aircraft_types) >= 1,
            "frame_rate": 0 < self.frame_rate <= 5,
            "duration": self.duration > 0,
            "warmup": self.warmup >= 0,
            "recordings": self.recordings >= 1,
            "command_interval": self.command_interval > 0,
            "glide_slope": 1.0 <= self.glide_slope <= 6.0,
            "entry_altitude": self.final_altitude
            < self.entry_altitude[0]
            <= self.entry_altitude[1]
            < self.ceiling,
        }
        bad = [name for name, ok in checks.items() if not ok]
        if self.departure_rate + self.arrival_rate <= 0:
            bad.append("departure_rate")
        if bad:
            raise ValueError(
                "aircraft settings out of range: "
                + ", ".join(f"{b}={getattr(self, b)}" for b in dict.fromkeys(bad))
            )


@dataclass
class FlightRecord:
    """What the recorder knows about one aircraft beyond its per-frame states."""

    id: int
    operation: str  # takeoff | landing
    aircraft_type: str
    runway: str
    route: float  # departure route or arrival entry bearing, degrees
    style: dict[str, float]
    ended: str = ""  # why it left: boundary, ceiling, landed, overshoot, or "" (still flying)


@dataclass
class AirspaceRecording:
    """One recording: ``tracks [rows, len(TRACK_COLUMNS)]`` (frames from 1), one record per
    aircraft, the hourly ``weather`` rows (time s, wind speed m/s, wind direction deg (from),
    visibility m) and the airport's reference point."""

    tracks: np.ndarray
    flights: dict[int, FlightRecord]
    weather: np.ndarray
    settings: AirspaceSettings
    airport: dict[str, float | str]
    alive_per_frame: np.ndarray


def quiet_bluesky():
    """BlueSky prints to stdout; keep it out of the progress bar and the logs."""
    return contextlib.redirect_stdout(io.StringIO())


_BLUESKY = None


def bluesky_cache_dir() -> Path:
    """Where BlueSky's parsed navigation database is kept between processes
    (``$INTENTLAB_BLUESKY_CACHE``, else ``~/.cache/intentlab/bluesky``): parsing it takes about
    9 s, reading the cache about 1 s."""
    import os

    root = os.environ.get("INTENTLAB_BLUESKY_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "intentlab" / "bluesky"


def bluesky():
    """BlueSky, initialised once per process: headless (``sim`` mode, detached: no network, no
    GUI) in a private working directory, removed at exit. The navigation-database cache is
    copied in from :func:`bluesky_cache_dir` and, when that has none yet, published there
    atomically (a whole folder renamed into place) so parallel processes never read a half file."""
    global _BLUESKY
    if _BLUESKY is None:
        import atexit
        import os
        import shutil

        try:
            import bluesky as bs
        except ImportError as err:
            raise ImportError(
                "the aircraft generator flies BlueSky: pip install 'bluesky-simulator==1.1.1' "
                "'bluesky-navdata==1.0.0'"
            ) from err
        workdir = Path(tempfile.mkdtemp(prefix="intentlab-bluesky-"))
        atexit.register(shutil.rmtree, workdir, ignore_errors=True)
        for sub in ("scenario", "plugins", "output"):
            (workdir / sub).mkdir()
        shared = bluesky_cache_dir() / "cache"
        if shared.is_dir():
            shutil.copytree(shared, workdir / "cache")
        else:
            (workdir / "cache").mkdir()
        with quiet_bluesky():
            bs.init(mode="sim", detached=True, workdir=str(workdir))
        if not shared.is_dir() and any((workdir / "cache").iterdir()):
            shared.parent.mkdir(parents=True, exist_ok=True)
            partial = Path(tempfile.mkdtemp(dir=shared.parent, prefix=".cache-"))
            shutil.copytree(workdir / "cache", partial, dirs_exist_ok=True)
            try:
                os.replace(partial, shared)
            except OSError:  # another process published it first
                shutil.rmtree(partial, ignore_errors=True)
        _BLUESKY = bs
    return _BLUESKY


def bearing_xy(x: float, y: float) -> float:
    """Bearing (degrees clockwise from north) of the vector (east x, north y)."""
    return math.degrees(math.atan2(x, y)) % 360.0


def angle_difference(a: float, b: float) -> float:
    """Signed a - b in (-180, 180] degrees."""
    return (a - b + 180.0) % 360.0 - 180.0


class TerminalAirspace:
    """The simulation: BlueSky's traffic around ``settings.airport``, births and deaths, pilots."""

    def __init__(self, settings: AirspaceSettings, seed: int) -> None:
        settings.validate()
        self.settings = settings
        self.rng = np.random.default_rng(seed)
        self.bs = bs = bluesky()
        with quiet_bluesky():
            bs.sim.reset()
            bs.stack.stack(f"DT {1.0 / settings.frame_rate}")
            bs.stack.process()
            bs.sim.op()
        navdb = bs.navdb
        if settings.airport not in navdb.aptid:
            raise ValueError(
                f"aircraft settings: airport {settings.airport!r} is not in BlueSky's navigation "
                "database (an ICAO code such as KJFK)"
            )
        i = navdb.aptid.index(settings.airport)
        self.lat0, self.lon0 = float(navdb.aptlat[i]), float(navdb.aptlon[i])
        self.elevation = float(navdb.aptelev[i])
        runways = navdb.rwythresholds.get(settings.airport, {})
        self.runways = {
            name: (*self.local(float(lat), float(lon)), float(hdg))
            for name, (lat, lon, hdg) in runways.items()
        }
        if not self.runways:
            raise ValueError(f"aircraft settings: no runway thresholds for {settings.airport!r}")
        self.time = 0.0
        self.next_id = 1
        self.flights: dict[int, FlightRecord] = {}
        self.pilot: dict[int, dict] = {}  # per alive aircraft: its phase and targets
        self.last_departure = -math.inf
        self.next_departure = self._interarrival(settings.departure_rate)
        self.next_arrival = self._interarrival(settings.arrival_rate)
        self.weather: list[tuple[float, float, float, float]] = []
        self.wind_speed = float(self.rng.uniform(*settings.wind_speed))
        self.wind_from = float(self.rng.uniform(0.0, 360.0))
        self._new_hour()

    # ---- geometry -------------------------------------------------------------------------------
    def local(self, lat: float | np.ndarray, lon: float | np.ndarray):
        """(x east, y north) in metres of the airport reference point."""
        x = (
            np.radians(np.asarray(lon) - self.lon0)
            * EARTH_RADIUS
            * math.cos(math.radians(self.lat0))
        )
        y = np.radians(np.asarray(lat) - self.lat0) * EARTH_RADIUS
        return x, y

    def geographic(self, x: float, y: float) -> tuple[float, float]:
        lat = self.lat0 + math.degrees(y / EARTH_RADIUS)
        lon = self.lon0 + math.degrees(x / (EARTH_RADIUS * math.cos(math.radians(self.lat0))))
        return lat, lon

    # ---- weather and runways --------------------------------------------------------------------
    def _new_hour(self) -> None:
        """This hour's weather row, BlueSky's wind, and the runway pair most into the wind."""
        s = self.settings
        if self.weather:
            self.wind_speed = float(
                np.clip(self.wind_speed + self.rng.normal(0, s.wind_change), *s.wind_speed)
            )
            self.wind_from = float((self.wind_from + self.rng.normal(0, 30.0)) % 360.0)
        visibility = float(self.rng.uniform(*s.visibility))
        self.weather.append((self.time, self.wind_speed, self.wind_from, visibility))
        with quiet_bluesky():
            self.bs.traf.wind.clear()  # one point: a uniform field
            self.bs.stack.stack(
                f"WIND {self.lat0} {self.lon0} {self.wind_from:.1f} {self.wind_speed / KNOT:.2f}"
            )
            self.bs.stack.process()
        # take off and land into the wind: the runway heading closest to where it blows from
        best = min(
            self.runways, key=lambda r: abs(angle_difference(self.runways[r][2], self.wind_from))
        )
        number = best.rstrip("LRC")
        pair = sorted(r for r in self.runways if r.rstrip("LRC") == number)
        self.departure_runway = next((r for r in pair if r.endswith("L")), pair[0])
        self.arrival_runway = next((r for r in pair if r.endswith("R")), pair[-1])

    # ---- births ---------------------------------------------------------------------------------
    def _interarrival(self, per_hour: float) -> float:
        return float(self.rng.exponential(3600.0 / per_hour)) if per_hour > 0 else math.inf

    def _style(self) -> dict[str, float]:
        r = self.settings.styles
        return {
            "climb_rate": float(self.rng.uniform(*r.climb_rate)),
            "turn_point": float(self.rng.uniform(*r.turn_point)),
            "speed_scale": float(self.rng.uniform(*r.speed_scale)),
        }

    def _create(self, operation: str, runway: str, route: float, x, y, alt, hdg, cas) -> int:
        ident = self.next_id
        self.next_id += 1
        kind = str(self.rng.choice(self.settings.aircraft_types))
        lat, lon = self.geographic(x, y)
        with quiet_bluesky():
            self.bs.traf.cre(f"AC{ident}", kind, lat, lon, hdg, alt, cas)
        self.flights[ident] = FlightRecord(ident, operation, kind, runway, route, self._style())
        self.pilot[ident] = {"phase": "initial", "next_command": self.time}
        return ident

    def births(self) -> None:
        s = self.settings
        while self.next_departure <= self.time:
            if self.time - self.last_departure < s.runway_separation:
                break  # waits for the runway
            rx, ry, hdg = self.runways[self.departure_runway]
            route = float(self.rng.choice(s.departure_routes))
            self._create("takeoff", self.departure_runway, route, rx, ry, self.elevation, hdg, 75.0)
            self.last_departure = self.time
            self.next_departure = max(self.next_departure, self.time) + self._interarrival(
                s.departure_rate
            )
        while self.next_arrival <= self.time:
            entry = float(self.rng.choice(s.arrival_entries))
            b = math.radians(entry + float(self.rng.normal(0.0, 5.0)))
            x, y = (s.radius - 500.0) * math.sin(b), (s.radius - 500.0) * math.cos(b)
            alt = float(self.rng.uniform(*s.entry_altitude)) + self.elevation
            hdg = bearing_xy(-x, -y)
            self._create(
                "landing", self.arrival_runway, entry, x, y, alt, hdg, s.approach_speed * KNOT
            )
            self.next_arrival += self._interarrival(s.arrival_rate)

    # ---- pilots ---------------------------------------------------------------------------------
    def _command(self, callsign: str, *commands: str) -> None:
        for command in commands:
            self.bs.stack.stack(f"{callsign} {command}")

    def _fly_departure(self, ident: int, x: float, y: float, flight: FlightRecord) -> None:
        s, style, pilot = self.settings, flight.style, self.pilot[ident]
        callsign = f"AC{ident}"
        rx, ry, _ = self.runways[flight.runway]
        fpm = style["climb_rate"] / FOOT * 60.0
        if pilot["phase"] == "initial":
            self._command(
                callsign,
                f"ALT {(s.ceiling + 1_500.0 + self.elevation) / FOOT:.0f}",
                f"VS {fpm:.0f}",
                f"SPD {s.climb_speed * style['speed_scale']:.0f}",
            )
            pilot["phase"] = "runway heading"
        elif (
            pilot["phase"] == "runway heading" and math.hypot(x - rx, y - ry) >= style["turn_point"]
        ):
            self._command(callsign, f"HDG {flight.route:.0f}")
            pilot["phase"] = "route"

    def _fly_arrival(self, ident: int, x: float, y: float, alt: float, gs: float, flight) -> None:
        s, style, pilot = self.settings, flight.style, self.pilot[ident]
        callsign = f"AC{ident}"
        rx, ry, hdg = self.runways[flight.runway]
        back = math.radians(hdg + 180.0)
        fx, fy = (
            rx + style["turn_point"] * math.sin(back),
            ry + style["turn_point"] * math.cos(back),
        )
        fpm = style["climb_rate"] / FOOT * 60.0
        if pilot["phase"] == "initial":
            self._command(
                callsign,
                f"ALT {(s.final_altitude + self.elevation) / FOOT:.0f}",
                f"VS {-fpm:.0f}",
                f"SPD {s.approach_speed * style['speed_scale']:.0f}",
            )
            pilot["phase"] = "to final"
        if pilot["phase"] == "to final":
            self._command(callsign, f"HDG {bearing_xy(fx - x, fy - y):.0f}")
            if math.hypot(fx - x, fy - y) < 2_000.0:
                self._command(callsign, f"SPD {s.final_speed * style['speed_scale']:.0f}")
                pilot["phase"] = "final"
        if pilot["phase"] == "final":
            # the centreline: aim at the threshold; the glide path: descend at gs tan(slope),
            # more steeply when above it
            distance = math.hypot(rx - x, ry - y)
            glide = distance * math.tan(math.radians(s.glide_slope))
            height = alt - self.elevation
            correction = min(max(1.0 + 0.005 * (height - glide), 0.5), 2.0)
            rate = gs * math.tan(math.radians(s.glide_slope)) * correction
            self._command(
                callsign,
                f"HDG {bearing_xy(rx - x, ry - y):.0f}",
                f"ALT {self.elevation / FOOT:.0f}",
                f"VS {-max(rate, 0.5) / FOOT * 60.0:.0f}",
            )

    def pilots(self) -> None:
        traf = self.bs.traf
        x, y = self.local(traf.lat, traf.lon)
        for k, callsign in enumerate(list(traf.id)):
            ident = int(callsign[2:])
            pilot = self.pilot[ident]
            if self.time < pilot["next_command"]:
                continue
            pilot["next_command"] = self.time + self.settings.command_interval
            flight = self.flights[ident]
            if flight.operation == "takeoff":
                self._fly_departure(ident, float(x[k]), float(y[k]), flight)
            else:
                self._fly_arrival(
                    ident, float(x[k]), float(y[k]), float(traf.alt[k]), float(traf.gs[k]), flight
                )
        with quiet_bluesky():
            self.bs.stack.process()

    # ---- deaths ---------------------------------------------------------------------------------
    def deaths(self) -> None:
        traf, s = self.bs.traf, self.settings
        x, y = self.local(traf.lat, traf.lon)
        height = np.asarray(traf.alt) - self.elevation
        gone = []
        for k, callsign in enumerate(list(traf.id)):
            ident = int(callsign[2:])
            flight = self.flights[ident]
            reason = ""
            if math.hypot(x[k], y[k]) > s.radius:
                reason = "boundary"
            elif height[k] > s.ceiling:
                reason = "ceiling"
            elif flight.operation == "landing":
                rx, ry, hdg = self.runways[flight.runway]
                along = (x[k] - rx) * math.sin(math.radians(hdg)) + (y[k] - ry) * math.cos(
                    math.radians(hdg)
                )
                near = math.hypot(x[k] - rx, y[k] - ry) < TOUCHDOWN_RADIUS
                if height[k] < TOUCHDOWN_HEIGHT and (near or along > -1_500.0):
                    reason = "landed"
                elif along > 3_000.0:
                    reason = "overshoot"
            if reason:
                flight.ended = reason
                gone.append(k)
        with quiet_bluesky():
            for k in reversed(gone):  # deleting shifts the later indices
                ident = int(traf.id[k][2:])
                traf.delete(k)
                self.pilot.pop(ident)

    # ---- one step -------------------------------------------------------------------------------
    def step(self) -> None:
        """Births, pilots' commands, one BlueSky step of 1 / frame_rate s, deaths."""
        hour = int(self.time // 3600.0)
        self.births()
        self.pilots()
        with quiet_bluesky():
            self.bs.sim.step()
        self.time += 1.0 / self.settings.frame_rate
        self.deaths()
        if int(self.time // 3600.0) > hour:
            self._new_hour()

    def states(self, frame: int) -> np.ndarray:
        """``[alive, len(TRACK_COLUMNS)]`` rows of this frame."""
        traf = self.bs.traf
        if traf.ntraf == 0:
            return np.zeros((0, len(TRACK_COLUMNS)))
        x, y = self.local(traf.lat, traf.lon)
        ids = np.array([int(c[2:]) for c in traf.id], dtype=float)
        return np.stack(
            [
                np.full(len(ids), float(frame)),
                ids,
                x,
                y,
                np.asarray(traf.alt) - self.elevation,
                np.asarray(traf.gseast),
                np.asarray(traf.gsnorth),
                np.asarray(traf.vs),
            ],
            1,
        )


def simulate_airspace(
    settings: AirspaceSettings, seed: int, progress: bool = True
) -> AirspaceRecording:
    """Warm up, then record ``duration`` seconds at ``frame_rate`` (frames from 1). The weather
    table's times count from the first recorded frame."""
    sim = TerminalAirspace(settings, seed)
    warmup = int(round(settings.warmup * settings.frame_rate))
    steps = int(round(settings.duration * settings.frame_rate))
    rows, alive = [], []
    bar = tqdm(
        total=warmup + steps,
        desc=f"airspace recording (seed {seed})",
        unit="s",
        disable=not progress,
    )
    for _ in range(warmup):
        sim.step()
        bar.update()
    start = sim.time
    for frame in range(1, steps + 1):
        sim.step()
        state = sim.states(frame)
        rows.append(state)
        alive.append(len(state))
        bar.update()
    bar.close()
    tracks = np.concatenate(rows) if rows else np.zeros((0, len(TRACK_COLUMNS)))
    seen = set(tracks[:, 1].astype(int).tolist())
    weather = np.asarray(sim.weather, dtype=float)
    # the row in force at the first frame, then the later ones, timed from the first frame
    first = max(int(np.searchsorted(weather[:, 0], start, side="right")) - 1, 0)
    weather = weather[first:].copy()
    weather[:, 0] = np.maximum(weather[:, 0] - start, 0.0)
    return AirspaceRecording(
        tracks=tracks,
        flights={i: f for i, f in sim.flights.items() if i in seen},
        weather=weather,
        settings=settings,
        airport={
            "airport": settings.airport,
            "latitude": sim.lat0,
            "longitude": sim.lon0,
            "elevation": sim.elevation,
        },
        alive_per_frame=np.asarray(alive),
    )
