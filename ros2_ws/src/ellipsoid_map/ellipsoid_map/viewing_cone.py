"""The viewing cone: the one visit test (docs/architecture.md, section 10), shared by the coordinator, the trackers and the scorer.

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

import numpy as np

DEFAULT_R_MAX_M = 2.0
DEFAULT_HALF_ANGLE_DEG = 30.0
DEFAULT_HALF_ANGLE_RAD = math.radians(DEFAULT_HALF_ANGLE_DEG)  # == math.pi / 6 exactly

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
