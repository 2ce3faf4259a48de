"""Routes with hysteresis on the first ellipsoid (tracker_mpc.route) on a hand-made ring of ellipsoids."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.graph import build_graph
from ellipsoid_map.planning import Planner
from tracker_mpc.route import choose_route, fresh_route, route_from

# A square ring: bottom, right, top, left bars; each corner is the overlap of two bars.
BARS = [
    Ellipsoid.from_axes(np.array([0.0, -3.0]), np.array([4.5, 1.0])),  # 0 bottom
    Ellipsoid.from_axes(np.array([3.0, 0.0]), np.array([1.0, 4.5])),  # 1 right
    Ellipsoid.from_axes(np.array([0.0, 3.0]), np.array([4.5, 1.0])),  # 2 top
    Ellipsoid.from_axes(np.array([-3.0, 0.0]), np.array([1.0, 4.5])),  # 3 left
]
PLANNER = Planner(build_graph(BARS))


def _ring_point(t: float) -> np.ndarray:
    """A point on the ring's centre line, t in [0, 4) going bottom -> right -> top -> left."""
    side, s = int(t) % 4, (t % 1.0) * 6.0 - 3.0
    return np.array([[s, -3.0], [3.0, s], [-s, 3.0], [-3.0, -s]][side])


def test_the_ring_is_a_cycle() -> None:
    assert sorted((e.i, e.j) for e in PLANNER.graph.edges) == [(0, 1), (0, 3), (1, 2), (2, 3)]


@settings(max_examples=40, deadline=None)
@given(st.floats(0.0, 3.999), st.floats(0.0, 3.999))
def test_route_from_the_planners_first_ellipsoid_is_the_plan(ta: float, tb: float) -> None:
    start, goal = _ring_point(ta), _ring_point(tb)
    plan = PLANNER.plan(start, goal)
    route = route_from(PLANNER, start, plan.ellipsoids[0], goal)
    assert route.ellipsoids == plan.ellipsoids
    np.testing.assert_allclose(route.waypoints, plan.waypoints)
    assert route.length == pytest.approx(plan.length)


def test_no_previous_pair_means_the_fresh_plan() -> None:
    start, goal = np.array([-2.0, -3.0]), np.array([2.0, 3.0])
    chosen, alternative = choose_route(PLANNER, start, goal, None, 0.995, 1.0)
    assert chosen.ellipsoids == PLANNER.plan(start, goal).ellipsoids and alternative is None


def test_keeps_the_previous_first_ellipsoid_when_routes_are_close() -> None:
    # In the bottom-left corner (bars 0 and 3) heading for the top-right corner: both ways round are
    # about as long.  Whichever way the tracker was going, it keeps going that way.
    start, goal = np.array([-2.9, -2.9]), np.array([2.9, 2.9])
    for previous, first in (((0, 1), 0), ((3, 2), 3)):
        chosen, alternative = choose_route(PLANNER, start, goal, previous, 0.995, 1.0)
        assert chosen.ellipsoids[0] == first
        assert alternative is None or alternative.ellipsoids[0] != first


def test_switches_when_the_fresh_route_is_much_shorter() -> None:
    # On the bottom bar near its left end, previously going left (bars 3 -> 2) to a goal on the bottom
    # bar's right end: staying in bar 3 would go all the way round.
    start, goal = np.array([-2.8, -3.0]), np.array([2.5, -3.0])
    chosen, alternative = choose_route(PLANNER, start, goal, (3, 2), 0.995, 1.0)
    assert chosen.ellipsoids == [0]
    assert alternative is not None and alternative.ellipsoids[0] == 3


def test_progress_into_the_second_ellipsoid_moves_the_route_on() -> None:
    # In the bottom-left corner (inside bars 0 and 3): the previous M_2 is where the tracker went on to.
    start, goal = np.array([-2.9, -2.9]), np.array([2.9, 2.9])
    assert BARS[0].level(start)[0] < 0.995 and BARS[3].level(start)[0] < 0.995
    for previous in ((3, 0), (0, 3)):
        chosen, _ = choose_route(PLANNER, start, goal, previous, 0.995, 1.0)
        assert chosen.ellipsoids[0] == previous[1]


def test_fresh_route_matches_the_planner() -> None:
    start, goal = np.array([0.0, -3.0]), np.array([0.0, 3.0])
    route, plan = fresh_route(PLANNER, start, goal), PLANNER.plan(start, goal)
    assert route.ellipsoids == plan.ellipsoids and route.length == plan.length
