"""Map files -> `ObstacleMap`: polygon maps (YAML/JSON, 2D or 3D) and ROS map_server occupancy grids.

Formats (every problem raises `MapFileError` whose one-line message starts
with the file path and names the field and value):

Polygon map (``.yaml``/``.yml``/``.json`` without an ``image`` key)::

    name: jagged                 # optional, default: the file stem
    description: ...             # optional free text
    bounds: [[-15, 15], [-15, 15]]   # 2 rows (2D) or 3 rows (3D), each [min, max], min < max
    robot_radius: 0.0            # optional, >= 0: obstacles are inflated by it
    obstacles:
      - [[x, y], [x, y], ...]    # 2D: polygon vertices, may be non-convex (messy rings: see below)
      - {box: {min: [..], max: [..]}}   # 2D or 3D axis-aligned box
      - [[x, y, z], ...]         # 3D: a convex polyhedron as its vertex list (>= 4, not flat)

  Every obstacle vertex must lie within ``bounds`` (up to ``BOUNDS_TOL``);
  one that does not is an error.  2D obstacles may overlap: they are united,
  inflated, clipped to the bounds, then split into convex pieces (constrained
  Delaunay triangulation merged greedily, Hertel-Mehlhorn, so a convex obstacle
  stays one piece).  Inflation by r is a round offset by r / cos(3 pi / (8 q)),
  q = INFLATION_QUAD_SEGS: GEOS approximates each arc by chords spanning at
  most 1.5 quarter-circle quanta (pi / (2 q)), whose midpoints then lie at
  distance >= r, so the inflated obstacle contains every point within r of
  the original and over-inflates by at most 4.5 %.  3D pieces are
  kept as given (they may overlap); inflation shifts every face outwards by r
  (a superset of the exact Minkowski sum with the ball), then clips to bounds.

ROS map_server map (``.yaml`` with an ``image`` key, as nav2_map_server reads it)::

    image: depot.pgm        # relative to the YAML file; .pgm/.pnm (P2 or P5, comments, maxval <= 65535)
                            # or anything pillow opens (.png, ...)
    resolution: 0.05        # m per cell, > 0
    origin: [x, y, yaw]     # lower-left corner of the image; yaw must be 0
    occupied_thresh: 0.65   # 0 <= free_thresh < occupied_thresh <= 1
    free_thresh: 0.25
    negate: 0               # optional, default 0
    mode: trinary           # optional, default trinary; or scale, raw

  map_server's per-pixel rule: shade = value / maxval (colour: mean of the
  channels), occupancy p = shade if negate else 1 - shade.  trinary and
  scale: a cell is free iff p < free_thresh (scale: also fully opaque);
  every other cell (occupied, unknown, or scale's partial occupancy) is an
  obstacle.  raw: the cell value round(255 * shade) is an occupancy percentage;
  free iff value / 100 < free_thresh (values > 100 are unknown -> obstacle).
  Obstacle cells are coarsened to blocks of k x k cells, k = floor(GRID_BLOCK_M /
  resolution) (at least 1), counted from the image's top-left corner: a block
  is an obstacle if any of its cells is.  This only ever adds obstacle area
  (obstacles grow by less than one block) and absorbs speckle, which cuts the
  depot map from ~1300 pieces to ~170 (``grid_block_m=0`` keeps single cells).  The blocks are merged into
  axis-aligned rectangles (row runs, then equal runs of consecutive rows)
  clipped to the bounds; those are the convex pieces.  The bounds are the
  bounding box of the free cells plus ``crop_margin_m`` (default
  CROP_MARGIN_M; the window's top-left corner snapped to the block grid),
  clipped to the image: a SLAM map's unknown sea around the explored part is
  no longer part of the problem.  ``crop_margin_m=0`` keeps the whole image
  [ox, ox + width * resolution] x [oy, oy + height * resolution].

Messy 2D polygons (hand-drawn maps exported from other tools) are repaired,
one warning line each (logged and kept in ``ObstacleMap.warnings``):
repeated vertices are dropped, a self-intersecting ring (bow-tie,
figure-eight, spikes) becomes its even-odd interior (shapely ``make_valid``,
linework method), and a ring with no area (a segment or point) becomes a wall
SLIVER_WIDTH_M thick.  No convex piece leaves the loader with fewer than 3
distinct vertices or an area below MIN_PIECE_AREA (such slivers are fattened
by SLIVER_WIDTH_M, a superset).  ``strict=True`` rejects all of these instead
(one-line MapFileError), as the loader did before.

Shipped maps (`SHIPPED_MAPS`) load by name: ``load_map("jagged")``.
"""

