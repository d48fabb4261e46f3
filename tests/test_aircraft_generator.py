"""The terminal-airspace generator (BlueSky) and the aircraft DataModule: births and deaths where
section 6.3 puts them, pilots flying their styles, the wind applied, files read back through the
documented reader, scenes and batches of 3-D states with the weather as context."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

pytest.importorskip("bluesky")

from datamodules.aircraft import AircraftDataModule  # noqa: E402
from datamodules.formats.aircraft_tracks import read_recording  # noqa: E402
from datamodules.sims.airspace_dataset import recording_tables  # noqa: E402
from datamodules.sims.terminal_airspace import (  # noqa: E402
    AirspaceSettings,
    TerminalAirspace,
    simulate_airspace,
)

SMALL = dict(warmup=300.0, duration=600.0, departure_rate=40.0, arrival_rate=40.0)


@pytest.fixture(scope="module")
def recording():
    return simulate_airspace(AirspaceSettings(**SMALL), seed=3, progress=False)


def test_aircraft_stay_inside_the_cylinder_and_leave_it_as_section_6_3_says(recording):
    tracks = recording.tracks
    s = recording.settings
    assert len(tracks) > 1000 and recording.alive_per_frame.max() >= 3
    assert np.hypot(tracks[:, 2], tracks[:, 3]).max() <= s.radius
    assert tracks[:, 4].min() >= -1.0 and tracks[:, 4].max() <= s.ceiling
    ended = {(f.operation, f.ended) for f in recording.flights.values() if f.ended}
    # departures leave through the side or the ceiling, arrivals land
    assert ended <= {
        ("takeoff", "boundary"),
        ("takeoff", "ceiling"),
        ("landing", "landed"),
        ("landing", "overshoot"),
    }
    assert ("landing", "landed") in ended
    assert {op for op, _ in ended} == {"takeoff", "landing"}


def test_pilots_fly_their_own_climb_rate_and_turn_point(recording):
    tracks = recording.tracks
    checked = 0
    for ident, flight in recording.flights.items():
        rows = tracks[tracks[:, 1] == ident]
        if flight.operation != "takeoff" or rows[0, 4] > 50.0 or len(rows) < 200:
            continue  # departures seen from the runway on
        climbing = rows[(rows[:, 4] > 300.0) & (rows[:, 4] < 2_000.0), 7]
        # BlueSky flies the commanded vertical speed where the aircraft can
        assert np.median(climbing) == pytest.approx(flight.style["climb_rate"], rel=0.15)
        # the heading stays the runway's until the turn point, then becomes the route's
        start = rows[0, 2:4]
        distance = np.hypot(*(rows[:, 2:4] - start).T)
        track = np.degrees(np.arctan2(rows[:, 5], rows[:, 6])) % 360.0
        runway_heading = recording_runway_heading(flight.runway)
        before = track[(distance > 1_000.0) & (distance < flight.style["turn_point"] - 500.0)]
        after = track[distance > flight.style["turn_point"] + 6_000.0]
        if len(before):
            wrapped = (before - runway_heading + 180.0) % 360.0 - 180.0
            assert np.abs(wrapped).max() < 15.0  # wind drift: track within 15 deg of the heading
        if len(after):
            wrapped = (after - flight.route + 180.0) % 360.0 - 180.0
            assert np.abs(np.median(wrapped)) < 15.0
        checked += 1
    assert checked >= 2


def recording_runway_heading(runway: str) -> float:
    number = int(runway.rstrip("LRC"))
    return {4: 31.0, 13: 121.0, 22: 211.0, 31: 301.0}[number]


def test_the_wind_blows_the_ground_track_and_picks_the_runway_into_it():
    settings = AirspaceSettings(
        **{**SMALL, "departure_rate": 1e-6, "arrival_rate": 1e-6},
        wind_speed=(15.0, 15.0),
        wind_change=0.0,
    )
    sim = TerminalAirspace(settings, seed=0)
    heading = sim.runways[sim.departure_runway][2]
    assert abs((heading - sim.wind_from + 180.0) % 360.0 - 180.0) <= 46.0  # into the wind
    # an aircraft holding its heading drifts downwind at the wind speed
    sim._create("takeoff", sim.departure_runway, 0.0, 0.0, 20_000.0, 2_000.0, 90.0, 120.0)
    sim.pilot[sim.next_id - 1]["phase"] = "held"  # no pilot commands
    for _ in range(30):
        sim.step()
    traf = sim.bs.traf
    towards = math.radians(sim.wind_from + 180.0)
    drift = np.array([traf.gseast[0] - traf.tas[0], traf.gsnorth[0]])  # heading 90: tas is east
    np.testing.assert_allclose(
        drift, [15.0 * math.sin(towards), 15.0 * math.cos(towards)], atol=1.5
    )


def test_generated_files_are_read_back_by_the_documented_reader(recording, tmp_path):
    from datamodules.formats.aircraft_tracks import write_recording

    write_recording(tmp_path, 1, *recording_tables(recording, 1))
    back = read_recording(tmp_path, 1)
    assert len(back.tracks) == len(recording.tracks)
    np.testing.assert_allclose(
        back.tracks[["x", "y", "z"]].to_numpy(), recording.tracks[:, 2:5], atol=1e-3
    )
    assert set(back.flights["operation"]) == {"takeoff", "landing"}
    assert back.meta["airport"] == "KJFK"
    assert back.meta["latitude"] == pytest.approx(recording.airport["latitude"], abs=1e-6)
    one = back.flights.iloc[0]
    assert one["styleClimbRate"] == pytest.approx(
        recording.flights[int(one["id"])].style["climb_rate"], abs=1e-3
    )


def test_bad_settings_are_refused_before_simulating():
    with pytest.raises(ValueError, match="frame_rate"):
        AirspaceSettings(frame_rate=0.0).validate()
    with pytest.raises(ValueError, match="entry_altitude"):
        AirspaceSettings(entry_altitude=(3_500.0, 3_800.0)).validate()
    with pytest.raises(ValueError, match="airport 'XXXX'"):
        TerminalAirspace(AirspaceSettings(airport="XXXX"), seed=0)


def test_the_datamodule_caches_and_batches_3d_scenes_with_the_weather(tmp_path):
    dm = AircraftDataModule(
        recordings=3,
        duration=600.0,
        departure_rate=40.0,
        arrival_rate=40.0,
        steps=8,
        frame_step=10,
        scene_stride=4,
        cache_dir=str(tmp_path),
    )
    dm.prepare_data()
    assert (dm.cache.folder / "manifest.json").is_file()
    again = AircraftDataModule(
        recordings=3,
        duration=600.0,
        departure_rate=40.0,
        arrival_rate=40.0,
        cache_dir=str(tmp_path),
    )
    assert again.cache.folder == dm.cache.folder  # scene options are not part of the cache key
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    b, t, n, f = batch["state"].shape
    assert (t, f) == (8, 6) and batch["action"].shape == (b, 7, n, 6)
    assert batch["context"].shape == (b, 4)
    # the context is the weather row in force: wind speed (last entry) = |wind vector|
    torch.testing.assert_close(batch["context"][:, 3], batch["context"][:, :2].norm(dim=-1))
    alive = batch["alive"]
    both = alive[:, 1:] & alive[:, :-1]
    torch.testing.assert_close(
        batch["action"][both], (batch["state"][:, 1:] - batch["state"][:, :-1])[both]
    )
    assert batch["takeoff"].any() and (~batch["takeoff"] & batch["train"]).any()
    assert torch.isfinite(batch["style"][batch["train"]]).all()
    assert dm.action_std.shape == (6,)


def test_a_tracks_folder_without_files_is_named():
    from datamodules.formats.aircraft_tracks import AircraftFormatError

    dm = AircraftDataModule(tracks_dir="/nonexistent/tracks")
    with pytest.raises(AircraftFormatError, match="/nonexistent/tracks"):
        dm.prepare_data()


def test_the_aircraft_variant_trains_and_reports_section_6_3s_metrics(tmp_path):
    from lightning_modules.latent_ma_airl import LatentMultiAgentAIRL

    dm = AircraftDataModule(
        recordings=3,
        duration=600.0,
        departure_rate=40.0,
        arrival_rate=40.0,
        steps=6,
        frame_step=10,
        scene_stride=6,
        cache_dir=str(tmp_path),
    )
    dm.prepare_data()
    dm.setup("fit")
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=16, agents="aircraft", neighbours=3)
    model.adopt_action_statistics(dm)
    assert model.action_std.shape == (6,) and model.policy_std.shape == (6,)
    batch = next(iter(b for b in dm.train_dataloader() if b["train"].any()))
    optimizers = model.configure_optimizers()
    first = model.update(batch, optimizers)
    assert torch.isfinite(first["loss_g"]) and torch.isfinite(first["loss_d"])
    rollouts = model.sample_rollouts(batch, 2)
    assert rollouts.shape == (2, *batch["state"].shape)
    stats = model.rollout_statistics(rollouts, batch)
    # FDE on takeoffs only; ADE on every trained aircraft
    assert len(stats["fde"]) == int((batch["train"] & batch["takeoff"]).sum())
    assert len(stats["ade"]) == int(batch["train"].sum())
    assert (stats["separation"] > 0).all()
    # the expert's own tracks: no aircraft at zero altitude far from the airport, all flying
    expert = model.emergent_aircraft(batch["state"].unsqueeze(0), batch)
    assert expert["bad_final"].sum() == 0 and (expert["speed_min"] > 50.0).all()


def test_a_bad_final_state_is_zero_altitude_far_from_the_airport():
    from lightning_modules.latent_ma_airl import LatentMultiAgentAIRL

    model = LatentMultiAgentAIRL(latent_dim=0, hidden=8, agents="aircraft")
    state = torch.zeros(1, 2, 3, 6)
    state[0, :, 0, :3] = torch.tensor([20_000.0, 0.0, 10.0])  # low, 20 km out: bad
    state[0, :, 1, :3] = torch.tensor([500.0, 300.0, 10.0])  # low on the runway: a landing
    state[0, :, 2, :3] = torch.tensor([20_000.0, 5_000.0, 1_500.0])  # high, far: fine
    state[0, :, :, 3] = 100.0
    batch = {
        "state": state,
        "alive": torch.ones(1, 2, 3, dtype=torch.bool),
        "train": torch.ones(1, 3, dtype=torch.bool),
    }
    stats = model.emergent_aircraft(state.unsqueeze(0), batch)
    assert stats["bad_final"].tolist() == [1.0, 0.0, 0.0]
    # nearest other aircraft: 0 and 1 are 19.5 km apart, 2 is 5 km from 0 (and 1.5 km up)
    d01 = math.hypot(19_500.0, 300.0)
    d02 = math.hypot(5_000.0, 1_490.0)
    d12 = math.hypot(19_500.0, 4_700.0, 1_490.0)
    expected = [min(d01, d02), min(d01, d12), min(d02, d12)] * 2
    np.testing.assert_allclose(stats["separation"].numpy(), expected, rtol=1e-5)
    mean = [(d01 + d02) / 2, (d01 + d12) / 2, (d02 + d12) / 2] * 2
    np.testing.assert_allclose(stats["inter_agent"].numpy(), mean, rtol=1e-5)
    np.testing.assert_allclose(stats["speed_max"].numpy(), 100.0)


def hand_made_departure() -> dict:
    """One scene: a departure flying east at 100 m/s (10 s steps) and a landing aircraft, both
    generated."""
    t, n = 4, 2
    state = torch.zeros(1, t, n, 6)
    for k in range(t):
        state[0, k, 0] = torch.tensor([2_000.0 + 1_000.0 * k, 0.0, 300.0 + 80.0 * k, 100.0, 0, 8.0])
        state[0, k, 1] = torch.tensor([-9_000.0 + 700.0 * k, 500.0, 900.0 - 60 * k, 70.0, 0, -6.0])
    return {
        "state": state,
        "alive": torch.ones(1, t, n, dtype=torch.bool),
        "train": torch.ones(1, n, dtype=torch.bool),
        "takeoff": torch.tensor([[True, False]]),
        "context": torch.zeros(1, 4),
        "size": torch.zeros(1, n, 2),
    }


def test_the_path_percentile_ranks_the_pilots_next_position_in_the_reward_map():
    from lightning_modules.latent_ma_airl import LatentMultiAgentAIRL
    from lightning_modules.plots.aircraft import first_takeoff, reward_expert_percentile

    batch = hand_made_departure()
    assert first_takeoff(batch) == 0
    born_later = {**batch, "alive": batch["alive"].clone()}
    born_later["alive"][0, 0, 0] = False  # the departure appears at step 1: no figure start
    assert first_takeoff(born_later) is None
    model = LatentMultiAgentAIRL(latent_dim=0, hidden=8, agents="aircraft")
    recorded_next = batch["state"][0, 1, 0, :2]

    def peaked(states, sub, z):  # -(distance of the next position to the pilot's recorded one)
        return -(states[:, 1:, :, :2] - recorded_next).norm(dim=-1)

    model.reward_of = peaked
    # the 21 x 21 grid of +-2 km holds the recorded next position (+1 km east): the one tie
    assert reward_expert_percentile(model, batch, 0, 0) == pytest.approx((440 + 0.5) / 441)
    model.reward_of = lambda states, sub, z: -peaked(states, sub, z)
    assert reward_expert_percentile(model, batch, 0, 0) == pytest.approx(0.5 / 441)
    # blind to the path: every cell ties with the pilot's, counted half
    model.reward_of = lambda states, sub, z: torch.zeros(states.shape[0], 1, states.shape[2])
    assert reward_expert_percentile(model, batch, 0, 0) == pytest.approx(0.5)

    def east(states, sub, z):  # larger further east: the pilot's next (+1 km) beats 3/4 of a
        return states[:, 1:, :, 0]  # grid of +-2 km, ties (its column) counted half

    model.reward_of = east
    cells = 21
    offsets = torch.linspace(-2_000.0, 2_000.0, cells)
    below = float((offsets < 1_000.0).sum() * cells + 0.5 * (offsets == 1_000.0).sum() * cells)
    assert reward_expert_percentile(model, batch, 0, 0, cells=cells) == pytest.approx(
        below / cells**2
    )


def test_figures_4_and_6_are_drawn_for_a_departure():
    from lightning_modules.latent_ma_airl import LatentMultiAgentAIRL
    from lightning_modules.plots.aircraft import reward_map, takeoff_rollouts

    batch = hand_made_departure()
    torch.manual_seed(0)
    model = LatentMultiAgentAIRL(latent_dim=2, hidden=8, agents="aircraft")
    rollouts = batch["state"].unsqueeze(0).repeat(5, 1, 1, 1, 1)
    rollouts[1:, :, :, 0, 1] += torch.arange(1, 5.0)[:, None, None] * 300.0  # spread to the north
    figure = takeoff_rollouts(rollouts, batch, 0)
    plan, side = figure.axes[:2]
    assert plan.get_xlabel() == "east (km)" and side.get_ylabel() == "altitude (m)"
    pilot = [line for line in plan.get_lines() if line.get_label() == "pilot (expert)"][0]
    np.testing.assert_allclose(pilot.get_xdata(), [2.0, 3.0, 4.0, 5.0])
    figure = reward_map(model, batch, 0, cells=9)
    image = figure.axes[0].get_images()[0].get_array()
    assert image.shape == (9, 9) and float(image.min()) == 0.0 and float(image.max()) == 1.0
