"""target_sim.world.World: determinism, tracker plants, commands, initial poses, eta/viewpoints."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.errors import ConfigError
from ellipsoid_map.unicycle import UnicycleLimits, integrate_unicycle
from helpers.target_sim_worlds import blocks_free_space, wall_free_space, wall_with_island_free_space
from target_sim.config import WorldConfig, poses_from_flat
from target_sim.plants import braking_command
from target_sim.world import World

DT = 0.125


def make_world(seed: int = 0, n: int = 2, m: int = 3, fs=None, **kw) -> World:
    config = WorldConfig(num_trackers=n, num_targets=m, seed=seed, **kw)
    return World.from_free_space(config, fs or wall_free_space())


def command_schedule(k: int, n: int) -> dict[int, np.ndarray]:
    """Deterministic, varied commands (some beyond the bounds, to exercise clipping)."""
    return {i: np.array([1.5 * math.sin(0.07 * k + i), 2.5 * math.cos(0.05 * k - i)]) for i in range(n)}


def run(world: World, ticks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    trackers, targets, headings = [], [], []
    for k in range(ticks):
        world.step(command_schedule(k, world.num_trackers))
        trackers.append(world.tracker_states.copy())
        targets.append(world.target_positions.copy())
        headings.append(world.target_headings.copy())
    return np.array(trackers), np.array(targets), np.array(headings)


def test_same_seed_is_bit_identical_and_different_seeds_differ() -> None:
    fs = blocks_free_space()
    a = run(make_world(7, 3, 4, fs), 240)
    b = run(make_world(7, 3, 4, fs), 240)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)  # bit for bit
    c = run(make_world(8, 3, 4, fs), 240)
    assert not np.array_equal(a[0], c[0])
    assert not np.array_equal(a[1], c[1])


def test_initial_state_from_seed_is_free_at_rest_and_in_ellipsoids() -> None:
    fs = blocks_free_space()
    w = make_world(3, 4, 6, fs)
    assert w.tick == 0 and w.time_s == 0.0
    s = w.tracker_states
    assert s.shape == (4, 5)
    np.testing.assert_array_equal(s[:, 3:], 0.0)
    for xy in np.vstack([s[:, :2], w.target_positions]):
        assert fs.obstacle_map.clearance(xy)[0] > w.config.initial_margin_m
        assert fs.planner.containing(xy).size > 0
    np.testing.assert_array_equal(w.initial_tracker_poses, s[:, :3])
    np.testing.assert_array_equal(w.initial_target_poses[:, :2], w.target_positions)
    assert w.destinations_drawn == 6


def test_random_starts_avoid_cut_off_components() -> None:
    fs = wall_with_island_free_space()
    assert len(fs.graph.components()) == 2
    starts = []
    for seed in range(10):
        w = make_world(seed, 30, 30, fs, initial_margin_m=0.0)
        starts.extend(w.tracker_states[:, :2])
        starts.extend(w.target_positions)
    for p in starts:
        inside = set(fs.planner.containing(p).tolist())
        assert inside and inside != {3}, p  # never only in the island (ellipsoid 3)


def test_state_accessors_are_read_only_snapshots() -> None:
    w = make_world()
    states = w.tracker_states
    with pytest.raises(ValueError):
        states[0, 0] = 1.0
    with pytest.raises(ValueError):
        w.target_positions[0, 0] = 1.0
    before = states.copy()
    w.step({0: [1.0, 1.0], 1: [1.0, -1.0]})
    np.testing.assert_array_equal(states, before)  # the old snapshot did not change
    assert w.tick == 1 and w.time_s == pytest.approx(DT)


def test_commands_are_applied_through_the_shared_plant() -> None:
    w = make_world(1, 2, 1, plant_substeps=4)
    for k in range(30):
        before = w.tracker_states.copy()
        cmds = command_schedule(k, 2)
        w.step(cmds)
        for i in range(2):
            expected = integrate_unicycle(before[i], cmds[i], DT, 4)
            got = w.tracker_states[i]
            np.testing.assert_array_equal(got[[0, 1, 3, 4]], expected[[0, 1, 3, 4]])
            assert math.remainder(got[2] - expected[2], 2 * math.pi) == pytest.approx(0, abs=1e-12)
            np.testing.assert_array_equal(w.last_commands[i], cmds[i])
        lim = UnicycleLimits()
        assert all(lim.state_within(s) for s in w.tracker_states)
        assert np.all((-math.pi <= w.tracker_states[:, 2]) & (w.tracker_states[:, 2] < math.pi))


def test_absent_tracker_brakes_to_rest() -> None:
    w = make_world(2, 2, 1)
    for _ in range(20):
        w.step({0: [1.0, 2.0], 1: [1.0, 2.0]})
    assert np.all(w.tracker_states[:, 3] > 1.0)
    for _ in range(40):  # v <= 3 m/s at 1 m/s^2: at rest within 3 s = 24 ticks
        before = w.tracker_states[1].copy()
        w.step({0: [1.0, 0.0]})
        np.testing.assert_array_equal(w.last_commands[1], braking_command(before, DT))
        assert w.tracker_states[1, 3] <= before[3]
    np.testing.assert_array_equal(w.tracker_states[1, 3:], [0.0, 0.0])
    assert w.tracker_states[0, 3] == pytest.approx(3.0)
    stopped = w.tracker_states[1].copy()
    w.step({})
    np.testing.assert_array_equal(w.tracker_states[1], stopped)  # at rest it stays put
    np.testing.assert_array_equal(w.last_commands[1], [0.0, 0.0])


@settings(max_examples=50, deadline=None)
@given(v=st.floats(0.0, 3.0), omega=st.floats(-3.0, 3.0))
def test_braking_command_is_bounded_and_never_overshoots(v: float, omega: float) -> None:
    state = np.array([0.0, 0.0, 0.3, v, omega])
    u = braking_command(state, DT)
    assert abs(u[0]) <= 1.0 and abs(u[1]) <= 2.0
    nxt = integrate_unicycle(state, u, DT, 4)
    assert 0.0 <= nxt[3] <= v
    assert abs(nxt[4]) <= abs(omega) + 1e-12 and nxt[4] * omega >= -1e-12


def test_given_initial_poses_are_used() -> None:
    w = make_world(
        0,
        2,
        2,
        tracker_initial_poses=((-4.0, -2.0, 0.5), (4.0, -2.0, -3.0)),
        target_initial_poses=((-3.0, 0.0, 1.0), (3.0, 0.0, 2.0)),
    )
    np.testing.assert_array_equal(w.tracker_states[:, :3], [[-4.0, -2.0, 0.5], [4.0, -2.0, -3.0]])
    np.testing.assert_array_equal(w.target_positions, [[-3.0, 0.0], [3.0, 0.0]])
    np.testing.assert_array_equal(w.target_headings, [1.0, 2.0])


def test_initial_pose_in_obstacle_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"'tracker_initial_poses' row 1 = \[0.0, -1.0, 0.0\].*obstacle"):
        make_world(0, 2, 1, tracker_initial_poses=((-4.0, -2.0, 0.0), (0.0, -1.0, 0.0)))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"eta_offsets_rad": (0.1, 0.2)}, "eta_offsets_rad.*0, 1 or num_targets=3"),
        ({"tracker_initial_poses": ((0.0, 0.0, 0.0),)}, "tracker_initial_poses.*need 2"),
        ({"target_initial_poses": ((0.0, 0.0),) * 3}, "each row must be"),
        ({"view_distance_m": -1.0}, "view_distance_m"),
        ({"plant_substeps": 0}, "plant_substeps"),
    ],
)
def test_bad_config_is_one_line_config_error(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        WorldConfig(num_trackers=2, num_targets=3, seed=0, **kwargs)


def test_poses_from_flat() -> None:
    assert poses_from_flat("x", [], 2) == ()
    assert poses_from_flat("x", [1, 2, 3, 4, 5, 6], 2) == ((1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    with pytest.raises(ConfigError, match="'x' = 4: values given, need 3 \\* 2"):
        poses_from_flat("x", [1, 2, 3, 4], 2)


def test_eta_follows_heading_plus_offset_and_viewpoints() -> None:
    offsets = (0.0, 0.5, -2.0)
    w = make_world(4, 1, 3, eta_offsets_rad=offsets, view_distance_m=1.5)
    for _ in range(50):
        w.step({})
        d = w.eta_angles - w.target_headings - np.array(offsets)
        assert np.all(np.abs(np.remainder(d + math.pi, 2 * math.pi) - math.pi) < 1e-12)
        eta = w.eta_angles
        expected = w.target_positions + 1.5 * np.column_stack([np.cos(eta), np.sin(eta)])
        np.testing.assert_allclose(w.viewpoints, expected, atol=1e-12)
    w1 = make_world(4, 1, 3, eta_offsets_rad=(0.25,))
    assert np.allclose(np.remainder(w1.eta_angles - w1.target_headings, 2 * math.pi), 0.25)


def test_bad_commands_are_rejected() -> None:
    w = make_world()
    with pytest.raises(IndexError, match="tracker index 5"):
        w.step({5: [0.0, 0.0]})
    with pytest.raises(ValueError, match="finite"):
        w.step({0: [math.nan, 0.0]})
    assert w.tick == 0  # nothing advanced


def test_target_waypoints_end_at_destination() -> None:
    w = make_world(5, 0, 2)
    for m in range(2):
        wps = w.target_waypoints(m)
        np.testing.assert_array_equal(wps[-1], w.target_destinations[m])


@given(st.lists(st.booleans(), min_size=60, max_size=60), st.integers(0, 3))
@settings(max_examples=15, deadline=None)
def test_early_targets_and_tracker_states_match_plain_stepping(early: list[bool], seed: int) -> None:
    """The lockstep world publishes tick k+1's targets and a tracker's next state before `step`:
    whether or not it looked ahead at a tick, the run is the same bit for bit."""
    fs = blocks_free_space()
    plain, ahead = make_world(seed, 2, 4, fs), make_world(seed, 2, 4, fs)
    for k, look in enumerate(early):
        commands = command_schedule(k, 2)
        if look:
            before = ahead.target_positions.copy()
            nxt = ahead.next_targets()
            np.testing.assert_array_equal(ahead.target_positions, before)  # still shows tick k
            early_states = {i: ahead.next_tracker_state(i, u) for i, u in commands.items()}
        ahead.step(commands)
        plain.step(commands)
        if look:
            np.testing.assert_array_equal(nxt.positions, ahead.target_positions)
            np.testing.assert_array_equal(nxt.eta_angles, ahead.eta_angles)
            for i, state in early_states.items():
                np.testing.assert_array_equal(state, ahead.tracker_states[i])
        np.testing.assert_array_equal(plain.tracker_states, ahead.tracker_states)
        np.testing.assert_array_equal(plain.target_positions, ahead.target_positions)
        np.testing.assert_array_equal(plain.target_headings, ahead.target_headings)
        np.testing.assert_array_equal(plain.target_turn_rates, ahead.target_turn_rates)
    assert plain.destinations_drawn == ahead.destinations_drawn


def test_next_tracker_state_rejects_a_bad_command() -> None:
    w = make_world()
    with pytest.raises(ValueError, match=r"tracker 1: command must be 2 finite numbers"):
        w.next_tracker_state(1, [float("nan"), 0.0])
