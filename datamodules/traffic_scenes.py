"""HighD recordings -> multi-agent scenes of a birth-death Markov game (latent MA-AIRL paper,
sections 3 and 6; preprocessing of section 6.2).

Preprocessing:
* positions are bounding-box centres; each driving direction is turned into a shared frame where
  every vehicle drives towards +x, x counts from the section's entry and y from the leftmost lane
  marking (seen in the driving direction), so velocities are positive and lanes line up;
* the context vector is the lane markings in that frame, averaged over the recordings used;
* frames are downsampled by ``frame_step``;
* a scene is a window of ``steps`` frames of one direction of one recording; its agents are all
  vehicles alive at some frame of the window, with ontological states prenatal (0), alive (1) and
  dead (2), the null state and null action (:data:`NULL_VALUE`, far from the data) elsewhere;
* lane-change rebalancing: among the agents whose trajectories are trained on (alive for the whole
  window), trajectories without a lane change are dropped from the training mask at random so that
  ``lane_change_fraction`` of them change lanes. Dropped agents stay in the scene as context.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datamodules.formats.highd import HighDRecording

PRENATAL, ALIVE, DEAD = 0, 1, 2
NULL_VALUE = (
    1.0e4  # the null state s_O and null action a_O: far from any position or speed (metres, m/s)
)
STATE_FIELDS = ("x", "y", "vx", "vy")


class AgentWindow:
    """What every scene dataclass (``states [T, N, F]``, ``ontology [T, N]``) derives."""

    @property
    def alive(self) -> np.ndarray:
        return self.ontology == ALIVE

    @property
    def num_agents(self) -> int:
        return self.states.shape[1]


@dataclass
class Scene(AgentWindow):
    """One window: ``states [T, N, 4]`` (x, y, vx, vy), ``ontology [T, N]``, ``lane_change [N]``,
    ``train [N]`` (trajectories in the loss), ``size [N, 2]`` (length, width), ``style [N, S]``
    (true driver styles where known, NaN otherwise), ``ids [N]``, ``recording``, ``first_frame``."""

    states: np.ndarray
    ontology: np.ndarray
    lane_change: np.ndarray
    train: np.ndarray
    size: np.ndarray
    style: np.ndarray
    ids: np.ndarray
    recording: int
    first_frame: int


def ontology_of(alive: np.ndarray) -> np.ndarray:
    """Ontological states ``[T, N]`` (int8) of ``alive [T, N]``: prenatal before an agent's first
    alive frame, dead after its last, alive between."""
    t = alive.shape[0]
    first = np.where(alive.any(0), alive.argmax(0), t)
    last = np.where(alive.any(0), t - 1 - alive[::-1].argmax(0), -1)
    steps = np.arange(t)[:, None]
    return np.where(steps < first, PRENATAL, np.where(steps > last, DEAD, ALIVE)).astype(np.int8)


def shared_frame(
    recording: HighDRecording, direction: int
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Tracks of one driving direction in the shared frame, and that direction's lane markings in it."""
    tracks = recording.tracks
    meta = recording.tracks_meta.set_index("id")
    ids = tracks["id"].to_numpy()
    keep = meta.loc[ids, "drivingDirection"].to_numpy() == direction
    t = tracks[keep]
    xc = (t["x"] + t["width"] / 2).to_numpy(dtype=np.float64)
    yc = (t["y"] + t["height"] / 2).to_numpy(dtype=np.float64)
    vx, vy = t["xVelocity"].to_numpy(dtype=np.float64), t["yVelocity"].to_numpy(dtype=np.float64)
    if direction == 2:  # towards +x; left (in driving direction) is up the image: smaller y
        markings = recording.lane_markings("lower")
        x, y = xc, yc - markings[0]
        lanes = markings - markings[0]
    else:  # towards -x on the upper lanes: rotate by 180 degrees
        markings = recording.lane_markings("upper")
        x_end = float((tracks["x"] + tracks["width"]).max())
        x, y, vx, vy = x_end - xc, markings[-1] - yc, -vx, -vy
        lanes = markings[-1] - markings[::-1]
    columns = {
        "frame": t["frame"].to_numpy(),
        "id": t["id"].to_numpy(),
        "x": x,
        "y": y,
        "vx": vx,
        "vy": vy,
        "lane": t["laneId"].to_numpy(),
        "length": t["width"].to_numpy(dtype=np.float64),
        "width": t["height"].to_numpy(dtype=np.float64),
    }
    return columns, lanes


