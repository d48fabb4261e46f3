"""A simulated traffic :class:`~datamodules.sims.highway_traffic.Recording` as HighD tables.

The simulator drives towards +x, so every vehicle has HighD's ``drivingDirection`` 2 and uses the
lower lane markings. HighD's y axis points down the image: the simulator's lane 0 is the top lane
(smallest y), so a vehicle's left lane (seen in its driving direction, +x) is the lane above it.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from datamodules.formats.highd import STYLE_COLUMNS
from datamodules.sims.highway_traffic import FRAME_COLUMNS, Recording

TOP_MARKING = 10.0  # y of the uppermost lane marking in the written files, metres
FIRST_LANE_ID = 2


def _side_neighbours(
    x: np.ndarray, half_length: np.ndarray, lane: np.ndarray, ids: np.ndarray, side_lane: int
):
    """For every vehicle of one frame: (preceding, alongside, following) ids in ``lane + side_lane`` (0 = none).

    Alongside: overlapping longitudinally; preceding / following: the nearest ahead / behind that do not overlap.
    """
    n = len(x)
    out = np.zeros((n, 3), dtype=np.int64)
    for i in range(n):
        others = np.flatnonzero(lane == lane[i] + side_lane)
        if len(others) == 0:
            continue
        gap = x[others] - x[i]
        overlap = np.abs(gap) < half_length[others] + half_length[i]
        ahead = (gap > 0) & ~overlap
        behind = (gap < 0) & ~overlap
        if ahead.any():
            out[i, 0] = ids[others[ahead][np.argmin(gap[ahead])]]
        if overlap.any():
            out[i, 1] = ids[others[overlap][np.argmin(np.abs(gap[overlap]))]]
        if behind.any():
            out[i, 2] = ids[others[behind][np.argmax(gap[behind])]]
    return out


def highd_tables(recording: Recording, index: int) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """``(tracks, tracksMeta, recordingMeta)`` in HighD's schema, plus the true driver styles."""
    s = recording.settings
    f = pd.DataFrame(recording.frames, columns=list(FRAME_COLUMNS))
    for column in ("frame", "id", "lane", "preceding"):
        f[column] = f[column].astype(np.int64)
    f = f.sort_values(["frame", "id"], kind="stable").reset_index(drop=True)
    veh = recording.vehicles
    f["length"] = f["id"].map({i: v.length for i, v in veh.items()})
    f["vwidth"] = f["id"].map({i: v.width for i, v in veh.items()})

    # neighbours per frame: same lane (following) and the lanes to the left (above) and right (below)
    following = np.zeros(len(f), dtype=np.int64)
    left = np.zeros((len(f), 3), dtype=np.int64)
    right = np.zeros((len(f), 3), dtype=np.int64)
    for _, rows in f.groupby("frame").indices.items():
        x, half, lane, ids = (
            f["x"].values[rows],
            f["length"].values[rows] / 2,
            f["lane"].values[rows],
            f["id"].values[rows],
        )
        same = _side_neighbours(x, half, lane, ids, 0)
        following[rows] = same[:, 2]
        left[rows] = _side_neighbours(x, half, lane, ids, -1)
        right[rows] = _side_neighbours(x, half, lane, ids, +1)

    speed_of = dict(zip(zip(f["frame"], f["id"]), f["vx"]))
    preceding_vx = np.array(
        [speed_of.get((fr, p), 0.0) if p else 0.0 for fr, p in zip(f["frame"], f["preceding"])]
    )
    has_front = f["preceding"].values > 0
    dhw = np.where(has_front, f["gap"].values, 0.0)
    vx = f["vx"].values
    thw = np.where(has_front & (vx > 0), dhw / np.maximum(vx, 1e-9), 0.0)
    closing = vx - preceding_vx
    ttc = np.where(has_front & (closing > 0), dhw / np.maximum(closing, 1e-9), 0.0)

    # accelerations: time derivative of each track's velocities
    ax, ay = np.zeros(len(f)), np.zeros(len(f))
    for _, rows in f.groupby("id").indices.items():
        rows = rows[np.argsort(f["frame"].values[rows])]
        if len(rows) > 1:
            ax[rows] = np.gradient(f["vx"].values[rows]) * s.frame_rate
            ay[rows] = np.gradient(f["vy"].values[rows]) * s.frame_rate

    y_centre = f["y"].values + TOP_MARKING + s.lane_width / 2
    tracks = pd.DataFrame(
        {
            "frame": f["frame"],
            "id": f["id"],
            "x": f["x"] - f["length"] / 2,
            "y": y_centre - f["vwidth"] / 2,
            "width": f["length"],
            "height": f["vwidth"],
            "xVelocity": vx,
            "yVelocity": f["vy"],
            "xAcceleration": ax,
            "yAcceleration": ay,
            "frontSightDistance": s.section_length - (f["x"] + f["length"] / 2),
            "backSightDistance": f["x"] - f["length"] / 2,
            "dhw": dhw,
            "thw": thw,
            "ttc": ttc,
            "precedingXVelocity": preceding_vx,
            "precedingId": f["preceding"],
            "followingId": following,
            "leftPrecedingId": left[:, 0],
            "leftAlongsideId": left[:, 1],
            "leftFollowingId": left[:, 2],
            "rightPrecedingId": right[:, 0],
            "rightAlongsideId": right[:, 1],
            "rightFollowingId": right[:, 2],
            "laneId": f["lane"] + FIRST_LANE_ID,
        }
    )

    meta_rows = []
    for vid, rows in tracks.groupby("id"):
        record = veh[vid]
        positive = lambda col, rows=rows: rows[col][rows[col] > 0]  # noqa: E731
        meta_rows.append(
            {
                "id": vid,
                "width": record.length,
                "height": record.width,
                "initialFrame": int(rows["frame"].min()),
                "finalFrame": int(rows["frame"].max()),
                "numFrames": len(rows),
                "class": "Truck" if record.is_truck else "Car",
                "drivingDirection": 2,
                "traveledDistance": float(rows["x"].iloc[-1] - rows["x"].iloc[0]),
                "minXVelocity": float(rows["xVelocity"].min()),
                "maxXVelocity": float(rows["xVelocity"].max()),
                "meanXVelocity": float(rows["xVelocity"].mean()),
                "minDHW": float(positive("dhw").min()) if len(positive("dhw")) else -1.0,
                "minTHW": float(positive("thw").min()) if len(positive("thw")) else -1.0,
                "minTTC": float(positive("ttc").min()) if len(positive("ttc")) else -1.0,
                "numLaneChanges": int((np.diff(rows["laneId"].values) != 0).sum()),
                **{STYLE_COLUMNS[k]: v for k, v in record.style.items()},
                "crashed": int(record.crashed),
            }
        )
    tracks_meta = pd.DataFrame(meta_rows)
    markings = TOP_MARKING + s.lane_width * np.arange(s.lanes + 1)
    recording_meta = {
        "id": index,
        "frameRate": s.frame_rate,
        "locationId": 0,
        "speedLimit": s.speed_limit,
        "month": "",
        "weekDay": "",
        "startTime": "",
        "duration": s.duration,
        "totalDrivenDistance": float(tracks_meta["traveledDistance"].sum()),
        "totalDrivenTime": float(tracks_meta["numFrames"].sum() / s.frame_rate),
        "numVehicles": len(tracks_meta),
        "numCars": int((tracks_meta["class"] == "Car").sum()),
        "numTrucks": int((tracks_meta["class"] == "Truck").sum()),
        "upperLaneMarkings": "",
        "lowerLaneMarkings": ";".join(f"{m:.2f}" for m in markings),
    }
    return tracks, tracks_meta, recording_meta
