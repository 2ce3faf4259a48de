"""Path planning on the augmented ellipsoid graph (paper Sec. III-C) and the distance D-hat.

Start and goal join the ellipsoids that contain them with edge weight
||x - e_j||; the shortest path through the graph's all-pairs distances gives
the ellipsoid sequence, and the waypoints are the edge (intersection) points
of successive ellipsoids followed by the goal.  If start and goal share an
ellipsoid the path is that ellipsoid alone (the paper's explicit check).

Points outside every ellipsoid: with ``snap_outside=True`` (default) the
point is joined to the ellipsoid with the smallest level value (the nearest
in its own metric) and a warning is logged once per planner; with False a
PlanningError is raised.  An unreachable goal raises PlanningError in
`plan`, and `distance` returns inf.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .ellipsoid import stack_levels
from .errors import PlanningError
from .graph import EllipsoidGraph

FloatArray = NDArray[np.float64]
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Plan:
    """ellipsoids: the sequence E* (indices); waypoints: (k, d) intersection points of
    successive ellipsoids then the goal (start excluded); length: D-hat of the plan."""

    ellipsoids: list[int]
    waypoints: FloatArray
    length: float


class Planner:
    def __init__(self, graph: EllipsoidGraph, snap_outside: bool = True) -> None:
        self.graph = graph
        self.snap_outside = snap_outside
        self._centers = np.stack([e.center for e in graph.ellipsoids])
        self._warned = False

    # ------------------------------------------------------------------ queries
    def containing(self, x: ArrayLike) -> NDArray[np.int64]:
        """Indices of the ellipsoids that contain x (possibly empty)."""
        levels = stack_levels(self.graph.ellipsoids, np.asarray(x, dtype=np.float64)[None])[:, 0]
        return np.flatnonzero(levels <= 1.0 + 1e-9)

    def nearest_ellipsoid(self, x: ArrayLike) -> int:
        levels = stack_levels(self.graph.ellipsoids, np.asarray(x, dtype=np.float64)[None])[:, 0]
        return int(np.argmin(levels))

    def _anchors(self, x: FloatArray) -> tuple[NDArray[np.int64], FloatArray]:
        """Ellipsoids x attaches to and the augmented edge weights ||x - e_j||."""
        inside = self.containing(x)
        if inside.size == 0:
            if not self.snap_outside:
                raise PlanningError(f"point {np.round(x, 3).tolist()} lies outside every free-space ellipsoid")
            inside = np.array([self.nearest_ellipsoid(x)])
            if not self._warned:
                log.warning(
                    "point %s lies outside every ellipsoid; joined to the nearest (%d)",
                    np.round(x, 3).tolist(),
                    int(inside[0]),
                )
                self._warned = True
        return inside, np.linalg.norm(self._centers[inside] - x, axis=1)

    def distance(self, x1: ArrayLike, x2: ArrayLike) -> float:
        """D-hat(x1, x2): length of the augmented-graph shortest path (inf if unreachable)."""
        return float(self.distance_matrix(np.atleast_2d(x1), np.atleast_2d(x2))[0, 0])

    def distance_matrix(self, points_a: ArrayLike, points_b: ArrayLike) -> FloatArray:
        """D-hat between every point of A and every point of B: array (len(A), len(B))."""
        pa = np.atleast_2d(np.asarray(points_a, dtype=np.float64))
        pb = np.atleast_2d(np.asarray(points_b, dtype=np.float64))
        anchors_a = [self._anchors(p) for p in pa]
        anchors_b = [self._anchors(p) for p in pb]
        out = np.empty((pa.shape[0], pb.shape[0]))
        dist = self.graph.dist
        for r, (ia, wa) in enumerate(anchors_a):
            for c, (ib, wb) in enumerate(anchors_b):
                if np.intersect1d(ia, ib).size:
                    out[r, c] = float(np.linalg.norm(pa[r] - pb[c]))
                else:
                    out[r, c] = float(np.min(wa[:, None] + dist[np.ix_(ia, ib)] + wb[None, :]))
        return out

    def plan(self, start: ArrayLike, goal: ArrayLike) -> Plan:
        s = np.asarray(start, dtype=np.float64)
        g = np.asarray(goal, dtype=np.float64)
        ia, wa = self._anchors(s)
        ib, wb = self._anchors(g)
        shared = np.intersect1d(ia, ib)
        if shared.size:
            return Plan([int(shared[0])], g[None].copy(), float(np.linalg.norm(g - s)))
        total = wa[:, None] + self.graph.dist[np.ix_(ia, ib)] + wb[None, :]
        r, c = np.unravel_index(int(np.argmin(total)), total.shape)
        if not np.isfinite(total[r, c]):
            raise PlanningError(
                f"goal {np.round(g, 3).tolist()} is unreachable from {np.round(s, 3).tolist()} "
                "(different free-space components)"
            )
        seq = self.graph.path(int(ia[r]), int(ib[c]))
        points = [self.graph.edge_point(u, v) for u, v in zip(seq[:-1], seq[1:])]
        waypoints = np.vstack(points + [g]) if points else g[None].copy()
        return Plan(seq, waypoints, float(total[r, c]))