from __future__ import annotations

import errno
import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from .errors import MapFileError
from .obstacle_map import FloatArray, ObstacleMap

log = logging.getLogger(__name__)

SHIPPED_MAPS: tuple[str, ...] = ("jagged", "spiral", "box3d", "depot")
MAPS_DIR = Path(__file__).resolve().parent / "maps"

BOUNDS_TOL = 1e-9  # an obstacle vertex further than this outside the bounds is an error
GRID_BLOCK_M = 0.2  # map_server obstacle cells are coarsened (conservatively) to blocks of about this size
INFLATION_QUAD_SEGS = 4  # arc segments per quarter circle when inflating 2D obstacles
MIN_PIECE_AREA = 1e-6  # m^2 (3D: m^3): no convex piece leaves the loader with less (2D slivers are fattened)
SLIVER_WIDTH_M = 1e-3  # half-width given to degenerate obstacles and slivers (a conservative fattening)
CROP_MARGIN_M = 1.0  # map_server maps: bounds = free cells' bounding box + this (0 = the whole image)
_CONVEX_TOL = 1e-9  # cross products above -_CONVEX_TOL * |e1| |e2| count as convex turns
_POLYGON_KEYS = {"name", "bounds", "robot_radius", "obstacles", "description"}
_GRID_KEYS = {"image", "resolution", "origin", "occupied_thresh", "free_thresh", "negate", "mode"}
_GRID_MODES = ("trinary", "scale", "raw")
_PNM_SUFFIXES = {".pgm", ".pnm"}


@dataclass(frozen=True)
class MapSummary:
    """Statistics of a loaded map (for reports and the draw command)."""

    name: str
    dim: int
    convex_pieces: int
    free_fraction: float  # free area (volume) / bounds area (volume); 3D: Monte Carlo estimate


def shipped_map_path(name: str) -> Path:
    """The file of a shipped map (``jagged``, ``spiral``, ``box3d``, ``depot``)."""
    if name not in SHIPPED_MAPS:
        raise MapFileError(f"{name}: no shipped map of that name (shipped: {', '.join(SHIPPED_MAPS)})")
    return MAPS_DIR / f"{name}.yaml"


def resolve_map_path(path_or_name: str | Path) -> Path:
    """A shipped map name -> its file; anything else is taken as a path."""
    text = str(path_or_name)
    if isinstance(path_or_name, str) and text in SHIPPED_MAPS and not Path(text).exists():
        return shipped_map_path(text)
    return Path(path_or_name)


