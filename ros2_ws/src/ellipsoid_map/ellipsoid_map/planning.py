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

from .errors import PlanningError
from .graph import EllipsoidGraph
from .memo import Memo

FloatArray = NDArray[np.float64]
INSIDE_LEVEL = 1.0 + 1e-9  # a point is in an ellipsoid when its level is at most this
RECENT_POINTS = 32  # Planner.point_levels remembers at most this many points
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
        self._shapes = np.stack([e.shape for e in graph.ellipsoids])
        self._warned = False
        self._recent: Memo[FloatArray] = Memo(RECENT_POINTS)  # point_levels of the last few points

    @property
    def centers(self) -> FloatArray:
        """(n, d) the ellipsoids' centres, stacked (read, do not change)."""
        return self._centers

    # ------------------------------------------------------------------ queries
    def levels(self, points: ArrayLike) -> FloatArray:
        """(x - e_j)^T E_j (x - e_j) of every point in every ellipsoid: (n_points, n_ellipsoids)."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        diff = p[:, None, :] - self._centers[None, :, :]
        return np.einsum("pei,eij,pej->pe", diff, self._shapes, diff)

    def point_levels(self, x: ArrayLike) -> FloatArray:
        """levels(x)[0], the same values, remembered (read-only) for the last few points: a tracker's tick
        asks for its position and its goals several times."""
        p = np.asarray(x, dtype=np.float64)
        return self._recent.get(p.tobytes(), lambda: self.levels(p)[0])

    def containing(self, x: ArrayLike) -> NDArray[np.int64]:
        """Indices of the ellipsoids that contain x (possibly empty)."""
        return np.flatnonzero(self.point_levels(x) <= INSIDE_LEVEL)

    def nearest_ellipsoid(self, x: ArrayLike) -> int:
        return int(np.argmin(self.point_levels(x)))

    def _anchor_costs(self, points: FloatArray) -> FloatArray:
        """Augmented edge weights ||x - e_j|| from each point to the ellipsoids it joins (inf elsewhere).

        A point inside no ellipsoid joins the nearest one (smallest level) or,
        without ``snap_outside``, raises PlanningError.
        """
        levels = self.levels(points)
        inside = levels <= INSIDE_LEVEL
        orphans = np.flatnonzero(~inside.any(axis=1))
        if orphans.size:
            x = points[orphans[0]]
            if not self.snap_outside:
                raise PlanningError(f"point {np.round(x, 3).tolist()} lies outside every free-space ellipsoid")
            nearest = np.argmin(levels[orphans], axis=1)
            inside[orphans, nearest] = True
            if not self._warned:
                log.warning(
                    "point %s lies outside every ellipsoid; joined to the nearest (%d)",
                    np.round(x, 3).tolist(),
                    int(nearest[0]),
                )
                self._warned = True
        dist = np.linalg.norm(points[:, None, :] - self._centers[None, :, :], axis=2)
        return np.where(inside, dist, np.inf)

    def _anchors(self, x: FloatArray) -> tuple[NDArray[np.int64], FloatArray]:
        """Ellipsoids the point x attaches to and the augmented edge weights ||x - e_j||: `_anchor_costs`
        of one point, its finite entries (the same values, computed for the anchors only)."""
        levels = self.point_levels(x)
        idx = np.flatnonzero(levels <= INSIDE_LEVEL)
        if not idx.size:
            if not self.snap_outside:
                raise PlanningError(f"point {np.round(x, 3).tolist()} lies outside every free-space ellipsoid")
            idx = np.array([np.argmin(levels)])
            if not self._warned:
                log.warning("point %s lies outside every ellipsoid; joined to the nearest (%d)",
                            np.round(x, 3).tolist(), int(idx[0]))
                self._warned = True
        return idx, np.linalg.norm(x - self._centers[idx], axis=1)

    def distance(self, x1: ArrayLike, x2: ArrayLike) -> float:
        """D-hat(x1, x2): length of the augmented-graph shortest path (inf if unreachable); the value
        distance_matrix gives for the pair."""
        a = np.asarray(x1, dtype=np.float64).reshape(-1)
        b = np.asarray(x2, dtype=np.float64).reshape(-1)
        ia, wa = self._anchors(a)
        ib, wb = self._anchors(b)
        if _shares(ia, ib) is not None:
            return float(np.linalg.norm(a - b, axis=-1))  # as distance_matrix (no axis: a dot, other bits)
        return float(((wa[:, None] + self.graph.dist[ia][:, ib]) + wb[None, :]).min())

    def distance_matrix(self, points_a: ArrayLike, points_b: ArrayLike) -> FloatArray:
        """D-hat between every point of A and every point of B: array (len(A), len(B)).

        min over anchors i of a and j of b of ||a - e_i|| + dist[i, j] + ||b - e_j||,
        or ||a - b|| where a and b share an ellipsoid (the same-ellipsoid shortcut).
        """
        pa = np.atleast_2d(np.asarray(points_a, dtype=np.float64))
        pb = np.atleast_2d(np.asarray(points_b, dtype=np.float64))
        ca = self._anchor_costs(pa)
        cb = self._anchor_costs(pb)
        return dhat_from_anchor_costs(self.graph.dist, pa, pb, ca, cb)

    def plan(self, start: ArrayLike, goal: ArrayLike) -> Plan:
        s = np.asarray(start, dtype=np.float64)
        g = np.asarray(goal, dtype=np.float64)
        ia, wa = self._anchors(s)
        ib, wb = self._anchors(g)
        shared = _shares(ia, ib)
        if shared is not None:
            return Plan([shared], g[None].copy(), float(np.linalg.norm(g - s)))
        total = wa[:, None] + self.graph.dist[ia][:, ib] + wb[None, :]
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


def _shares(ia: NDArray[np.int64], ib: NDArray[np.int64]) -> int | None:
    """The smallest index in both ascending index arrays (np.intersect1d(ia, ib)[0]), None if none."""
    inb = set(ib.tolist())
    return next((i for i in ia.tolist() if i in inb), None)


def _padded_anchors(costs: FloatArray) -> tuple[NDArray[np.int64], FloatArray]:
    """Per row, the columns of the finite entries (padded with column 0 at cost inf) and their costs."""
    rows, cols = np.nonzero(np.isfinite(costs))  # row-major: each row's anchors in column order
    counts = np.bincount(rows, minlength=costs.shape[0])
    k = max(int(counts.max(initial=0)), 1)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    slot = np.arange(rows.size) - starts[rows]
    idx = np.zeros((costs.shape[0], k), dtype=np.int64)
    picked = np.full((costs.shape[0], k), np.inf)
    idx[rows, slot] = cols
    picked[rows, slot] = costs[rows, cols]
    return idx, picked


def dhat_from_anchor_costs(dist: FloatArray, pa: FloatArray, pb: FloatArray, ca: FloatArray,
                           cb: FloatArray) -> FloatArray:
    """D-hat (len(A), len(B)) from the graph's all-pairs distances and the points' anchor costs.

    min over anchors i of a and j of b of ca[a, i] + dist[i, j] + cb[b, j], or ||a - b|| where a and
    b share an ellipsoid.  A point joins only a few ellipsoids, so the minima run over anchor slots
    (work (A, K, n) + (A, B, K)), not over all n ellipsoids.
    """
    ia, wa = _padded_anchors(ca)
    ib, wb = _padded_anchors(cb)
    via_a = wa[:, 0:1] + dist[ia[:, 0]]  # (A, n): a -> each ellipsoid j
    for k in range(1, ia.shape[1]):
        np.minimum(via_a, wa[:, k:k + 1] + dist[ia[:, k]], out=via_a)
    out = via_a[:, ib[:, 0]] + wb[None, :, 0]  # (A, B)
    for k in range(1, ib.shape[1]):
        np.minimum(out, via_a[:, ib[:, k]] + wb[None, :, k], out=out)
    shared = (np.isfinite(ca)[:, ib] & np.isfinite(wb)[None, :, :]).any(axis=2)
    ai, bi = np.nonzero(shared)
    out[ai, bi] = np.linalg.norm(pa[ai] - pb[bi], axis=-1)
    return out
