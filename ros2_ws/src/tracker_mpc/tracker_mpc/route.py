"""The tracker's ellipsoid route to its target, with hysteresis on the first ellipsoid.

The paper replans every tick (Sec. III-C) and takes M_1 = E*[0], M_2 = E*[1].
Replanning from scratch lets the shortest path flip between near-equal routes
as the tracker moves; a flip can hand the MPC a first ellipsoid that the
tracker's momentum cannot stay in (a thin ellipsoid crossed at 3 m/s), and
the NLP turns infeasible.  So the previous pair is kept while the tracker is
still inside it, unless the fresh plan is shorter by more than a margin: the
route then starts at the previous M_2 once the tracker is well inside it (it
made progress), else at the previous M_1.  The route from a given first
ellipsoid follows the planner's rule with its start anchor fixed (the
ellipsoid_map Planner and graph do the search and give the edge points).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ellipsoid_map.planning import Planner

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Route:
    ellipsoids: list[int]  # E*: the first contains the tracker
    waypoints: FloatArray  # (k, 2): edge points of successive ellipsoids, then the goal
    length: float  # D-hat along the route


def fresh_route(planner: Planner, start: ArrayLike, goal: ArrayLike) -> Route:
    plan = planner.plan(start, goal)
    return Route(list(plan.ellipsoids), np.asarray(plan.waypoints, dtype=np.float64), float(plan.length))


def route_from(planner: Planner, start: ArrayLike, first: int, goal: ArrayLike) -> Route:
    """Shortest route to ``goal`` that starts in ellipsoid ``first`` (which should contain ``start``)."""
    s = np.asarray(start, dtype=np.float64)
    g = np.asarray(goal, dtype=np.float64)
    graph = planner.graph
    anchors = planner.containing(g)
    if anchors.size == 0:
        anchors = np.array([planner.nearest_ellipsoid(g)])
    if first in anchors:
        return Route([first], g[None].copy(), float(np.linalg.norm(g - s)))
    centers = planner.centers[anchors]
    head = float(np.linalg.norm(s - graph.ellipsoids[first].center))
    totals = head + graph.dist[first, anchors] + np.linalg.norm(centers - g, axis=1)
    best = int(np.argmin(totals))
    if not np.isfinite(totals[best]):
        return Route([first], g[None].copy(), float("inf"))
    seq = graph.path(first, int(anchors[best]))
    points = [graph.edge_point(u, v) for u, v in zip(seq[:-1], seq[1:])]
    return Route(seq, np.vstack(points + [g]), float(totals[best]))


def choose_route(
    planner: Planner,
    start: ArrayLike,
    goal: ArrayLike,
    previous_pair: tuple[int, int] | None,
    level_max: float,
    switch_margin_m: float,
) -> tuple[Route, Route | None]:
    """(route to use, the sticky alternative or None): see the module docstring."""
    s = np.asarray(start, dtype=np.float64)
    fresh = fresh_route(planner, s, goal)
    if previous_pair is None:
        return fresh, None
    ells = planner.graph.ellipsoids
    prev1, prev2 = previous_pair
    first: int | None = None
    level2 = ells[prev2].level(s)[0]
    if level2 <= level_max:
        first = prev2
    elif ells[prev1].level(s)[0] <= 1.0:
        first = prev1
    elif level2 <= 1.0:
        first = prev2
    if first is None or fresh.ellipsoids[0] == first:
        return fresh, None
    sticky = route_from(planner, s, first, goal)
    if fresh.length < sticky.length - switch_margin_m:
        return fresh, sticky
    return sticky, fresh