def load_map(
    path_or_name: str | Path,
    *,
    grid_block_m: float = GRID_BLOCK_M,
    strict: bool = False,
    crop_margin_m: float = CROP_MARGIN_M,
) -> ObstacleMap:
    """Load a polygon map or a map_server map (by path, or by shipped name) as an `ObstacleMap`.

    ``strict``: reject messy polygons instead of repairing them (polygon maps).
    ``grid_block_m`` and ``crop_margin_m`` only affect map_server maps: see
    the module docstring (0 keeps single cells / the whole image).
    """
    if not str(path_or_name).strip():
        raise MapFileError(f"map name is empty (shipped maps: {', '.join(SHIPPED_MAPS)}, or a map file)")
    path = resolve_map_path(path_or_name)
    try:
        path.stat()
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise MapFileError(f"{path}: symlink loop") from None
    if not path.exists():
        raise MapFileError(f"{path}: file not found (shipped maps: {', '.join(SHIPPED_MAPS)})")
    if not path.is_file():
        raise MapFileError(f"{path}: not a file")
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        doc = _parse_yaml(path)
    elif suffix == ".json":
        doc = _parse_json(path)
    else:
        raise MapFileError(
            f"{path}: unknown map file extension '{path.suffix}' (expected .yaml, .yml or .json)"
        )
    if not isinstance(doc, dict):
        raise MapFileError(f"{path}: expected a mapping at the top level, got {_type_name(doc)}")
    if "image" in doc:
        return _load_grid_map(path, doc, grid_block_m, crop_margin_m)
    return _load_polygon_map(path, doc, strict)


def summarize_map(obstacle_map: ObstacleMap, samples: int = 200_000, seed: int = 0) -> MapSummary:
    """Piece count and free fraction (2D exact from the polygons, 3D Monte Carlo with a fixed seed)."""
    box_measure = float(np.prod(obstacle_map.bounds[:, 1] - obstacle_map.bounds[:, 0]))
    if obstacle_map.dim == 2:
        free = box_measure - _obstacle_union(obstacle_map).area
        fraction = free / box_measure
    else:
        rng = np.random.default_rng(seed)
        lo, hi = obstacle_map.bounds[:, 0], obstacle_map.bounds[:, 1]
        pts = rng.uniform(lo, hi, size=(samples, obstacle_map.dim))
        fraction = float(np.mean(~obstacle_map.in_obstacle(pts)))
    pieces = len(obstacle_map.convex_obstacles)
    return MapSummary(obstacle_map.name, obstacle_map.dim, pieces, float(fraction))


def _obstacle_union(obstacle_map: ObstacleMap) -> Any:
    geoms = obstacle_map.obstacle_polygons or tuple(shapely.Polygon(o) for o in obstacle_map.convex_obstacles)
    return shapely.union_all(list(geoms)) if geoms else shapely.Polygon()


# --------------------------------------------------------------------------- file parsing


def _yaml_loader() -> type:
    """SafeLoader that also reads exponent floats without a dot (``5e-2``) as numbers, as YAML 1.2 does."""
    import re

    import yaml

    class Loader(yaml.SafeLoader):
        pass

    exponent_float = re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$")
    Loader.add_implicit_resolver("tag:yaml.org,2002:float", exponent_float, list("-+0123456789."))
    return Loader


def _parse_yaml(path: Path) -> Any:
    import yaml

    text = _read_text(path)
    try:
        return yaml.load(text, Loader=_yaml_loader())  # noqa: S506 - a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = " ".join(str(exc.problem or exc.context or "invalid YAML").split())
        raise MapFileError(f"{path}: YAML syntax error{where}: {problem}") from None
    except yaml.YAMLError as exc:
        raise MapFileError(f"{path}: YAML syntax error: {' '.join(str(exc).split())}") from None


def _parse_json(path: Path) -> Any:
    text = _read_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        where = f"line {exc.lineno}, column {exc.colno}"
        raise MapFileError(f"{path}: JSON syntax error at {where}: {exc.msg}") from None


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise MapFileError(f"{path}: not a UTF-8 text file") from None
    except OSError as exc:
        raise MapFileError(f"{path}: cannot read ({exc.strerror})") from None


def _type_name(value: Any) -> str:
    return "nothing" if value is None else type(value).__name__


