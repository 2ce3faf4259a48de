"""target_sim.targets: the targets' unicycle, PD heading control, waypoint logic and destinations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.errors import PlanningError
from helpers.target_sim_worlds import wall_free_space
from target_sim.config import TargetMotionConfig
from target_sim.targets import Route, TargetFleet, draw_destination, plan_route, reached, unicycle_step

DT = 0.125


def fine_unicycle(pos: np.ndarray, heading: float, v: float, omega: float, dt: float, n: int = 20000):
    """Reference: forward Euler with many tiny steps."""
    p, th = pos.astype(float).copy(), float(heading)
    h = dt / n
    for _ in range(n):
        p += h * v * np.array([math.cos(th), math.sin(th)])
        th += h * omega
    return p, th


@pytest.mark.parametrize("omega", [0.0, 1e-12, 0.7, -2.0])
def test_unicycle_step_matches_fine_integration(omega: float) -> None:
    pos, th = np.array([[1.0, -2.0]]), np.array([0.4])
    new_pos, new_th = unicycle_step(pos, th, 0.3, np.array([omega]), DT)
    ref_p, ref_th = fine_unicycle(pos[0], th[0], 0.3, omega, DT)
    np.testing.assert_allclose(new_pos[0], ref_p, atol=1e-6)
    assert new_th[0] == pytest.approx(ref_th, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    heading=st.floats(-math.pi, math.pi),
    omega=st.floats(-3.0, 3.0),
    speed=st.floats(0.0, 2.0),
)
def test_unicycle_step_arc_properties(heading: float, omega: float, speed: float) -> None:
    pos = np.zeros((1, 2))
    new_pos, new_th = unicycle_step(pos, np.array([heading]), speed, np.array([omega]), DT)
    # A chord of an arc of length v dt is at most v dt long; the heading turns by omega dt.
    assert np.linalg.norm(new_pos[0]) <= speed * DT + 1e-12
    assert abs(math.remainder(new_th[0] - heading - omega * DT, 2 * math.pi)) < 1e-9
    assert -math.pi <= new_th[0] < math.pi


def test_reached_by_distance_and_by_passing() -> None:
    route = Route(np.array([4.0, 0.0]), np.array([[2.0, 0.0], [4.0, 0.0]]), 0, np.array([0.0, 0.0]))
    assert not reached(route, np.array([1.0, 0.5]), 0.25)
    assert reached(route, np.array([1.9, 0.1]), 0.25)  # within tolerance
    assert reached(route, np.array([2.1, 1.5]), 0.25)  # far off to the side but past the waypoint line


def fleet(seed: int, positions, headings, cfg: TargetMotionConfig | None = None) -> TargetFleet:
    fs = wall_free_space()
    return TargetFleet(
        cfg or TargetMotionConfig(),
        fs.obstacle_map,
        fs.planner,
        np.random.default_rng(seed),
        np.asarray(positions, float),
        np.asarray(headings, float),
        DT,
    )


def test_destinations_are_free_reachable_and_inside_ellipsoids() -> None:
    fs = wall_free_space()
    cfg = TargetMotionConfig()
    rng = np.random.default_rng(3)
    start = np.array([-3.0, 0.0])
    for _ in range(40):
        d = draw_destination(fs.obstacle_map, fs.planner, rng, start, cfg)
        assert fs.obstacle_map.clearance(d)[0] > cfg.destination_margin_m
        assert fs.planner.containing(d).size > 0
        assert math.isfinite(fs.planner.distance(start, d))


def test_no_destination_raises_planning_error() -> None:
    fs = wall_free_space()
    cfg = TargetMotionConfig(destination_margin_m=50.0, max_destination_draws=3)
    with pytest.raises(PlanningError, match="no reachable destination"):
        draw_destination(fs.obstacle_map, fs.planner, np.random.default_rng(0), np.zeros(2), cfg)


def test_route_goes_through_the_passage() -> None:
    fs = wall_free_space()
    route = plan_route(fs.planner, np.array([-4.0, -2.0]), np.array([4.0, -2.0]))
    assert route.waypoints.shape == (3, 2)  # edge points 0-1, 1-2, then the goal
    np.testing.assert_array_equal(route.waypoints[-1], [4.0, -2.0])
    assert np.all(route.waypoints[:2, 1] > 1.0)  # over the wall


def heading_error(f: TargetFleet) -> float:
    to_wp = f.routes[0].current - f.positions[0]
    return abs(math.remainder(math.atan2(to_wp[1], to_wp[0]) - f.headings[0], 2 * math.pi))


def test_target_speed_is_constant_and_heading_converges() -> None:
    f = fleet(0, [[-4.0, -2.0]], [0.0])
    f.headings = np.array([math.atan2(*(f.routes[0].current - f.positions[0])[::-1]) + math.pi])  # face away
    assert heading_error(f) == pytest.approx(math.pi)
    for _ in range(40):
        before = f.positions.copy()
        f.step()
        # Arc length v dt at constant speed: the chord is v dt sinc(omega dt / 2).
        half = 0.5 * f.turn_rates[0] * DT
        chord = 0.3 * DT * (math.sin(half) / half if half else 1.0)
        assert np.linalg.norm(f.positions - before) == pytest.approx(chord, rel=1e-9)
        assert np.all(np.abs(f.turn_rates) <= TargetMotionConfig().max_turn_rate_rps)
    assert heading_error(f) < 0.05  # the PD controller turned it towards the waypoint


def test_targets_cross_to_the_other_room_and_get_new_destinations() -> None:
    fs = wall_free_space()
    f = fleet(1, [[-4.0, -2.0], [4.0, 2.0]], [0.0, 0.0])
    first = [r.destination.copy() for r in f.routes]
    inside_obstacle = 0
    steps = 4000  # 500 s at 0.3 m/s = 150 m of driving
    for _ in range(steps):
        f.step()
        inside_obstacle += int(fs.obstacle_map.in_obstacle(f.positions).sum())
    assert f.destinations_drawn > 2 + 5  # several arrivals each
    assert not all(np.array_equal(a, r.destination) for a, r in zip(first, f.routes, strict=True))
    assert inside_obstacle <= 0.01 * steps * 2