def scenes_from_recording(
    recording: HighDRecording,
    steps: int,
    frame_step: int,
    stride: int,
    lane_change_fraction: float,
    rng: np.random.Generator,
    lanes: int = 3,
    style_columns: tuple[str, ...] = (),
) -> list[Scene]:
    """All scenes of one recording (both directions where they have ``lanes`` lanes)."""
    scenes = []
    meta = recording.tracks_meta.set_index("id")
    for direction in (1, 2):
        side = "upper" if direction == 1 else "lower"
        if len(recording.lane_markings(side)) != lanes + 1:
            continue
        cols, _ = shared_frame(recording, direction)
        if len(cols["frame"]) == 0:
            continue
        frames = np.arange(cols["frame"].min(), cols["frame"].max() + 1, frame_step)
        for start in range(0, len(frames) - steps + 1, max(1, stride)):
            window = frames[start : start + steps]
            in_window = np.isin(cols["frame"], window)
            ids = np.unique(cols["id"][in_window])
            if len(ids) == 0:
                continue
            scenes.append(_scene(cols, meta, window, ids, recording.index, style_columns))
    _rebalance(scenes, lane_change_fraction, rng)
    return scenes


def _scene(cols, meta, window, ids, recording_index, style_columns) -> Scene:
    t, n = len(window), len(ids)
    states = np.full((t, n, len(STATE_FIELDS)), NULL_VALUE, dtype=np.float32)
    alive = np.zeros((t, n), dtype=bool)
    lane = np.full((t, n), -1, dtype=np.int64)
    frame_pos = {f: k for k, f in enumerate(window)}
    agent_pos = {i: k for k, i in enumerate(ids)}
    rows = np.flatnonzero(np.isin(cols["frame"], window) & np.isin(cols["id"], ids))
    ti = np.array([frame_pos[f] for f in cols["frame"][rows]], dtype=np.int64)
    ai = np.array([agent_pos[i] for i in cols["id"][rows]], dtype=np.int64)
    for k, name in enumerate(STATE_FIELDS):
        states[ti, ai, k] = cols[name][rows]
    alive[ti, ai] = True
    lane[ti, ai] = cols["lane"][rows]
    ontology = ontology_of(alive)
    lane_change = np.array([len(set(lane[alive[:, a], a].tolist())) > 1 for a in range(n)])
    size = np.zeros((n, 2), dtype=np.float32)
    size[ai, 0], size[ai, 1] = cols["length"][rows], cols["width"][rows]
    style = np.full((n, len(style_columns)), np.nan, dtype=np.float32)
    for k, column in enumerate(style_columns):
        if column in meta.columns:
            style[:, k] = meta.loc[ids, column].to_numpy(dtype=np.float32)
    full = alive.all(0)
    return Scene(
        states,
        ontology,
        lane_change,
        full.copy(),
        size,
        style,
        ids.astype(np.int64),
        recording_index,
        int(window[0]),
    )


def _rebalance(scenes: list[Scene], fraction: float, rng: np.random.Generator) -> None:
    """Drop non-lane-change trajectories from the training masks until ``fraction`` of the
    remaining ones change lanes (if there are fewer lane changes than that, keep every one)."""
    if fraction <= 0:
        return
    changes = sum(int((s.train & s.lane_change).sum()) for s in scenes)
    straight = sum(int((s.train & ~s.lane_change).sum()) for s in scenes)
    if changes == 0 or straight == 0:
        return
    wanted_straight = changes * (1 - fraction) / fraction
    keep_p = min(1.0, wanted_straight / straight)
    for s in scenes:
        drop = s.train & ~s.lane_change & (rng.random(s.num_agents) >= keep_p)
        s.train &= ~drop
