"""The one visit test, used online by the coordinator and offline by the scorer
(docs/architecture.md#10-decisions-the-paper-leaves-open).

A tracker visits a target when it is inside the target's viewing cone: the
vector x~ = tracker - target has length at most r_max and makes an angle of
at most half_angle with the desired viewing direction eta (a unit vector at
angle eta from the x axis, pointing from the target to the desired
viewpoint).  The cone is closed: its boundary (length exactly r_max, angle
exactly half_angle) and its apex (tracker on the target, x~ = 0) count as a
visit.  A relative tolerance absorbs the rounding of points constructed on
the boundary, so a boundary point built as target + r_max (cos a, sin a)
still counts.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from ellipsoid_map.errors import ConfigError

DEFAULT_R_MAX_M = 2.0
DEFAULT_HALF_ANGLE_RAD = math.pi / 6

# Which cone entries count as a visit (paper Sec. V-C: a tracker's current target, the first of its
# visit order). `current`: only that one; `assigned`: any target assigned to the tracker; `any`: any
# tracker in any target's cone (the geometry alone). The coordinator marks t_seen and publishes
# /coordinator/visits under the rule; the scorer rescores a bag under each (docs/coordinator.md).
VISIT_RULES = ("current", "assigned", "any")
DEFAULT_VISIT_RULE = "any"  # single runs; the experiment runner uses EXPERIMENT_VISIT_RULE
EXPERIMENT_VISIT_RULE = "current"


def check_visit_rule(rule: str) -> str:
    if rule not in VISIT_RULES:
        raise ConfigError(f"visit_rule {rule!r}: expected one of {', '.join(VISIT_RULES)}")
    return rule


def counts_as_visit(rule: str, target: int, following: Sequence[int]) -> bool:
    """Whether a tracker in `target`'s cone visits it under `rule`; `following` = the targets of the
    assignment the tracker is following, in visit order."""
    if rule == "any":
        return True
    if rule == "current":
        return len(following) > 0 and int(following[0]) == target
    return target in following


def counted_visits(pairs: Iterable[tuple[int, int]], following: Sequence[Sequence[int]],
                   rule: str) -> list[tuple[int, int]]:
    """The (tracker, target) pairs that count under `rule`; following[i] = tracker i's assignment."""
    return [(i, j) for i, j in pairs if counts_as_visit(rule, j, following[i] if i < len(following) else ())]


# Rounding slack for the closed boundary: ~1e3 ulps, far below anything physical.
_REL_TOL = 1e-12
_ANGLE_TOL_RAD = 1e-9


def in_viewing_cone(
    tracker_xy: np.ndarray,
    target_xy: np.ndarray,
    eta_angle: np.ndarray | float,
    r_max_m: float = DEFAULT_R_MAX_M,
    half_angle_rad: float = DEFAULT_HALF_ANGLE_RAD,
) -> np.ndarray:
    """Boolean array (broadcast shape of the inputs without the last axis): tracker inside the cone.

    tracker_xy, target_xy: (..., 2) positions; eta_angle: (...) desired viewing
    direction angles in radians (world frame).  All three broadcast together.
    """
    tracker = np.asarray(tracker_xy, dtype=np.float64)
    target = np.asarray(target_xy, dtype=np.float64)
    eta = np.asarray(eta_angle, dtype=np.float64)
    rel = tracker - target
    rx, ry = rel[..., 0], rel[..., 1]
    ex, ey = np.cos(eta), np.sin(eta)
    dist = np.hypot(rx, ry)
    # atan2(|cross|, dot) is accurate at every angle (arccos of a normalised dot is not near 0 and pi).
    angle = np.arctan2(np.abs(rx * ey - ry * ex), rx * ex + ry * ey)
    near = dist <= r_max_m * (1.0 + _REL_TOL)
    aligned = (angle <= half_angle_rad + _ANGLE_TOL_RAD) | (dist == 0.0)
    return np.asarray(near & aligned)


def detect_visits(
    tracker_xy: np.ndarray,
    tracker_fresh: np.ndarray,
    target_xy: np.ndarray,
    eta_angles: np.ndarray,
    r_max_m: float = DEFAULT_R_MAX_M,
    half_angle_rad: float = DEFAULT_HALF_ANGLE_RAD,
) -> list[tuple[int, int]]:
    """(tracker, target) pairs in the viewing cone, sorted; only trackers whose position is fresh count.

    Any tracker visiting any target counts (not only the target's owner): a
    visit is a property of the geometry, which is what the scorer measures.
    """
    trackers = np.asarray(tracker_xy, dtype=np.float64).reshape(-1, 2)
    targets = np.asarray(target_xy, dtype=np.float64).reshape(-1, 2)
    fresh = np.asarray(tracker_fresh, dtype=bool).reshape(-1)
    if trackers.shape[0] == 0 or targets.shape[0] == 0:
        return []
    inside = in_viewing_cone(
        trackers[:, None, :], targets[None, :, :], np.asarray(eta_angles)[None, :], r_max_m, half_angle_rad
    )
    inside &= fresh[:, None]
    return [(int(i), int(j)) for i, j in zip(*np.nonzero(inside))]
