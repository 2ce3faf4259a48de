"""Splitting 2D obstacles into few convex CCW pieces (Hertel-Mehlhorn on a constrained Delaunay
triangulation), and the size limits every piece leaving the loader satisfies."""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely

from ..obstacle_map import FloatArray

MIN_PIECE_AREA = 1e-6  # m^2 (3D: m^3): no convex piece leaves the loader with less (2D slivers are fattened)
SLIVER_WIDTH_M = 1e-3  # half-width given to degenerate obstacles and slivers (a conservative fattening)
_CONVEX_TOL = 1e-9  # cross products above -_CONVEX_TOL * |e1| |e2| count as convex turns


def _polygon_parts(geometry: Any) -> list:
    """The non-degenerate polygons of a shapely geometry, collinear vertices removed."""
    out = []
    for g in shapely.get_parts(geometry):
        if isinstance(g, shapely.MultiPolygon | shapely.GeometryCollection):
            out.extend(_polygon_parts(g))
        elif isinstance(g, shapely.Polygon) and g.area > MIN_PIECE_AREA:
            out.append(shapely.orient_polygons(g.simplify(0.0)))
    return out


def convex_pieces(polygon: Any) -> list[FloatArray]:
    """Split a shapely polygon (holes allowed) into few convex CCW pieces whose union is the polygon.

    Constrained Delaunay triangles, then Hertel-Mehlhorn: remove diagonals
    (longest first) while the two pieces they separate merge into a convex one.
    The result has at most four times the minimum number of convex pieces.
    """
    convex = abs(polygon.convex_hull.area - polygon.area) <= 1e-12 * max(polygon.area, 1.0)
    if not polygon.interiors and convex:
        return [_ccw_without_collinear(np.asarray(polygon.exterior.coords)[:-1])]
    index: dict[tuple[float, float], int] = {}
    coords: list[tuple[float, float]] = []
    cycles: dict[int, list[int]] = {}
    for t, tri in enumerate(shapely.get_parts(shapely.constrained_delaunay_triangles(polygon))):
        ring = [tuple(c) for c in np.asarray(tri.exterior.coords)[:3]]
        ids = []
        for c in ring:
            if c not in index:
                index[c] = len(coords)
                coords.append(c)
            ids.append(index[c])
        if _cross(*(np.asarray(coords[i]) for i in ids)) < 0:
            ids.reverse()
        cycles[t] = ids
    pts = np.asarray(coords)
    owner = {(c[k], c[(k + 1) % 3]): t for t, c in cycles.items() for k in range(3)}
    diagonals = sorted(
        ((a, b) for (a, b) in owner if a < b and (b, a) in owner),
        key=lambda e: -float(np.linalg.norm(pts[e[0]] - pts[e[1]])),
    )
    next_id = len(cycles)
    for a, b in diagonals:
        p, q = owner[(a, b)], owner[(b, a)]
        if p == q:
            continue
        merged = _merge_cycles(cycles[p], cycles[q], a, b, pts)
        if merged is None:
            continue
        del cycles[p], cycles[q]
        cycles[next_id] = merged
        for k in range(len(merged)):
            owner[(merged[k], merged[(k + 1) % len(merged)])] = next_id
        del owner[(a, b)], owner[(b, a)]
        next_id += 1
    return [_ccw_without_collinear(pts[c]) for c in cycles.values()]


def _merge_cycles(p: list[int], q: list[int], a: int, b: int, pts: FloatArray) -> list[int] | None:
    """Join CCW cycle p (holding edge a->b) and q (holding b->a) along that edge, if the result is convex."""
    i = p.index(b)
    p_rot = p[i:] + p[:i]  # b ... a
    j = q.index(a)
    q_rot = q[j:] + q[:j]  # a ... b
    merged = p_rot + q_rot[1:-1]
    n = len(merged)
    for v in (a, b):
        k = merged.index(v)
        if not _is_convex_turn(pts[merged[k - 1]], pts[v], pts[merged[(k + 1) % n]]):
            return None
    return merged


def _cross(a: FloatArray, b: FloatArray, c: FloatArray) -> float:
    """z of (b - a) x (c - b): > 0 for a left (counter-clockwise) turn at b."""
    return float((b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]))


def _is_convex_turn(a: FloatArray, b: FloatArray, c: FloatArray) -> bool:
    scale = float(np.linalg.norm(b - a) * np.linalg.norm(c - b))
    return _cross(a, b, c) >= -_CONVEX_TOL * scale


def _ccw_without_collinear(vertices: FloatArray) -> FloatArray:
    v = np.asarray(vertices, dtype=np.float64)
    if shapely.Polygon(v).exterior.is_ccw is False:
        v = v[::-1]
    keep = []
    n = len(v)
    for k in range(n):
        a, b, c = v[k - 1], v[k], v[(k + 1) % n]
        scale = float(np.linalg.norm(b - a) * np.linalg.norm(c - b))
        if abs(_cross(a, b, c)) > _CONVEX_TOL * scale:
            keep.append(k)
    return v[keep].copy()