class _Fields:
    """Typed access to a parsed document; every failure names the file and the field."""

    def __init__(self, path: Path, doc: dict) -> None:
        self.path = path
        self.doc = doc

    def error(self, field: str, problem: str) -> MapFileError:
        return MapFileError(f"{self.path}: {field}: {problem}")

    def require(self, key: str) -> Any:
        if key not in self.doc:
            raise MapFileError(f"{self.path}: missing key '{key}'")
        return self.doc[key]

    def reject_unknown(self, allowed: set[str]) -> None:
        unknown = sorted(str(k) for k in self.doc if k not in allowed)
        if unknown:
            allowed_text = ", ".join(sorted(allowed))
            raise MapFileError(f"{self.path}: unknown key '{unknown[0]}' (allowed: {allowed_text})")

    def number(self, field: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(field, f"expected a number, got {value!r} ({_type_name(value)})")
        if not math.isfinite(value):
            raise self.error(field, f"expected a finite number, got {value!r}")
        return float(value)

    def string(self, field: str, value: Any) -> str:
        if not isinstance(value, str) or not value:
            raise self.error(field, f"expected a non-empty string, got {value!r} ({_type_name(value)})")
        return value

    def sequence(self, field: str, value: Any, length: int | None = None) -> list:
        if not isinstance(value, (list, tuple)):
            raise self.error(field, f"expected a list, got {value!r} ({_type_name(value)})")
        if length is not None and len(value) != length:
            raise self.error(field, f"expected {length} entries, got {len(value)}")
        return list(value)

    def vector(self, field: str, value: Any, length: int) -> FloatArray:
        items = self.sequence(field, value, length)
        return np.array([self.number(f"{field}[{k}]", v) for k, v in enumerate(items)], dtype=np.float64)


# --------------------------------------------------------------------------- polygon maps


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

    See the module docstring for the bound.
    """
    return radius / math.cos(3.0 * math.pi / (8 * INFLATION_QUAD_SEGS))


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

    from .obstacle_map import convex_hull_halfspaces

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


# --------------------------------------------------------------------------- map_server occupancy grids


def _load_grid_map(path: Path, doc: dict, grid_block_m: float, crop_margin_m: float) -> ObstacleMap:
    fields = _Fields(path, doc)
    fields.reject_unknown(_GRID_KEYS)
    image_name = fields.string("image", doc["image"])
    resolution = fields.number("resolution", fields.require("resolution"))
    if resolution <= 0:
        raise fields.error("resolution", f"must be > 0, got {resolution:g}")
    origin = fields.vector("origin", fields.require("origin"), 3)
    if origin[2] != 0.0:
        raise fields.error("origin", f"yaw {origin[2]:g} is not supported (only axis-aligned maps, yaw 0)")
    occupied_thresh = fields.number("occupied_thresh", fields.require("occupied_thresh"))
    free_thresh = fields.number("free_thresh", fields.require("free_thresh"))
    if not 0.0 <= free_thresh < occupied_thresh <= 1.0:
        raise fields.error(
            "free_thresh",
            f"thresholds must satisfy 0 <= free_thresh < occupied_thresh <= 1, "
            f"got free_thresh {free_thresh:g}, occupied_thresh {occupied_thresh:g}",
        )
    negate_value = doc.get("negate", 0)
    if isinstance(negate_value, bool):
        negate = negate_value
    elif isinstance(negate_value, int) and negate_value in (0, 1):
        negate = bool(negate_value)
    else:
        raise fields.error("negate", f"expected 0 or 1, got {negate_value!r}")
    mode = fields.string("mode", doc.get("mode", "trinary"))
    if mode not in _GRID_MODES:
        raise fields.error("mode", f"unknown mode '{mode}' (expected one of {', '.join(_GRID_MODES)})")

    image_path = Path(image_name) if Path(image_name).is_absolute() else path.parent / image_name
    shade, opaque = read_grey_image(image_path)
    if mode == "raw":
        value = np.rint(shade * 255.0)
        free = (value <= 100.0) & (value / 100.0 < free_thresh)
    else:
        occupancy = shade if negate else 1.0 - shade
        free = occupancy < free_thresh
        if mode == "scale":
            free &= opaque
    if not free.any():
        raise MapFileError(
            f"{path}: no free space: no cell of {image_path.name} is below free_thresh {free_thresh:g}"
        )
    block = max(1, int(grid_block_m / resolution + 1e-9))
    free, origin_xy = _crop_to_free(free, resolution, origin[:2], crop_margin_m, block)
    height, width = free.shape
    width_m, height_m = width * resolution, height * resolution
    bounds = np.array([[origin_xy[0], origin_xy[0] + width_m], [origin_xy[1], origin_xy[1] + height_m]])
    pieces = _grid_rectangles(_block_any(~free, block), resolution * block, origin_xy, height_m, bounds)
    polygons = _polygon_parts(shapely.union_all([shapely.Polygon(p) for p in pieces])) if pieces else []
    return ObstacleMap(path.stem, bounds, tuple(pieces), 0.0, tuple(polygons), str(path))


def _crop_to_free(
    free: NDArray[np.bool_], resolution: float, origin_xy: FloatArray, margin_m: float, block: int
) -> tuple[NDArray[np.bool_], FloatArray]:
    """The window of the image holding every free cell plus ``margin_m`` (row 0 = top) and its
    lower-left corner; ``margin_m <= 0`` keeps the whole image.  The window's top-left corner is on
    the image's ``block`` grid, so the coarsened obstacles are the same as without the crop."""
    if margin_m <= 0:
        return free, np.asarray(origin_xy, dtype=np.float64)
    height, width = free.shape
    pad = int(math.ceil(margin_m / resolution - 1e-9))
    rows, cols = np.flatnonzero(free.any(axis=1)), np.flatnonzero(free.any(axis=0))
    r0, r1 = max(0, rows[0] - pad) // block * block, min(height, rows[-1] + 1 + pad)
    c0, c1 = max(0, cols[0] - pad) // block * block, min(width, cols[-1] + 1 + pad)
    corner = np.array([origin_xy[0] + c0 * resolution, origin_xy[1] + (height - r1) * resolution])
    return free[r0:r1, c0:c1], corner


def _block_any(occupied: NDArray[np.bool_], block: int) -> NDArray[np.bool_]:
    """Coarsen by ``block`` x ``block`` cells from the top-left corner: a block is occupied if any cell is."""
    if block == 1:
        return occupied
    height, width = occupied.shape
    padded = np.zeros((-(-height // block) * block, -(-width // block) * block), dtype=bool)
    padded[:height, :width] = occupied
    return padded.reshape(padded.shape[0] // block, block, padded.shape[1] // block, block).any(axis=(1, 3))  # type: ignore[return-value]


def _grid_rectangles(
    occupied: NDArray[np.bool_], cell_m: float, origin_xy: FloatArray, top_offset_m: float, bounds: FloatArray
) -> list[FloatArray]:
    """Occupied cells as CCW rectangles clipped to ``bounds``.

    Runs of occupied cells along each row; equal runs in consecutive rows are merged.

    Row 0 is the top row; its top edge lies ``top_offset_m`` above ``origin_xy``.
    """
    height, width = occupied.shape
    open_runs: dict[tuple[int, int], int] = {}  # (first col, end col) -> first row of the open rectangle
    rects: list[tuple[int, int, int, int]] = []  # (row0, row1 exclusive, col0, col1 exclusive)
    for r in range(height + 1):
        runs: set[tuple[int, int]] = set()
        if r < height:
            row = np.concatenate([[False], occupied[r], [False]])
            edges = np.flatnonzero(row[1:] != row[:-1])
            runs = set(zip(edges[0::2].tolist(), edges[1::2].tolist()))
        for run in list(open_runs):
            if run not in runs:
                rects.append((open_runs.pop(run), r, run[0], run[1]))
        for run in runs:
            open_runs.setdefault(run, r)
    ox, top = float(origin_xy[0]), float(origin_xy[1]) + top_offset_m
    out = []
    for r0, r1, c0, c1 in sorted(rects):
        x0, x1 = ox + c0 * cell_m, min(ox + c1 * cell_m, bounds[0, 1])
        y0, y1 = max(top - r1 * cell_m, bounds[1, 0]), top - r0 * cell_m
        out.append(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
    return out


def read_grey_image(path: Path) -> tuple[FloatArray, NDArray[np.bool_]]:
    """(shade in [0, 1] per pixel, row 0 = top; opaque mask).  PGM/PNM by hand, the rest via pillow."""
    if not path.exists():
        raise MapFileError(f"{path}: image file not found")
    if path.suffix.lower() in _PNM_SUFFIXES:
        shade = _read_pgm(path)
        return shade, np.ones(shade.shape, dtype=bool)
    return _read_with_pillow(path)


def _read_pgm(path: Path) -> FloatArray:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MapFileError(f"{path}: cannot read image ({exc.strerror})") from None
    pos = 0
    tokens: list[bytes] = []

    def next_token() -> bytes:
        nonlocal pos
        while pos < len(data):
            ch = data[pos : pos + 1]
            if ch == b"#":
                end = data.find(b"\n", pos)
                pos = len(data) if end < 0 else end + 1
            elif ch.isspace():
                pos += 1
            else:
                break
        start = pos
        while pos < len(data) and not data[pos : pos + 1].isspace() and data[pos : pos + 1] != b"#":
            pos += 1
        return data[start:pos]

    magic = next_token()
    if magic not in (b"P2", b"P5"):
        raise MapFileError(
            f"{path}: unreadable image: not a greyscale PGM (magic {magic[:8]!r}, expected P2 or P5)"
        )
    for _ in range(3):
        tok = next_token()
        if not tok.isdigit():
            raise MapFileError(f"{path}: unreadable image: bad PGM header value {tok[:16]!r}")
        tokens.append(tok)
    width, height, maxval = (int(t) for t in tokens)
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        header = f"width {width}, height {height}, maxval {maxval}"
        raise MapFileError(f"{path}: unreadable image: bad PGM header ({header})")
    count = width * height
    if magic == b"P5":
        pos += 1  # exactly one whitespace byte separates the header from the raster
        itemsize = 1 if maxval < 256 else 2
        raster = data[pos : pos + count * itemsize]
        if len(raster) < count * itemsize:
            needs = f"{width}x{height} needs {count * itemsize} bytes of pixels"
            raise MapFileError(f"{path}: truncated image: {needs}, found {len(raster)}")
        values = np.frombuffer(raster, dtype=np.uint8 if itemsize == 1 else ">u2").astype(np.float64)
    else:
        items: list[int] = []
        for _ in range(count):
            tok = next_token()
            if not tok:
                needs = f"{width}x{height} needs {count} values"
                raise MapFileError(f"{path}: truncated image: {needs}, found {len(items)}")
            if not tok.isdigit():
                raise MapFileError(f"{path}: unreadable image: bad pixel value {tok[:16]!r}")
            items.append(int(tok))
        values = np.asarray(items, dtype=np.float64)
    if values.max(initial=0.0) > maxval:
        raise MapFileError(f"{path}: unreadable image: pixel value {values.max():g} exceeds maxval {maxval}")
    return (values / maxval).reshape(height, width)


def _read_with_pillow(path: Path) -> tuple[FloatArray, NDArray[np.bool_]]:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                shade = np.asarray(im, dtype=np.float64) / 65535.0
                opaque = np.ones(shade.shape, dtype=bool)
            else:
                rgba = np.asarray(im.convert("RGBA"), dtype=np.float64)
                shade = rgba[..., :3].mean(axis=2) / 255.0
                opaque = rgba[..., 3] >= 255.0
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, Image.DecompressionBombError) as exc:
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise MapFileError(f"{path}: unreadable image ({detail})") from None
    return shade, opaque
