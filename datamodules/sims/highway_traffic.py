"""Highway traffic as a birth-death process, simulated on highway-env's road and driver models
(latent MA-AIRL paper, section 3 "Birth-Death Markov Games"; data as in section 6.2).

A straight road section with ``lanes`` lanes. Vehicles are born at the entrance by a Poisson
process (``flow`` vehicles per second over all lanes; an arrival waits until its lane has room),
drive under IDM (longitudinal) and MOBIL (lane changes), and die when they leave the section.
Every driver has its own style, drawn at birth and never observed by a model: desired speed,
desired time headway, MOBIL politeness and lane-change threshold. It is the ground-truth latent
that the inference network should recover. Crashed vehicles are removed and marked.

No rendering and no gym wrapper: ``Road.act`` and ``Road.step`` at the recording frame rate
(HighD: 25 Hz). The recorder returns one row per alive vehicle and frame, in the simulator's
frame (x along the road, y across it, lane i centred at y = i * lane_width).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from tqdm.auto import tqdm


@dataclass(frozen=True)
class DriverStyleRanges:
    """Uniform ranges the per-driver style is drawn from (cars; trucks use ``truck_speed``)."""

    desired_speed: tuple[float, float] = (25.0, 38.0)  # m/s
    truck_speed: tuple[float, float] = (22.0, 26.0)  # m/s
    time_headway: tuple[float, float] = (0.8, 2.2)  # s, IDM's T
    politeness: tuple[float, float] = (0.0, 0.6)  # MOBIL's p
    lane_change_gain: tuple[float, float] = (0.05, 0.5)  # MOBIL's acceleration threshold, m/s^2


@dataclass(frozen=True)
class TrafficSettings:
    lanes: int = 3
    lane_width: float = 4.0  # m (highway-env's default lane width)
    section_length: float = 400.0  # m, the recorded stretch (HighD: about 420 m)
    speed_limit: float = 40.0  # m/s
    flow: float = 1.2  # vehicles per second entering, all lanes together
    truck_fraction: float = 0.15
    frame_rate: int = 25  # Hz, HighD's
    warmup: float = 30.0  # s simulated before recording starts, so the section is full
    duration: float = 60.0  # s recorded per recording
    recordings: int = 2
    styles: DriverStyleRanges = field(default_factory=DriverStyleRanges)
    #: (low, high) m/s: a car enters at a speed drawn from this range, whatever its desired speed
    #: (as behind an on-ramp or a work zone: the style then shows in how it accelerates); None:
    #: at 90-100 % of its desired speed, as in a recorded section far from any entrance
    entry_speed: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        return asdict(self)

    def validate(self) -> None:
        checks = {
            "lanes": self.lanes >= 2,
            "section_length": self.section_length > 50,
            "flow": self.flow > 0,
            "truck_fraction": 0 <= self.truck_fraction <= 1,
            "frame_rate": self.frame_rate > 0,
            "duration": self.duration > 0,
            "recordings": self.recordings >= 1,
            "entry_speed": self.entry_speed is None
            or (len(self.entry_speed) == 2 and 0 < self.entry_speed[0] <= self.entry_speed[1]),
        }
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            raise ValueError(
                f"traffic settings out of range: {', '.join(f'{b}={getattr(self, b)}' for b in bad)}"
            )


@dataclass
class VehicleRecord:
    """What the recorder knows about one vehicle beyond its per-frame states."""

    id: int
    is_truck: bool
    length: float
    width: float
    style: dict[str, float]
    crashed: bool = False


@dataclass
class Recording:
    """One simulated recording: per-frame rows in the simulator frame, and one record per vehicle.

    ``frames`` columns (see :data:`FRAME_COLUMNS`): frame, id, x, y (centre), vx, vy, lane, the
    preceding vehicle's id (0: none) and the bumper-to-bumper gap to it.
    """

    frames: np.ndarray  # [rows, len(FRAME_COLUMNS)] float64
    vehicles: dict[int, VehicleRecord]
    settings: TrafficSettings
    alive_per_frame: np.ndarray  # [frames] int


FRAME_COLUMNS = ("frame", "id", "x", "y", "vx", "vy", "lane", "preceding", "gap")


def _draw_style(
    rng: np.random.Generator, ranges: DriverStyleRanges, truck: bool
) -> dict[str, float]:
    return {
        "desired_speed": float(
            rng.uniform(*(ranges.truck_speed if truck else ranges.desired_speed))
        ),
        "time_headway": float(rng.uniform(*ranges.time_headway)),
        "politeness": float(rng.uniform(*ranges.politeness)),
        "lane_change_gain": float(rng.uniform(*ranges.lane_change_gain)),
    }


class HighwaySection:
    """The simulation: highway-env's Road with IDM/MOBIL vehicles, births at x = 0, deaths past the end."""

    def __init__(self, settings: TrafficSettings, seed: int) -> None:
        from highway_env.road.lane import LineType, StraightLane
        from highway_env.road.road import Road, RoadNetwork

        settings.validate()
        self.settings = settings
        self.rng = np.random.default_rng(seed)
        network = RoadNetwork()
        end = settings.section_length + 200.0  # the road goes on past the recorded section
        for lane in range(settings.lanes):
            y = lane * settings.lane_width
            lines = (
                LineType.CONTINUOUS_LINE if lane == 0 else LineType.STRIPED,
                LineType.CONTINUOUS_LINE if lane == settings.lanes - 1 else LineType.NONE,
            )
            network.add_lane(
                "0",
                "1",
                StraightLane(
                    [0.0, y],
                    [end, y],
                    width=settings.lane_width,
                    line_types=lines,
                    speed_limit=settings.speed_limit,
                ),
            )
        # highway-env's own randomness (IDM's delta, MOBIL timers) from a seeded RandomState
        self.road = Road(
            network=network, np_random=np.random.RandomState(seed), record_history=False
        )
        self.dt = 1.0 / settings.frame_rate
        self.time = 0.0
        self.next_id = 1
        self.records: dict[int, VehicleRecord] = {}
        # arrival times waiting per lane
        self.pending: list[list[float]] = [[] for _ in range(settings.lanes)]
        self.next_arrival = self._interarrival()

    def _interarrival(self) -> float:
        return float(self.rng.exponential(1.0 / self.settings.flow))

    def _lane_has_room(self, lane: int, length: float, speed: float) -> tuple[bool, float]:
        """Room for a vehicle at the entrance of ``lane``; returns (room, the leader's speed)."""
        nearest, leader_speed = np.inf, speed
        for v in self.road.vehicles:
            if v.lane_index[2] == lane:
                rear = v.position[0] - v.LENGTH / 2
                if rear < nearest:
                    nearest, leader_speed = rear, v.speed
        gap_needed = length + 5.0 + 0.8 * min(speed, leader_speed)
        return nearest - length / 2 > gap_needed, leader_speed

    def _spawn(self, lane: int) -> bool:
        from highway_env.vehicle.behavior import IDMVehicle

        s = self.settings
        truck = bool(self.rng.random() < s.truck_fraction)
        length = float(self.rng.uniform(12.0, 17.0) if truck else self.rng.uniform(4.0, 5.2))
        width = float(self.rng.uniform(2.4, 2.6) if truck else self.rng.uniform(1.7, 2.0))
        style = _draw_style(self.rng, s.styles, truck)
        wanted = (
            style["desired_speed"]
            if s.entry_speed is None
            else float(self.rng.uniform(*s.entry_speed))
        )
        room, leader_speed = self._lane_has_room(lane, length, wanted)
        if not room:
            return False
        speed = min(wanted, leader_speed)
        if s.entry_speed is None:
            speed *= float(self.rng.uniform(0.9, 1.0))
        lane_obj = self.road.network.get_lane(("0", "1", lane))
        vehicle = IDMVehicle(
            self.road,
            lane_obj.position(length / 2, 0.0),
            heading=lane_obj.heading_at(0.0),
            speed=speed,
            target_lane_index=("0", "1", lane),
            target_speed=style["desired_speed"],
        )
        vehicle.LENGTH, vehicle.WIDTH = length, width  # instance attributes: per-vehicle size
        vehicle.TIME_WANTED = style["time_headway"]
        vehicle.DISTANCE_WANTED = 2.0 + length
        vehicle.POLITENESS = style["politeness"]
        vehicle.LANE_CHANGE_MIN_ACC_GAIN = style["lane_change_gain"]
        vehicle.randomize_behavior()
        vehicle.intentlab_id = self.next_id
        self.records[self.next_id] = VehicleRecord(self.next_id, truck, length, width, style)
        self.next_id += 1
        self.road.vehicles.append(vehicle)
        return True

    def births(self) -> None:
        while self.next_arrival <= self.time:
            self.pending[int(self.rng.integers(self.settings.lanes))].append(self.next_arrival)
            self.next_arrival += self._interarrival()
        for lane, queue in enumerate(self.pending):
            if queue and self._spawn(lane):
                queue.pop(0)

    def deaths(self) -> None:
        keep = []
        for v in self.road.vehicles:
            if v.crashed:
                self.records[v.intentlab_id].crashed = True
            elif v.position[0] - v.LENGTH / 2 <= self.settings.section_length:
                keep.append(v)
        self.road.vehicles = keep

    def step(self) -> None:
        self.births()
        self.road.act()
        self.road.step(self.dt)
        self.deaths()
        self.time += self.dt

    def states(self, frame: int) -> np.ndarray:
        """Rows of :data:`FRAME_COLUMNS` for the vehicles alive now. The preceding vehicle and the
        gap to it are highway-env's own (``Road.neighbour_vehicles``, ``lane_distance_to``)."""
        rows = []
        for v in self.road.vehicles:
            front, _ = self.road.neighbour_vehicles(v)
            gap = (
                v.lane_distance_to(front) - (v.LENGTH + front.LENGTH) / 2
                if front is not None
                else 0.0
            )
            rows.append(
                (
                    frame,
                    v.intentlab_id,
                    v.position[0],
                    v.position[1],
                    *v.velocity,
                    v.lane_index[2],
                    front.intentlab_id if front is not None else 0,
                    gap,
                )
            )
        return np.asarray(rows, dtype=np.float64).reshape(-1, len(FRAME_COLUMNS))


def simulate_recording(settings: TrafficSettings, seed: int, progress: bool = True) -> Recording:
    """Warm up, then record ``duration`` seconds at ``frame_rate``. Frames count from 1 (HighD)."""
    section = HighwaySection(settings, seed)
    warmup_steps = int(round(settings.warmup * settings.frame_rate))
    steps = int(round(settings.duration * settings.frame_rate))
    rows, alive = [], []
    bar = tqdm(
        total=warmup_steps + steps,
        desc=f"traffic recording (seed {seed})",
        unit="frame",
        disable=not progress,
    )
    for _ in range(warmup_steps):
        section.step()
        bar.update()
    for frame in range(1, steps + 1):
        section.step()
        state = section.states(frame)
        rows.append(state)
        alive.append(len(state))
        bar.update()
    bar.close()
    frames = np.concatenate(rows) if rows else np.zeros((0, len(FRAME_COLUMNS)))
    seen = set(frames[:, 1].astype(int).tolist())
    vehicles = {i: r for i, r in section.records.items() if i in seen}
    return Recording(
        frames=frames, vehicles=vehicles, settings=settings, alive_per_frame=np.asarray(alive)
    )
