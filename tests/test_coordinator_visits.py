"""Visit detection: ellipsoid_map.viewing_cone.in_viewing_cone (the one visit test)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from coordinator.visits import detect_visits
from ellipsoid_map.viewing_cone import in_viewing_cone

R = 2.0
HALF = math.pi / 6


def _at(target: np.ndarray, dist: float, angle: float) -> np.ndarray:
    return target + dist * np.array([math.cos(angle), math.sin(angle)])


def test_inside_on_the_axis_and_outside_by_radius() -> None:
    target = np.array([1.0, -2.0])
    eta = 0.3
    assert in_viewing_cone(_at(target, 1.0, eta), target, eta)
    assert in_viewing_cone(_at(target, 1.99, eta + 0.4), target, eta)
    assert not in_viewing_cone(_at(target, 2.01, eta), target, eta)
    assert not in_viewing_cone(_at(target, 50.0, eta), target, eta)


def test_outside_by_angle_including_behind() -> None:
    target = np.zeros(2)
    eta = -1.2
    assert not in_viewing_cone(_at(target, 1.0, eta + HALF + 0.01), target, eta)
    assert not in_viewing_cone(_at(target, 1.0, eta - HALF - 0.01), target, eta)
    assert not in_viewing_cone(_at(target, 1.0, eta + math.pi), target, eta)
    assert not in_viewing_cone(_at(target, 1.0, eta + math.pi / 2), target, eta)


def test_boundary_counts_as_visit() -> None:
    target = np.array([3.0, 4.0])
    for eta in (0.0, 1.0, math.pi, -2.5):
        assert in_viewing_cone(_at(target, R, eta), target, eta), "radius boundary"
        assert in_viewing_cone(_at(target, 1.0, eta + HALF), target, eta), "angle boundary (+)"
        assert in_viewing_cone(_at(target, 1.0, eta - HALF), target, eta), "angle boundary (-)"
        assert in_viewing_cone(_at(target, R, eta + HALF), target, eta), "corner"
        assert not in_viewing_cone(_at(target, R * (1 + 1e-9), eta), target, eta)
        assert not in_viewing_cone(_at(target, 1.0, eta + HALF + 1e-6), target, eta)
    # apex: the tracker on the target is inside the closed cone
    assert in_viewing_cone(target, target, 0.7)


def test_eta_wraps_and_parameters_change_the_cone() -> None:
    target = np.zeros(2)
    tracker = _at(target, 1.0, math.pi - 0.1)
    assert in_viewing_cone(tracker, target, -math.pi + 0.1)  # 0.2 rad apart across the +-pi seam
    assert in_viewing_cone(tracker, target, 3 * math.pi - 0.1)
    far = _at(target, 3.0, 0.0)
    assert not in_viewing_cone(far, target, 0.0)
    assert in_viewing_cone(far, target, 0.0, r_max_m=3.5)
    wide = _at(target, 1.0, 1.0)
    assert not in_viewing_cone(wide, target, 0.0)
    assert in_viewing_cone(wide, target, 0.0, half_angle_rad=math.radians(60))


def test_broadcasting_shapes() -> None:
    targets = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    etas = np.array([0.0, math.pi, math.pi / 2])
    trackers = np.array([[1.0, 0.0], [9.0, 0.0], [5.0, 5.0], [0.0, 11.0]])
    pairwise = in_viewing_cone(trackers[:, None, :], targets[None, :, :], etas[None, :])
    assert pairwise.shape == (4, 3) and pairwise.dtype == bool
    expected = np.zeros((4, 3), dtype=bool)
    expected[0, 0] = expected[1, 1] = expected[3, 2] = True
    np.testing.assert_array_equal(pairwise, expected)


coord = st.floats(min_value=-20, max_value=20, allow_nan=False)
angle = st.floats(min_value=-4 * math.pi, max_value=4 * math.pi, allow_nan=False)


@given(coord, coord, coord, coord, angle, angle)
def test_rotation_and_translation_invariance(
    tx: float, ty: float, px: float, py: float, eta: float, rot: float
) -> None:
    target = np.array([tx, ty])
    tracker = np.array([px, py])
    c, s = math.cos(rot), math.sin(rot)
    rotation = np.array([[c, -s], [s, c]])
    shift = np.array([3.7, -1.1])
    base = bool(in_viewing_cone(tracker, target, eta))
    moved = bool(in_viewing_cone(rotation @ tracker + shift, rotation @ target + shift, eta + rot))
    rel = tracker - target
    dist = float(np.hypot(*rel))
    if dist > 0:
        off = abs(math.remainder(math.atan2(rel[1], rel[0]) - eta, 2 * math.pi))
        margin = min(abs(dist - R), dist * abs(off - HALF))
        if margin < 1e-6:
            return  # too close to the boundary for the rotated copy to agree bit-for-bit
    assert base == moved


# On the apex, or far enough from it that the tracker's coordinates (about 4e-16 apart near the target)
# still give it the direction eta + off: closer than that, the rounded offset points anywhere.
apex_distance = st.one_of(st.just(0.0), st.floats(min_value=1e-9, max_value=1.95))


@given(angle, apex_distance, st.floats(min_value=-0.5, max_value=0.5))
def test_target_heading_rotated_with_the_tracker_keeps_the_visit(eta: float, dist: float, off: float) -> None:
    target = np.array([2.0, -3.0])
    tracker = _at(target, dist, eta + off)
    assert in_viewing_cone(tracker, target, eta)
    # rotating only the heading by more than the cone's width loses the visit (unless on the apex)
    if dist > 1e-3:
        assert not in_viewing_cone(tracker, target, eta + off + HALF + 0.05)


def test_detect_visits_only_fresh_trackers() -> None:
    targets = np.array([[0.0, 0.0], [10.0, 0.0]])
    etas = np.array([0.0, 0.0])
    trackers = np.array([[1.0, 0.0], [11.0, 0.0], [1.0, 0.1]])
    fresh = np.array([True, True, False])
    pairs = detect_visits(trackers, fresh, targets, etas, r_max_m=R, half_angle_rad=HALF)
    assert pairs == [(0, 0), (1, 1)]
    assert detect_visits(trackers, np.zeros(3, dtype=bool), targets, etas, R, HALF) == []
