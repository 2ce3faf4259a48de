"""Polygon map files (YAML/JSON, 2D polygons or 3D convex polyhedra) -> `ObstacleMap` (docs/map_formats.md)."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from ..errors import MapFileError
from ..obstacle_map import FloatArray, ObstacleMap
from .convex import MIN_PIECE_AREA, SLIVER_WIDTH_M, _ccw_without_collinear, _polygon_parts, convex_pieces
from .files import _Fields

log = logging.getLogger(__package__)

BOUNDS_TOL = 1e-9  # an obstacle vertex further than this outside the bounds is an error
INFLATION_QUAD_SEGS = 4  # arc segments per quarter circle when inflating 2D obstacles
_POLYGON_KEYS = {"name", "bounds", "robot_radius", "obstacles", "description"}


def _load_polygon_map(path: Path, doc: dict, strict: bool) -> ObstacleMap:
    fields = _Fields(path, doc)
    fields.reject_unknown(_POLYGON_KEYS)
    name = fields.string("name", doc["name"]) if "name" in doc else path.stem
    bounds = _parse_bounds(fields, fields.require("bounds"))
    radius = fields.number("robot_radius", doc.get("robot_radius", 0.0))
    if radius < 0:
        raise fields.error("robot_radius", f"must be >= 0, got {radius:g}")
    raw_obstacles = fields.sequence("obstacles", fields.require("obstacles"))
    dim = bounds.shape[0]
    if dim == 2:
        polygons, warnings = [], []
        for k, raw in enumerate(raw_obstacles):
            polygon, note = _parse_polygon(fields, f"obstacles[{k}]", raw, bounds, strict)
            polygons.append(polygon)
            if note:
                warnings.append(f"{path}: obstacles[{k}]: {note}")
                log.warning(warnings[-1])
        return _polygon_map_2d(path, name, bounds, radius, polygons, tuple(warnings))
    hulls = [_parse_polyhedron(fields, f"obstacles[{k}]", o, bounds) for k, o in enumerate(raw_obstacles)]
    return _polyhedron_map_3d(path, name, bounds, radius, hulls)


def _parse_bounds(fields: _Fields, value: Any) -> FloatArray:
    rows = fields.sequence("bounds", value)
    if len(rows) not in (2, 3):
        raise fields.error("bounds", f"expected 2 rows (2D) or 3 rows (3D) of [min, max], got {len(rows)}")
    bounds = np.stack([fields.vector(f"bounds[{k}]", r, 2) for k, r in enumerate(rows)])
    for k, (lo, hi) in enumerate(bounds):
        if not lo < hi:
            raise fields.error(f"bounds[{k}]", f"min {lo:g} must be less than max {hi:g}")
    return bounds


def _parse_vertices(fields: _Fields, field: str, value: Any, bounds: FloatArray) -> FloatArray:
    """An obstacle as its vertices: a vertex list or ``{box: {min, max}}``; checked against the bounds."""
    dim = bounds.shape[0]
    if isinstance(value, dict):
        if set(value) != {"box"}:
            expected = "expected a vertex list or {box: {min, max}}"
            raise fields.error(field, f"{expected}, got keys {sorted(value)}")
        box = value["box"]
        if not isinstance(box, dict) or set(box) != {"min", "max"}:
            raise fields.error(f"{field}.box", f"expected a mapping with keys min and max, got {box!r}")
        lo = fields.vector(f"{field}.box.min", box["min"], dim)
        hi = fields.vector(f"{field}.box.max", box["max"], dim)
        if not np.all(lo < hi):
            problem = f"min {lo.tolist()} must be less than max {hi.tolist()} on every axis"
            raise fields.error(f"{field}.box", problem)
        corners = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(dim, -1).T
        rectangle = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
        vertices = corners if dim == 3 else rectangle
    else:
        items = fields.sequence(field, value)
        rows = [fields.vector(f"{field}[{k}]", v, dim) for k, v in enumerate(items)]
        vertices = np.array(rows).reshape(-1, dim)
    outside = np.any((vertices < bounds[:, 0] - BOUNDS_TOL) | (vertices > bounds[:, 1] + BOUNDS_TOL), axis=1)
    if outside.any():
        k = int(np.argmax(outside))
        problem = f"vertex {k} {vertices[k].tolist()} lies outside the bounds {bounds.tolist()}"
        raise fields.error(field, f"{problem} (obstacle outside bounds)")
    return vertices


def _parse_polygon(fields: _Fields, field: str, value: Any, bounds: FloatArray, strict: bool) -> tuple[Any, str]:
    """(the obstacle as a valid shapely geometry, a repair note or "").

    strict: every defect is an error (today's rule).  Otherwise repeated
    vertices are dropped, a self-intersecting ring is repaired by the even-odd
    rule (``make_valid``, linework), spikes and zero-width slivers go, and a
    polygon with no area left (a segment or a point) becomes a wall of width
    ``2 * SLIVER_WIDTH_M`` (the map still blocks it).
    """
    vertices = _parse_vertices(fields, field, value, bounds)
    if len(vertices) > 1 and np.array_equal(vertices[0], vertices[-1]):
        vertices = vertices[:-1]  # an explicitly closed ring
    distinct = len(np.unique(vertices, axis=0))
    flat = distinct < 3 or np.linalg.matrix_rank(vertices - vertices[0], tol=1e-12) < 2
    if strict:
        if distinct < 3:
            raise fields.error(field, f"a polygon needs at least 3 distinct vertices, got {distinct}")
        if flat:
            raise fields.error(field, "polygon has zero area (collinear vertices)")
    if flat:
        thin = shapely.LineString(vertices) if distinct > 1 else shapely.Point(vertices[0])
        return thin.buffer(SLIVER_WIDTH_M, quad_segs=1), "degenerate (no area): kept as a thin wall"
    polygon = shapely.Polygon(vertices)
    if polygon.is_valid:
        return polygon, ""
    reason = shapely.is_valid_reason(polygon)
    if strict:
        if "Self-intersection" in reason:
            raise fields.error(field, f"polygon is self-intersecting ({reason})")
        raise fields.error(field, f"invalid polygon ({reason})")
    repaired = shapely.union_all(_polygon_parts(shapely.make_valid(polygon, method="linework")))
    if repaired.is_empty or repaired.area <= MIN_PIECE_AREA:
        return polygon.exterior.buffer(SLIVER_WIDTH_M, quad_segs=1), f"{reason}: no area left, kept as a thin wall"
    return repaired, f"{reason}: repaired by the even-odd rule"


def _polygon_map_2d(
    path: Path, name: str, bounds: FloatArray, radius: float, polygons: list, warnings: tuple[str, ...] = ()
) -> ObstacleMap:
    box = shapely.box(bounds[0, 0], bounds[1, 0], bounds[0, 1], bounds[1, 1])
    union = shapely.union_all(polygons) if polygons else shapely.Polygon()
    if radius > 0 and not union.is_empty:
        offset = inflation_offset(radius)
        union = union.buffer(offset, quad_segs=INFLATION_QUAD_SEGS, join_style="round")
    union = shapely.intersection(union, box)
    parts = _polygon_parts(union)
    if box.area - sum(p.area for p in parts) <= 1e-12 * box.area:
        raise MapFileError(f"{path}: no free space: the obstacles cover the whole bounds")
    solid = (_solid_piece(piece) for part in parts for piece in convex_pieces(part))
    pieces = [p for p in solid if p is not None]
    return ObstacleMap(name, bounds, tuple(pieces), radius, tuple(parts), str(path), warnings)


def _solid_piece(vertices: FloatArray) -> FloatArray | None:
    """A convex piece with >= 3 distinct vertices and area > MIN_PIECE_AREA: slivers are fattened by
    SLIVER_WIDTH_M (a superset, so no obstacle area is lost) instead of reaching IRIS degenerate;
    None for a piece with no vertices left (collinear: no area to keep)."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 2)
    if len(v) == 0:
        return None
    if len(np.unique(v, axis=0)) >= 3 and shapely.Polygon(v).area > MIN_PIECE_AREA:
        return v
    geom = shapely.MultiPoint(v).buffer(SLIVER_WIDTH_M, quad_segs=1).convex_hull
    return _ccw_without_collinear(np.asarray(geom.exterior.coords)[:-1])


def inflation_offset(radius: float) -> float:
    """Buffer distance whose polygonal round offset contains the exact offset by ``radius``.

    See docs/map_formats.md for the bound.
    """
    return radius / math.cos(3.0 * math.pi / (8 * INFLATION_QUAD_SEGS))


# --------------------------------------------------------------------------- 3D polyhedra


def _parse_polyhedron(fields: _Fields, field: str, value: Any, bounds: FloatArray) -> FloatArray:
    from scipy.spatial import ConvexHull, QhullError

    vertices = _parse_vertices(fields, field, value, bounds)
    if len(vertices) < 4:
        raise fields.error(field, f"a polyhedron needs at least 4 vertices, got {len(vertices)}")
    try:
        volume = ConvexHull(vertices).volume
    except QhullError:
        raise fields.error(field, "polyhedron is flat (its vertices span no volume)") from None
    if volume <= MIN_PIECE_AREA:
        raise fields.error(field, f"polyhedron is flat (volume {volume:.3g} m^3 <= {MIN_PIECE_AREA:g})")
    return vertices


def _polyhedron_map_3d(path: Path, name: str, bounds: FloatArray, radius: float, hulls: list) -> ObstacleMap:
    from scipy.spatial import HalfspaceIntersection

    from ..obstacle_map import convex_hull_halfspaces

    dim = bounds.shape[0]
    box_a = np.vstack([np.eye(dim), -np.eye(dim)])
    box_b = np.concatenate([bounds[:, 1], -bounds[:, 0]])
    pieces = []
    for vertices in hulls:
        a, b = convex_hull_halfspaces(vertices)
        all_a = np.vstack([a, box_a])
        all_b = np.concatenate([b + radius, box_b])  # unit normals: shifting b by r moves each face out by r
        interior = vertices.mean(axis=0)
        hs = HalfspaceIntersection(np.hstack([all_a, -all_b[:, None]]), interior)
        pieces.append(np.unique(np.round(hs.intersections, 12), axis=0))
    obstacle_map = ObstacleMap(name, bounds, tuple(pieces), radius, (), str(path))
    if not _has_free_point(obstacle_map):
        raise MapFileError(f"{path}: no free space: the obstacles cover the whole bounds")
    return obstacle_map


def _has_free_point(obstacle_map: ObstacleMap, per_axis: int = 24) -> bool:
    """Whether some cell centre of a per_axis^dim grid over the bounds is outside every piece."""
    lo, hi = obstacle_map.bounds[:, 0], obstacle_map.bounds[:, 1]
    axes = [lo[k] + (np.arange(per_axis) + 0.5) * (hi[k] - lo[k]) / per_axis for k in range(obstacle_map.dim)]
    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(obstacle_map.dim, -1).T
    return bool((~obstacle_map.in_obstacle(grid)).any())
