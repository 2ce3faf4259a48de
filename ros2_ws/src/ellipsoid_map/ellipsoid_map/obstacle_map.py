"""The obstacle map model shared by every package (2D polygons or 3D polyhedra).

Loaders (`ellipsoid_map.map_loading`) build it from files; everything else
(decomposition, simulation, scoring) reads it.  No ROS imports.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ObstacleMap:
    """Bounds plus convex obstacle pieces (already inflated by ``robot_radius``).

    bounds: (dim, 2) array, row i = [min_i, max_i].
    convex_obstacles: each an (n_vertices, dim) array of the vertices of one
        convex piece (2D: counter-clockwise polygon; 3D: any vertex set, the
        piece is its convex hull).  Pieces may overlap.
    obstacle_polygons: 2D only, the original (inflated) obstacles as shapely
        geometries, for drawing and exact clearance; empty in 3D.
    warnings: what the loader repaired, one line each (also logged).
    """

    name: str
    bounds: FloatArray
    convex_obstacles: tuple[FloatArray, ...]
    robot_radius: float = 0.0
    obstacle_polygons: tuple = field(default=())
    source: str = ""
    warnings: tuple[str, ...] = ()  # one line per repair the loader made (repaired polygons, ...)

    def __post_init__(self) -> None:
        object.__setattr__(self, "bounds", np.asarray(self.bounds, dtype=np.float64).reshape(-1, 2))
        object.__setattr__(
            self, "convex_obstacles", tuple(np.asarray(o, dtype=np.float64) for o in self.convex_obstacles)
        )

    @property
    def dim(self) -> int:
        return int(self.bounds.shape[0])

    def in_bounds(self, points: ArrayLike) -> NDArray[np.bool_]:
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        return np.all((p >= self.bounds[:, 0]) & (p <= self.bounds[:, 1]), axis=1)

    def halfspaces(self) -> list[tuple[FloatArray, FloatArray]]:
        """Each convex piece as (A, b) with the piece = {x | A x <= b}."""
        return [convex_hull_halfspaces(o) for o in self.convex_obstacles]

    def in_obstacle(self, points: ArrayLike, tol: float = 0.0) -> NDArray[np.bool_]:
        """True where a point is inside an obstacle by more than ``tol`` (boundary counts as free).

        tol < 0 makes points within |tol| of an obstacle count as inside.  2D
        maps test against the union of the obstacle polygons, so the shared
        edges between convex pieces of one obstacle are not mistaken for free
        space; 3D maps test each convex piece's half-spaces.
        """
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if not self.convex_obstacles:
            return np.zeros(p.shape[0], dtype=bool)
        if self.dim == 2:
            import shapely

            union = self._union_2d()
            if tol >= 0.0:
                inside = shapely.contains_xy(union, p[:, 0], p[:, 1])
                if tol > 0.0 and inside.any():
                    pts = shapely.points(p[inside])
                    inside[inside] = shapely.distance(union.boundary, pts) > tol
                return inside
            return shapely.distance(union, shapely.points(p)) <= -tol
        inside = np.zeros(p.shape[0], dtype=bool)
        for a, b in self._cached_halfspaces():
            inside |= np.all(p @ a.T < b - tol, axis=1)
        return inside

    def _union_2d(self):
        union = self.__dict__.get("_union")
        if union is None:
            import shapely

            geoms = self.obstacle_polygons or tuple(shapely.Polygon(o) for o in self.convex_obstacles)
            union = shapely.union_all(list(geoms))
            shapely.prepare(union)
            object.__setattr__(self, "_union", union)
        return union

    def is_free(self, points: ArrayLike) -> NDArray[np.bool_]:
        return self.in_bounds(points) & ~self.in_obstacle(points)

    def clearance(self, points: ArrayLike) -> FloatArray:
        """Euclidean distance from each point to the nearest obstacle piece (0 inside one)."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if not self.convex_obstacles:
            return np.full(p.shape[0], np.inf)
        if self.dim == 2:
            import shapely

            return shapely.distance(self._union_2d(), shapely.points(p)).astype(np.float64)
        # 3D: the same exact closest-point query IRIS uses (Euclidean metric: C = I)
        from .iris import ObstacleSet, _closest_in_metric

        pieces = self.__dict__.get("_obstacle_set")
        if pieces is None:
            pieces = ObstacleSet.from_pieces(self.convex_obstacles)
            object.__setattr__(self, "_obstacle_set", pieces)
        eye = np.eye(self.dim)
        return np.array([float(_closest_in_metric(eye, x, pieces)[1].min()) for x in p])

    def sample_free(self, rng: np.random.Generator, count: int, margin: float = 0.0) -> FloatArray:
        """``count`` uniform random points in bounds with clearance > ``margin`` (rejection)."""
        out: list[FloatArray] = []
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        for _ in range(1000):
            cand = rng.uniform(lo, hi, size=(max(4 * count, 16), self.dim))
            ok = self.is_free(cand)
            if margin > 0 and ok.any():
                ok[ok] = self.clearance(cand[ok]) > margin
            out.extend(cand[ok])
            if len(out) >= count:
                return np.asarray(out[:count])
        from .errors import DecompositionError

        raise DecompositionError(f"map '{self.name}': could not sample {count} free points")

    def _cached_halfspaces(self) -> list[tuple[FloatArray, FloatArray]]:
        cache = self.__dict__.get("_hs")
        if cache is None:
            cache = self.halfspaces()
            object.__setattr__(self, "_hs", cache)
        return cache


def convex_hull_halfspaces(vertices: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(A, b) with unit-norm rows such that conv(vertices) = {x | A x <= b}."""
    from scipy.spatial import ConvexHull

    v = np.asarray(vertices, dtype=np.float64)
    hull = ConvexHull(v)
    eq = np.unique(np.round(hull.equations, 12), axis=0)
    a, b = eq[:, :-1], -eq[:, -1]
    n = np.linalg.norm(a, axis=1, keepdims=True)
    return a / n, b / n[:, 0]
