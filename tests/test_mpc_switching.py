"""Switching indices h_t, h_e and the target prediction (tracker_mpc.switching)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.viewing_cone import in_viewing_cone
from tracker_mpc.switching import (
    constraint_switch_index,
    cost_selector,
    ellipsoid_activity,
    predict_target,
    viewpoint_switch_index,
    waypoint_switch_index,
)

N = 40
LEFT = Ellipsoid.from_axes(np.array([0.0, 0.0]), np.array([2.0, 1.0]))
RIGHT = Ellipsoid.from_axes(np.array([3.0, 0.0]), np.array([2.0, 1.0]))


def _line(x0: float, x1: float) -> np.ndarray:
    return np.stack([np.linspace(x0, x1, N), np.zeros(N)], axis=1)


def test_predict_target_keeps_heading_speed_and_eta() -> None:
    pos, etas, angles = predict_target([1.0, 2.0], math.pi / 2, 0.3, 0.25, N, 0.125)
    np.testing.assert_allclose(pos[0], [1.0, 2.0 + 0.3 * 0.125])
    np.testing.assert_allclose(pos[-1], [1.0, 2.0 + 0.3 * 5.0], atol=1e-12)
    np.testing.assert_allclose(etas, np.tile([math.cos(0.25), math.sin(0.25)], (N, 1)))
    np.testing.assert_allclose(angles, 0.25)


def test_waypoint_switch_is_the_first_knot_within_the_radius() -> None:
    knots = _line(0.0, 3.9)  # 0.1 m apart
    assert waypoint_switch_index(knots, [2.0, 0.0], 0.55) == 16  # knot 16 is at x = 1.5
    assert waypoint_switch_index(knots, [20.0, 0.0], 0.5) == N + 1  # never: cost 1 over the whole horizon


def test_viewpoint_switch_uses_the_visit_cone() -> None:
    knots = _line(-3.0, 3.0)
    targets = np.zeros((N, 2))
    eta = np.full(N, math.pi)  # viewpoint on the -x side
    h = viewpoint_switch_index(knots, targets, eta, 2.0, math.pi / 6)
    inside = in_viewing_cone(knots, targets, eta)
    assert inside[h - 1] and not inside[: h - 1].any()
    assert viewpoint_switch_index(knots, targets, np.zeros(N), 2.0, math.pi / 6) > 1


def test_constraint_switch_at_the_first_knot_in_both() -> None:
    knots = _line(-1.5, 4.5)
    h = constraint_switch_index(knots, LEFT, RIGHT, 1.0, same=False)
    both = (LEFT.level(knots) <= 1) & (RIGHT.level(knots) <= 1)
    assert both[h - 1] and not both[: h - 1].any()
    assert constraint_switch_index(knots, LEFT, LEFT, 1.0, same=True) == N + 1
    stay = _line(-1.5, -1.0)
    assert constraint_switch_index(stay, LEFT, RIGHT, 1.0, same=False) == N + 1


@settings(max_examples=50, deadline=None)
@given(st.integers(1, N + 1))
def test_activity_covers_every_knot_and_interval_with_one_switch_knot(h_e: int) -> None:
    knot, inner = ellipsoid_activity(h_e, N, same=False)
    assert knot.shape == inner.shape == (2, N)
    assert knot.any(axis=0).all() and inner.any(axis=0).all()  # nothing unconstrained
    both_knots = np.flatnonzero(knot.all(axis=0))
    assert both_knots.tolist() == ([h_e - 1] if h_e <= N else [])  # knot h_e lies in both
    assert not inner.all(axis=0).any()  # each interval's inside in exactly one ellipsoid
    # the inside of interval k (knots k..k+1) is bounded only by ellipsoids that also bound both its ends
    for k in range(N):
        for i in np.flatnonzero(inner[:, k]):
            assert knot[i, k] and (k == 0 or knot[i, k - 1])


def test_activity_with_one_ellipsoid() -> None:
    knot, inner = ellipsoid_activity(5, N, same=True)
    assert knot[0].all() and inner[0].all() and not knot[1].any() and not inner[1].any()


def test_cost_selector() -> None:
    sigma = cost_selector(4, N)
    assert sigma[:3].tolist() == [1.0, 1.0, 1.0] and not sigma[3:].any()
    assert cost_selector(N + 1, N).all()
