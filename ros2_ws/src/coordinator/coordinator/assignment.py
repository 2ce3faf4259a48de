"""Which tracker owns which target: the paper's four methods (Sec. V-B).

  dynamic-ellipsoid  each target to the live tracker nearest by D-hat (graph distance), every tick
  static-ellipsoid   greedy k-center partition of the ellipsoid graph; a tracker owns the targets in its region
  static-voronoi     the same centres; regions by straight-line distance to the centre ellipsoids' centres
  dynamic-voronoi    each target to the live tracker nearest in a straight line, every tick

Tracker i is given centre i (the order farthest-first chose them).
Static-ellipsoid region of a target: the owner of the ellipsoid containing it;
if it lies in ellipsoids of several regions, or in none, the region whose
centre (the centre point of its centre ellipsoid) is nearest by D-hat, among
those several (or among all).  Static methods with a region whose tracker is
not live: its targets go to the nearest live tracker by the method's own
distance from the tracker's current position (D-hat for static-ellipsoid,
straight line for static-voronoi).  Ties always go to the lowest tracker
index.  So every target has exactly one live owner whenever any tracker is
live, and owner -1 only when none is.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Protocol

import numpy as np

from ellipsoid_map.errors import ConfigError
from ellipsoid_map.planning import Planner

from .dhat import AnchoredPlanner, anchored
from .kcenter import greedy_k_center, nearest_center

NO_OWNER = -1


class Method(str, Enum):
    DYNAMIC_ELLIPSOID = "dynamic-ellipsoid"
    STATIC_ELLIPSOID = "static-ellipsoid"
    STATIC_VORONOI = "static-voronoi"
    DYNAMIC_VORONOI = "dynamic-voronoi"

    @property
    def is_static(self) -> bool:
        return self in (Method.STATIC_ELLIPSOID, Method.STATIC_VORONOI)

    @property
    def uses_graph(self) -> bool:
        return self in (Method.STATIC_ELLIPSOID, Method.DYNAMIC_ELLIPSOID)

    @classmethod
    def parse(cls, name: str) -> Method:
        try:
            return cls(name)
        except ValueError:
            names = ", ".join(m.value for m in cls)
            raise ConfigError(f"parameter method: {name!r} is not one of {names}") from None


# The method names as the parameters and the launcher's --method take them, in the experiments' order.
METHODS: tuple[str, ...] = tuple(m.value for m in (Method.DYNAMIC_ELLIPSOID, Method.STATIC_ELLIPSOID,
                                                   Method.DYNAMIC_VORONOI, Method.STATIC_VORONOI))


class GraphLike(Protocol):
    dist: np.ndarray
    ellipsoids: list  # of ellipsoid_map.ellipsoid.Ellipsoid (.center)


# The planner the coordinator uses: ellipsoid_map.planning.Planner, wrapped in dhat.AnchoredPlanner.
PlannerLike = Planner | AnchoredPlanner


@dataclass(frozen=True)
class StaticRegions:
    """k-center centres (tracker i <- centres[i]) and the owner tracker of every ellipsoid."""

    centers: np.ndarray  # (k,) ellipsoid indices
    center_points: np.ndarray  # (k, d) centre points of the centre ellipsoids
    owner_of_ellipsoid: np.ndarray  # (n,) tracker index


def main_component(graph: GraphLike) -> np.ndarray:
    """Ellipsoids of the largest connected component (ties: the one holding the lowest index)."""
    reachable = np.isfinite(np.asarray(graph.dist))
    best = np.zeros(0, dtype=np.int64)
    seen = np.zeros(reachable.shape[0], dtype=bool)
    for i in range(reachable.shape[0]):
        if not seen[i]:
            members = np.flatnonzero(reachable[i])
            seen[members] = True
            if members.size > best.size:
                best = members
    return best


def build_static_regions(graph: GraphLike, method: Method, num_trackers: int, seed: int) -> StaticRegions:
    """Centres from greedy k-center on graph.dist (first centre from the seed); owners by the method's distance.

    The centres are chosen in the largest connected component: a decomposition
    can leave a few tiny ellipsoids cut off, and farthest-first (for which an
    unreachable vertex is infinitely far) would spend a tracker on each.  On
    a connected graph this is plain Gonzalez.  Static-ellipsoid: an ellipsoid
    of another component (unreachable from every centre) is owned by the
    tracker whose centre point is nearest in a straight line.
    """
    main = main_component(graph)
    if num_trackers > main.size:
        raise ConfigError(
            f"parameter num_trackers: {num_trackers} exceeds the {main.size} ellipsoids of the largest "
            "connected free-space component"
        )
    dist = np.asarray(graph.dist)
    centers = main[greedy_k_center(dist[np.ix_(main, main)], num_trackers, np.random.default_rng(seed))]
    ellipsoid_centres = np.array([np.asarray(e.center, dtype=np.float64) for e in graph.ellipsoids])
    center_points = ellipsoid_centres[centers]
    straight = _nearest_row(_euclidean(center_points, ellipsoid_centres))
    if method is Method.STATIC_VORONOI:
        owners = straight
    else:
        by_graph = nearest_center(dist, centers)
        owners = np.where(np.isfinite(dist[centers].min(axis=0)), by_graph, straight)
    return StaticRegions(centers=centers, center_points=center_points, owner_of_ellipsoid=owners)


def partition_for_drawing(regions: StaticRegions | None, num_ellipsoids: int) -> np.ndarray:
    """Owner per ellipsoid for /coordinator/partition: -1 everywhere for dynamic methods."""
    if regions is None:
        return np.full(num_ellipsoids, NO_OWNER, dtype=np.int64)
    return regions.owner_of_ellipsoid.copy()


def _euclidean(points_a: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    a = np.asarray(points_a, dtype=np.float64)
    b = np.asarray(points_b, dtype=np.float64)
    return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)


def _nearest_row(cost: np.ndarray) -> np.ndarray:
    """Per column, the row of least cost (ties and all-inf: the lowest row)."""
    return np.argmin(cost, axis=0).astype(np.int64)


class Assigner:
    """Computes the owner of each target for one method; holds the static regions (if any)."""

    def __init__(self, method: Method, graph: GraphLike, planner: PlannerLike, num_trackers: int, seed: int):
        if num_trackers < 1:
            raise ConfigError(f"parameter num_trackers: {num_trackers} must be at least 1")
        self.method = method
        self.num_trackers = num_trackers
        self._graph = graph
        self._planner = anchored(planner)
        self.regions = build_static_regions(graph, method, num_trackers, seed) if method.is_static else None

    def method_distance(self, tracker_xy: np.ndarray, target_xy: np.ndarray, dhat: np.ndarray) -> np.ndarray:
        """(N, M) tracker-target distance of this method: D-hat (given) or straight line."""
        return dhat if self.method.uses_graph else _euclidean(tracker_xy, target_xy)

    def owners(
        self, tracker_xy: np.ndarray, live: np.ndarray, target_xy: np.ndarray, dhat: np.ndarray
    ) -> np.ndarray:
        """Owner tracker (M,) of every target, always a live one (or -1 when no tracker is live).

        tracker_xy (N, d) current positions (rows of non-live trackers are ignored);
        live (N,) bool; target_xy (M, d); dhat (N, M) D-hat tracker -> target (rows of
        non-live trackers are ignored, may be inf).
        """
        live = np.asarray(live, dtype=bool)
        target_xy = np.asarray(target_xy, dtype=np.float64)
        if target_xy.ndim != 2:  # (M,) of 1-D points; (0, d) stays as it is (reshape(0, -1) fails)
            target_xy = target_xy.reshape(len(target_xy), -1)
        m = target_xy.shape[0]
        if not live.any() or m == 0:
            return np.full(m, NO_OWNER, dtype=np.int64)
        live_ids = np.flatnonzero(live)
        cost = self.method_distance(tracker_xy, target_xy, dhat)
        nearest_live = live_ids[_nearest_row(np.asarray(cost)[live_ids])]
        if not self.method.is_static:
            return nearest_live
        region = self.target_regions(target_xy)
        return np.where(live[region], region, nearest_live).astype(np.int64)

    def target_regions(self, target_xy: np.ndarray) -> np.ndarray:
        """Static region (= tracker index) of each target, regardless of liveness."""
        assert self.regions is not None
        target_xy = np.asarray(target_xy, dtype=np.float64)
        if self.method is Method.STATIC_VORONOI:
            return _nearest_row(_euclidean(self.regions.center_points, target_xy))
        owner = self.regions.owner_of_ellipsoid
        k = self.num_trackers
        if target_xy.shape[0] == 0:
            return np.empty(0, dtype=np.int64)
        inside = self._planner.containing_mask(target_xy)  # (M, n): Planner.containing per target
        rows, cols = np.nonzero(inside)
        candidate = np.zeros((target_xy.shape[0], k), dtype=bool)  # (M, k): the regions holding target j
        candidate[rows, owner[cols]] = True
        count = candidate.sum(axis=1)
        regions = np.argmax(candidate, axis=1).astype(np.int64)  # the one region where count == 1
        ambiguous = np.flatnonzero(count != 1)
        if ambiguous.size:
            # Several regions, or none (then all): the one whose centre is nearest by D-hat, ties
            # and all-unreachable to the lowest candidate.
            to_centres = np.asarray(self._planner.distance_matrix(target_xy, self.regions.center_points))
            cand = candidate[ambiguous]
            cand[count[ambiguous] == 0] = True
            cost = np.where(cand, to_centres[ambiguous], np.inf)
            best = np.argmin(cost, axis=1)
            unreachable = ~np.isfinite(cost[np.arange(best.size), best])
            best[unreachable] = np.argmax(cand[unreachable], axis=1)
            regions[ambiguous] = best
        return regions

