"""D-hat for the coordinator's per-tick matrices, computed over each point's anchor ellipsoids only.

`AnchoredPlanner(planner)` answers `distance_matrix` and `containing` with exactly the values of
`ellipsoid_map.planning.Planner` (bit for bit: the same additions, minima taken over the same
finite terms), but `Planner.distance_matrix` forms (A, n, n) and (A, B, n) arrays over all n
ellipsoids, while a point is joined to only a few: here the work is (A, K, n) + (A, B, K) with K
the most anchors of any point.  At 100 trackers and 200 targets on the warehouse map that is the
difference between a 40 ms and a 2 ms coordinator tick (docs/coordinator.md, "Speed").
The dense formula in `ellipsoid_map.planning` stays the definition; tests/test_coordinator_dhat.py
checks equality on random instances.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ellipsoid_map.planning import Planner

FloatArray = NDArray[np.float64]
# Rows whose level is this close to the containment threshold are re-evaluated one point at a
# time, exactly as Planner.containing does (a batched einsum may round differently in the last bit).
_LEVEL_GUARD = 1e-6
_INSIDE = 1.0 + 1e-9  # Planner's containment threshold (levels <= 1 + 1e-9)


def _padded_anchors(costs: FloatArray) -> tuple[NDArray[np.int64], FloatArray]:
    """Per row, the columns of the finite entries (padded with column 0 at cost inf) and their costs."""
    finite = np.isfinite(costs)
    k = max(int(finite.sum(axis=1).max(initial=0)), 1)
    # Stable sort of "not finite" puts each row's anchors first, in column order.
    order = np.argsort(~finite, axis=1, kind="stable")[:, :k]
    picked = np.take_along_axis(costs, order, axis=1)
    keep = np.take_along_axis(finite, order, axis=1)
    return np.where(keep, order, 0), np.where(keep, picked, np.inf)


class AnchoredPlanner:
    """The coordinator's view of a `Planner`: the same D-hat, computed over anchors only."""

    def __init__(self, planner: Planner) -> None:
        self.planner = planner
        self._dist = np.asarray(planner.graph.dist, dtype=np.float64)
        self._costs: dict[bytes, FloatArray] = {}  # anchor costs of the point sets of the current tick

    def _anchor_costs(self, points: FloatArray) -> FloatArray:
        """Planner._anchor_costs, remembered for the last few point sets (a tick asks twice for its targets)."""
        key = points.tobytes() + bytes(str(points.shape), "ascii")
        costs = self._costs.get(key)
        if costs is None:
            if len(self._costs) >= 4:
                self._costs.clear()
            costs = self._costs[key] = self.planner._anchor_costs(points)  # noqa: SLF001 - its anchors, its warning
        return costs

    def containing(self, x: ArrayLike) -> NDArray[np.int64]:
        return self.planner.containing(x)

    def containing_mask(self, points: ArrayLike) -> NDArray[np.bool_]:
        """(P, n) bool: row p = the ellipsoids `Planner.containing(points[p])` returns."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        levels = self.planner.levels(p)
        inside = levels <= _INSIDE
        close = np.flatnonzero((np.abs(levels - _INSIDE) <= _LEVEL_GUARD).any(axis=1))
        for row in close:
            inside[row] = False
            inside[row, self.planner.containing(p[row])] = True
        return inside

    def distance_matrix(self, points_a: ArrayLike, points_b: ArrayLike) -> FloatArray:
        """`Planner.distance_matrix(points_a, points_b)`, the same values."""
        pa = np.atleast_2d(np.asarray(points_a, dtype=np.float64))
        pb = np.atleast_2d(np.asarray(points_b, dtype=np.float64))
        ca = self._anchor_costs(pa)
        cb = self._anchor_costs(pb)
        ia, wa = _padded_anchors(ca)  # (A, Ka)
        ib, wb = _padded_anchors(cb)  # (B, Kb)
        via_a = np.min(wa[:, :, None] + self._dist[ia], axis=1)  # (A, n): a -> each ellipsoid j
        out = np.min(via_a[:, ib] + wb[None, :, :], axis=2)  # (A, B)
        # a and b share an ellipsoid (Planner: a 0/1 matrix product > 0; here without BLAS threads)
        shared = (np.isfinite(ca)[:, ib] & np.isfinite(wb)[None, :, :]).any(axis=2)
        straight = np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)
        return np.where(shared, straight, out)


def anchored(planner: Planner | AnchoredPlanner) -> AnchoredPlanner:
    """`planner` as an AnchoredPlanner (itself if it is one)."""
    return planner if isinstance(planner, AnchoredPlanner) else AnchoredPlanner(planner)
