"""Target agents (paper Sec. V-A): first-order unicycles driving to random free destinations.

Each target moves at a constant speed; its turn rate comes from a PD controller on the heading
error towards the next waypoint of its ellipsoid-graph plan (`Planner.plan`).  On arrival at its
destination it draws a new one: a free point with a clearance margin, inside the ellipsoid union
and reachable in the graph from where the target is.  No ROS imports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ellipsoid_map.errors import DecompositionError, PlanningError
from ellipsoid_map.obstacle_map import ObstacleMap
from ellipsoid_map.unicycle import wrap_angle

from .config import TargetMotionConfig

FloatArray = NDArray[np.float64]


class PlanLike(Protocol):
    waypoints: FloatArray


class GraphLike(Protocol):
    def components(self) -> list[list[int]]: ...


class PlannerLike(Protocol):
    """The part of `ellipsoid_map.planning.Planner` the world uses."""

    graph: GraphLike

    def containing(self, x: FloatArray) -> NDArray[np.int_]: ...
    def plan(self, start: FloatArray, goal: FloatArray) -> PlanLike: ...
    def distance(self, x1: FloatArray, x2: FloatArray) -> float: ...


def in_ellipsoid_union(planner: PlannerLike, point: FloatArray) -> bool:
    return np.asarray(planner.containing(point)).size > 0


@dataclass
class Route:
    """One target's current plan: waypoints (intersection points, then the destination)."""

    destination: FloatArray
    waypoints: FloatArray  # (k, 2), last row = destination
    index: int  # the waypoint being steered to
    segment_start: FloatArray  # previous waypoint (or the position when planned)

    @property
    def current(self) -> FloatArray:
        return self.waypoints[self.index]

    @property
    def at_last(self) -> bool:
        return self.index == self.waypoints.shape[0] - 1


def bounds_clearance(obstacle_map: ObstacleMap, point: FloatArray) -> float:
    """Distance from a point to the map's bounding box walls (negative outside)."""
    return float(np.min(np.r_[point - obstacle_map.bounds[:, 0], obstacle_map.bounds[:, 1] - point]))


def draw_destination(
    obstacle_map: ObstacleMap,
    planner: PlannerLike,
    rng: np.random.Generator,
    start: FloatArray,
    cfg: TargetMotionConfig,
) -> FloatArray:
    """A random free destination with clearance (from obstacles and the bounds), in the ellipsoid
    union, reachable from ``start``."""
    for _ in range(cfg.max_destination_draws):
        try:
            cand = obstacle_map.sample_free(rng, 1, margin=cfg.destination_margin_m)[0]
        except DecompositionError:
            break  # no free point with that clearance at all
        if bounds_clearance(obstacle_map, cand) <= cfg.destination_margin_m:
            continue
        if np.linalg.norm(cand - start) <= cfg.waypoint_tolerance_m:
            continue  # would count as arrived immediately
        if not in_ellipsoid_union(planner, cand):
            continue
        if not math.isfinite(planner.distance(start, cand)):
            continue  # another graph component
        return cand
    raise PlanningError(
        f"map '{obstacle_map.name}': no reachable destination with clearance "
        f"{cfg.destination_margin_m} m from {np.round(start, 3).tolist()} "
        f"in {cfg.max_destination_draws} draws"
    )


def plan_route(planner: PlannerLike, start: FloatArray, destination: FloatArray) -> Route:
    """Route along `Planner.plan` (its waypoints end with the goal)."""
    waypoints = np.asarray(planner.plan(start, destination).waypoints, dtype=np.float64).reshape(-1, 2)
    return Route(destination.copy(), waypoints, 0, start.copy())


def reached(route: Route, position: FloatArray, tolerance_m: float) -> bool:
    """Within tolerance of the current waypoint, or past the line through it normal to the segment."""
    wp = route.current
    if np.linalg.norm(position - wp) <= tolerance_m:
        return True
    along = wp - route.segment_start
    return bool(np.dot(along, along) > 0 and np.dot(position - wp, along) > 0)


def unicycle_step(
    positions: FloatArray, headings: FloatArray, speed: float, turn_rates: FloatArray, dt_s: float
) -> tuple[FloatArray, FloatArray]:
    """Exact integration of x' = v cos th, y' = v sin th, th' = omega with v, omega constant over dt."""
    dth = turn_rates * dt_s
    small = np.abs(dth) < 1e-9
    # Arc length factor sin(dth/2)/(dth/2) along the mean heading (exact for a circular arc).
    half = 0.5 * dth
    safe_half = np.where(small, 1.0, half)
    chord = np.where(small, 1.0 - half * half / 6.0, np.sin(half) / safe_half) * speed * dt_s
    mid = headings + half
    new_pos = positions + np.column_stack([chord * np.cos(mid), chord * np.sin(mid)])
    return new_pos, wrap_angle(headings + dth)


class TargetFleet:
    """The M targets: state arrays (replaced, never mutated, on each step) and their routes."""

    def __init__(
        self,
        cfg: TargetMotionConfig,
        obstacle_map: ObstacleMap,
        planner: PlannerLike,
        rng: np.random.Generator,
        positions: FloatArray,
        headings: FloatArray,
        dt_s: float,
    ) -> None:
        self._cfg = cfg
        self._map = obstacle_map
        self._planner = planner
        self._rng = rng
        self._dt = float(dt_s)
        self.positions = np.array(positions, dtype=np.float64).reshape(-1, 2)
        self.headings = wrap_angle(np.array(headings, dtype=np.float64).reshape(-1))
        self.turn_rates = np.zeros(self.positions.shape[0])
        self._prev_error = np.full(self.positions.shape[0], np.nan)  # nan: no derivative yet
        self.routes: list[Route] = [self._new_route(p) for p in self.positions]
        self.destinations_drawn = len(self.routes)

    def _new_route(self, start: FloatArray) -> Route:
        dest = draw_destination(self._map, self._planner, self._rng, start, self._cfg)
        return plan_route(self._planner, start, dest)

    def _advance_route(self, m: int, position: FloatArray) -> bool:
        """Advance target m past reached waypoints (new destination on arrival); True if it switched."""
        switched = False
        route = self.routes[m]
        for _ in range(route.waypoints.shape[0] + 2):
            if not reached(route, position, self._cfg.waypoint_tolerance_m):
                break
            switched = True
            if route.at_last:
                route = self._new_route(position)
                self.destinations_drawn += 1
            else:
                route.segment_start = route.current
                route.index += 1
        self.routes[m] = route
        return switched

    def step(self) -> None:
        cfg = self._cfg
        count = self.positions.shape[0]
        errors = np.zeros(count)
        d_errors = np.zeros(count)
        for m in range(count):
            switched = self._advance_route(m, self.positions[m])
            to_wp = self.routes[m].current - self.positions[m]
            error = wrap_angle(math.atan2(to_wp[1], to_wp[0]) - float(self.headings[m]))
            errors[m] = error
            prev = float(self._prev_error[m])
            if not switched and not math.isnan(prev):
                # Derivative of the heading error; reset on a waypoint switch (the set point jumps).
                d_errors[m] = wrap_angle(error - prev) / self._dt
        self._prev_error = errors
        self.turn_rates = np.clip(
            cfg.heading_kp * errors + cfg.heading_kd * d_errors, -cfg.max_turn_rate_rps, cfg.max_turn_rate_rps
        )
        self.positions, self.headings = unicycle_step(
            self.positions, self.headings, cfg.speed_mps, self.turn_rates, self._dt
        )
