"""The coordinator's per-tick view of a Planner: anchor costs cached per tick and computed fast.

`AnchoredPlanner(planner)` answers `distance_matrix`, `containing` and `containing_mask` with exactly
the values of `ellipsoid_map.planning.Planner` (D-hat itself is `planning.dhat_from_anchor_costs`);
what it adds is the 2D quadratic form written out for the anchor costs, with the planner's own
levels near the containment threshold, and a cache so a tick's point sets are anchored once.
tests/test_coordinator_dhat.py checks equality with the planner on random instances; figures in
docs/coordinator.md, "Speed".
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ellipsoid_map.planning import INSIDE_LEVEL as _INSIDE
from ellipsoid_map.planning import Planner, dhat_from_anchor_costs

FloatArray = NDArray[np.float64]
# Rows whose level is this close to the containment threshold are re-evaluated one point at a
# time, exactly as Planner.containing does (a batched einsum may round differently in the last bit).
_LEVEL_GUARD = 1e-6
# A point outside every ellipsoid joins the one of least level: when the two least levels are
# closer than this (relative), the planner's own levels decide.
_ARGMIN_GUARD = 1e-9


class AnchoredPlanner:
    """The coordinator's view of a `Planner`: the same D-hat, computed over anchors only."""

    def __init__(self, planner: Planner) -> None:
        self.planner = planner
        self._dist = np.asarray(planner.graph.dist, dtype=np.float64)
        self._costs: dict[bytes, FloatArray] = {}  # anchor costs of the point sets of the current tick
        # 2D: centre coordinates and the quadratic form's coefficients (level = a dx^2 + b dx dy + c dy^2)
        self._quad: tuple[FloatArray, ...] | None = None
        if planner.graph.ellipsoids and np.asarray(planner.graph.ellipsoids[0].center).shape == (2,):
            centers = np.stack([np.asarray(e.center, dtype=np.float64) for e in planner.graph.ellipsoids])
            shapes = np.stack([np.asarray(e.shape, dtype=np.float64) for e in planner.graph.ellipsoids])
            self._quad = (centers[None, :, 0], centers[None, :, 1], shapes[None, :, 0, 0],
                          shapes[None, :, 0, 1] + shapes[None, :, 1, 0], shapes[None, :, 1, 1])

    def _anchor_costs(self, points: FloatArray) -> FloatArray:
        """Planner._anchor_costs, remembered for the last few point sets (a tick asks twice for its targets)."""
        key = points.tobytes() + bytes(str(points.shape), "ascii")
        costs = self._costs.get(key)
        if costs is None:
            if len(self._costs) >= 4:
                self._costs.clear()
            costs = self._fast_anchor_costs(points)
            if costs is None:
                costs = self.planner._anchor_costs(points)  # noqa: SLF001 - its anchors, its warning
            self._costs[key] = costs
        return costs

    def _quadratic(self, points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """dx, dy and the level of every 2D point in every ellipsoid (P, n), written out."""
        assert self._quad is not None
        cx, cy, a, b, c = self._quad
        dx = points[:, 0:1] - cx
        dy = points[:, 1:2] - cy
        return dx, dy, (a * dx) * dx + (b * dx) * dy + (c * dy) * dy

    def _levels(self, points: FloatArray) -> FloatArray:
        """Levels up to rounding: the planner's where the quadratic form is not written out (3D)."""
        if self._quad is None or points.shape[1] != 2:
            return self.planner.levels(points)
        return self._quadratic(points)[2]

    def _fast_anchor_costs(self, points: FloatArray) -> FloatArray | None:
        """Planner._anchor_costs for 2D points inside some ellipsoid each, or None (then ask the planner).

        The levels come from the quadratic form written out (a few array operations instead of the
        planner's einsum); they may differ from the planner's in the last bits, so any point with a
        level within _LEVEL_GUARD of the threshold goes the planner's way, and so do points inside
        no ellipsoid (joined to the one of least level) until the planner has logged its one
        warning about them, or when two levels nearly tie for the least.  The costs
        sqrt(dx^2 + dy^2) are computed as np.linalg.norm(..., axis=-1) computes them.
        """
        if self._quad is None or points.ndim != 2 or points.shape[1] != 2 or points.shape[0] == 0:
            return None
        dx, dy, levels = self._quadratic(points)
        if (np.abs(levels - _INSIDE) <= _LEVEL_GUARD).any():
            return None
        inside = levels <= _INSIDE
        orphans = np.flatnonzero(~inside.any(axis=1))
        if orphans.size:
            if not self.planner.snap_outside or not self.planner._warned:  # noqa: SLF001
                return None  # the planner raises, or logs its one warning
            two = np.partition(levels[orphans], 1, axis=1)[:, :2] if levels.shape[1] > 1 else None
            if two is not None and (two[:, 1] - two[:, 0] <= _ARGMIN_GUARD * np.abs(two[:, 1])).any():
                return None  # two ellipsoids nearly tie for the nearest: let the planner's levels decide
            inside[orphans, np.argmin(levels[orphans], axis=1)] = True
        return np.where(inside, np.sqrt(dx * dx + dy * dy), np.inf)

    def containing(self, x: ArrayLike) -> NDArray[np.int64]:
        return self.planner.containing(x)

    def containing_mask(self, points: ArrayLike) -> NDArray[np.bool_]:
        """(P, n) bool: row p = the ellipsoids `Planner.containing(points[p])` returns."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        levels = self._levels(p)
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
        return dhat_from_anchor_costs(self._dist, pa, pb, ca, cb)


def anchored(planner: Planner | AnchoredPlanner) -> AnchoredPlanner:
    """`planner` as an AnchoredPlanner (itself if it is one)."""
    return planner if isinstance(planner, AnchoredPlanner) else AnchoredPlanner(planner)
