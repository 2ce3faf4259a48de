"""One coordinator tick without ROS (coordinator.core): liveness, visits, t_seen, visit order."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coordinator.assignment import Method
from coordinator.core import CoordinatorConfig, CoordinatorCore, TrackerFix
from ellipsoid_map.errors import ConfigError
from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.map_loading import load_map

WALL_MAP = Path(__file__).parent / "data" / "coord_wall.yaml"
DT = 0.125


@functools.cache
def wall() -> FreeSpace:
    return build_free_space(load_map(WALL_MAP), spacing=1.0)


def make_core(method: Method = Method.DYNAMIC_ELLIPSOID, trackers: int = 2, targets: int = 3, **kw) -> CoordinatorCore:
    fs = wall()
    cfg = CoordinatorConfig(method=method, seed=0, num_trackers=trackers, num_targets=targets, dt_s=DT, **kw)
    return CoordinatorCore(cfg, fs.graph, fs.planner)


def fix(tick: int, x: float, y: float) -> TrackerFix:
    return TrackerFix(odom_tick=tick, xy=np.array([x, y]))


TARGETS = np.array([[-5.0, 3.0], [5.0, 3.0], [5.0, -3.0]])
AWAY = np.full(3, -math.pi / 2)  # eta pointing down: trackers above the targets see nothing


def assigned(result) -> list[int]:
    return sorted(j for a in result.assignments for j in a)


@pytest.mark.parametrize("method", list(Method))
def test_tracker_whose_odometry_stops_loses_its_targets_and_gets_them_back(method: Method) -> None:
    core = make_core(method)
    left, right = (-5.0, 4.5), (5.0, 4.5)
    # tick 0..9 both live; tracker 1's odometry stops after tick 5
    for tick in range(10):
        fixes = [fix(tick, *left), fix(min(tick, 5), *right)]
        result = core.step(tick, fixes, TARGETS, AWAY)
        assert result.live.tolist() == [True, True], tick  # 4-tick timeout (0.5 s)
        assert assigned(result) == [0, 1, 2]
        assert result.assignments[1], "the tracker on the right owns the targets on the right"
    for tick in range(10, 14):
        result = core.step(tick, [fix(tick, *left), fix(5, *right)], TARGETS, AWAY)
        assert result.live.tolist() == [True, False]
        assert result.assignments[1] == []
        assert sorted(result.assignments[0]) == [0, 1, 2]
        assert result.owner_of_target.tolist() == [0, 0, 0]
    # back at tick 14: work again at once
    result = core.step(14, [fix(14, *left), fix(14, *right)], TARGETS, AWAY)
    assert result.live.tolist() == [True, True]
    assert result.assignments[1] and assigned(result) == [0, 1, 2]


def test_no_odometry_yet_means_not_live_and_no_one_live_means_empty() -> None:
    core = make_core()
    result = core.step(0, [None, fix(0, 5.0, 4.5)], TARGETS, AWAY)
    assert result.live.tolist() == [False, True]
    assert result.assignments[0] == [] and sorted(result.assignments[1]) == [0, 1, 2]
    result = core.step(20, [None, fix(0, 5.0, 4.5)], TARGETS, AWAY)
    assert result.live.tolist() == [False, False]
    assert result.assignments == [[], []]
    assert result.owner_of_target.tolist() == [-1, -1, -1]


def test_visits_stamp_t_seen_and_reorder() -> None:
    core = make_core(trackers=1, targets=2, w_staleness_mps=8.0)
    targets = np.array([[-5.0, 3.0], [5.0, 3.0]])
    eta = np.array([math.pi / 2, math.pi / 2])  # view from above
    near_t0 = (-5.0, 4.0)  # 1 m above target 0: in its cone
    result = core.step(80, [fix(80, *near_t0)], targets, eta)  # t = 10 s
    assert result.visits == [(0, 0)]
    np.testing.assert_allclose(core.seen.t_seen_s, [10.0, 0.0])
    # target 0 just seen and near, target 1 unseen for 10 s and ~10 m away: staleness wins
    assert result.assignments[0] == [1, 0]
    # a stale position (odometry from an older tick) detects nothing
    result = core.step(81, [fix(80, *near_t0)], targets, eta)
    assert result.visits == []
    np.testing.assert_allclose(core.seen.t_seen_s, [10.0, 0.0])


def test_distance_wins_without_staleness_weight() -> None:
    core = make_core(trackers=1, targets=2, w_staleness_mps=0.0)
    targets = np.array([[-5.0, 3.0], [5.0, 3.0]])
    eta = np.array([math.pi / 2, math.pi / 2])
    result = core.step(80, [fix(80, -5.0, 4.0)], targets, eta)
    assert result.assignments[0] == [0, 1]


def test_visit_by_a_non_owner_counts() -> None:
    core = make_core(trackers=2, targets=1)
    target = np.array([[0.0, 3.0]])
    result = core.step(4, [fix(4, 0.0, 4.5), fix(4, -6.0, 5.0)], target, np.array([-math.pi / 2]))
    assert result.visits == [] and result.owner_of_target.tolist() == [0]
    # tracker 1 (not the owner) is in the cone below the target
    result = core.step(5, [fix(5, 0.0, 4.5), fix(5, 0.0, 1.5)], target, np.array([-math.pi / 2]))
    assert result.visits == [(1, 0)]
    assert core.seen.t_seen_s[0] == pytest.approx(5 * DT)


@settings(max_examples=30, deadline=None)
@given(
    st.sampled_from(list(Method)),
    st.integers(min_value=0, max_value=2**31 - 1),
    st.lists(st.integers(min_value=-1, max_value=6), min_size=3, max_size=3),
)
def test_invariant_each_target_in_exactly_one_live_trackers_list(
    method: Method, seed: int, odom_age: list[int]
) -> None:
    fs = wall()
    rng = np.random.default_rng(seed)
    core = make_core(method, trackers=3, targets=6)
    tick = 10
    positions = fs.obstacle_map.sample_free(rng, 3)
    fixes = [None if age < 0 else TrackerFix(tick - age, positions[i]) for i, age in enumerate(odom_age)]
    targets = fs.obstacle_map.sample_free(rng, 6)
    result = core.step(tick, fixes, targets, rng.uniform(-math.pi, math.pi, 6))
    live = [a >= 0 and a <= 4 for a in odom_age]
    assert result.live.tolist() == live
    for i, a in enumerate(result.assignments):
        if not live[i]:
            assert a == []
    if any(live):
        assert assigned(result) == list(range(6))
        for i, a in enumerate(result.assignments):
            assert all(result.owner_of_target[j] == i for j in a)
    else:
        assert assigned(result) == []


def test_config_validation_messages() -> None:
    fs = wall()
    base = dict(method=Method.DYNAMIC_ELLIPSOID, seed=0, num_trackers=2, num_targets=3, dt_s=DT)
    for field, value, pattern in [
        ("num_trackers", 0, "parameter num_trackers: 0 must be at least 1"),
        ("w_staleness_mps", -1.0, "parameter w_staleness_mps: -1.0 must not be negative"),
        ("r_max_m", 0.0, "parameter r_max_m: 0.0 must be positive"),
        ("view_half_angle_rad", math.radians(200), r"parameter view_half_angle_deg: 200.0* must be in \(0, 180\]"),
        ("odom_timeout_s", float("nan"), "parameter odom_timeout_s: nan is not a finite number"),
    ]:
        with pytest.raises(ConfigError, match=pattern):
            CoordinatorConfig(**{**base, field: value})
    core = CoordinatorCore(CoordinatorConfig(**base), fs.graph, fs.planner)
    with pytest.raises(ConfigError, match="parameter num_targets: 3, but tick 2 has 2 targets"):
        core.step(2, [None, None], TARGETS[:2], AWAY[:2])
