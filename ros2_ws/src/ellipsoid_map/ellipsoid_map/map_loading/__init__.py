"""Map files -> `ObstacleMap`: the entry point `load_map` for polygon maps (YAML/JSON, 2D or 3D) and ROS
map_server occupancy grids. The formats are specified in docs/map_formats.md."""

from __future__ import annotations

import errno
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from ..errors import MapFileError
from ..obstacle_map import ObstacleMap
from .convex import MIN_PIECE_AREA, SLIVER_WIDTH_M, convex_pieces
from .files import _parse_json, _parse_yaml, _type_name
from .grid import CROP_MARGIN_M, GRID_BLOCK_M, _load_grid_map, read_grey_image
from .polygons import BOUNDS_TOL, INFLATION_QUAD_SEGS, _load_polygon_map, inflation_offset

__all__ = [
    "BOUNDS_TOL", "CROP_MARGIN_M", "GRID_BLOCK_M", "INFLATION_QUAD_SEGS", "MAPS_DIR", "MIN_PIECE_AREA",
    "SHIPPED_MAPS", "SLIVER_WIDTH_M", "MapSummary", "convex_pieces", "inflation_offset", "load_map",
    "read_grey_image", "resolve_map_path", "shipped_map_path", "summarize_map",
]

SHIPPED_MAPS: tuple[str, ...] = ("jagged", "spiral", "box3d", "depot")
MAPS_DIR = Path(__file__).resolve().parent.parent / "maps"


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
    docs/map_formats.md (0 keeps single cells / the whole image).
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
