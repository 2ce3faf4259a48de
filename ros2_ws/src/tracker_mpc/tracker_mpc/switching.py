"""The paper's switching indices (Sec. IV-A/B, V-C) and the target prediction over the horizon.

Knots are numbered 1..N (knot 0 is the measured state); an index N + 1
means "never" (only the first cost / first ellipsoid over the whole horizon).

* h_t (cost switch): the first predicted knot within ``radius`` of waypoint 1
  or, in viewpoint mode, the first predicted knot inside the target's
  viewing cone (the coordinator's visit test, one implementation).
* h_e (constraint switch): the first predicted knot inside both ellipsoids
  (else the first inside the second).  Ellipsoid 1 bounds knots 1..h_e and
  ellipsoid 2 knots h_e..N, so knot h_e lies in both and each interval lies
  in one convex set: the whole trajectory stays in the union.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.viewing_cone import in_viewing_cone

FloatArray = NDArray[np.float64]


def predict_target(
    position: ArrayLike, heading_rad: float, speed_mps: float, eta_rad: float, horizon_steps: int, dt_s: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Target positions (N, 2), eta unit vectors (N, 2) and eta angles (N,) at knots 1..N.

    No control input over the horizon: the first-order unicycle keeps its
    heading and speed, so the viewing direction (fixed relative to the heading)
    stays constant too.
    """
    p = np.asarray(position, dtype=np.float64).reshape(2)
    t = dt_s * np.arange(1, horizon_steps + 1)
    heading, eta = float(heading_rad), float(eta_rad)
    direction = np.array([math.cos(heading), math.sin(heading)])  # math's cos and sin are numpy's, bit for bit
    positions = p[None, :] + speed_mps * t[:, None] * direction[None, :]
    angles = np.full(horizon_steps, eta)
    etas = np.empty((horizon_steps, 2))
    etas[:] = (math.cos(eta), math.sin(eta))
    return positions, etas, angles


def _first_true(mask: NDArray[np.bool_]) -> int:
    """1-based index of the first True (knot number), len + 1 if none."""
    hits = np.flatnonzero(mask)
    return int(hits[0]) + 1 if hits.size else int(mask.size) + 1


def waypoint_switch_index(knot_positions: ArrayLike, waypoint: ArrayLike, radius_m: float) -> int:
    """h_t in waypoint mode: first knot within ``radius_m`` of the waypoint."""
    pos = np.asarray(knot_positions, dtype=np.float64)
    return _first_true(np.linalg.norm(pos - np.asarray(waypoint, dtype=np.float64), axis=1) <= radius_m)


def viewpoint_switch_index(
    knot_positions: ArrayLike,
    target_positions: ArrayLike,
    eta_angles: ArrayLike,
    r_max_m: float,
    half_angle_rad: float,
) -> int:
    """h_t in viewpoint mode: first knot inside the (predicted) target's viewing cone."""
    inside = in_viewing_cone(
        np.asarray(knot_positions), np.asarray(target_positions), np.asarray(eta_angles), r_max_m, half_angle_rad
    )
    return _first_true(np.asarray(inside, dtype=bool))


def constraint_switch_index(
    knot_positions: ArrayLike, first: Ellipsoid, second: Ellipsoid, level_max: float, same: bool
) -> int:
    """h_e: first knot in both ellipsoids, else first knot in the second, else N + 1."""
    pos = np.asarray(knot_positions, dtype=np.float64)
    if same:
        return pos.shape[0] + 1
    in1 = first.level(pos) <= level_max
    in2 = second.level(pos) <= level_max
    h = _first_true(in1 & in2)
    return h if h <= pos.shape[0] else _first_true(in2)


def ellipsoid_activity(h_e: int, horizon_steps: int, same: bool) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Which ellipsoid bounds what: (knot_active (2, N) for knots 1..N, inner_active (2, N) for intervals 0..N-1).

    Ellipsoid 1 bounds knots 1..h_e and the insides of the intervals ending
    at them; ellipsoid 2 bounds knots h_e..N and the insides of the intervals
    starting at them.  Knot h_e is in both, each interval inside one convex
    set.  With ``same`` (one ellipsoid) only ellipsoid 1 is used.
    """
    knots = np.arange(1, horizon_steps + 1)  # knot k + 1 ends interval k
    if same:
        everywhere = np.ones(horizon_steps, dtype=bool)
        return np.vstack([everywhere, ~everywhere]), np.vstack([everywhere, ~everywhere])
    knot_active = np.vstack([knots <= h_e, knots >= h_e])
    inner_active = np.vstack([knots <= h_e, knots - 1 >= h_e])
    return knot_active, inner_active


def cost_selector(h_t: int, horizon_steps: int) -> FloatArray:
    """sigma_k = 1(k < h_t) for knots k = 1..N: slot 1 before the switch, slot 2 from it on."""
    return (np.arange(1, horizon_steps + 1) < h_t).astype(np.float64)
