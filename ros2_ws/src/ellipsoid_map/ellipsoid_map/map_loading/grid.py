"""ROS map_server occupancy grids (YAML + PGM/PNM or any image pillow reads) -> `ObstacleMap` of
axis-aligned rectangles (docs/map_formats.md)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import shapely
from numpy.typing import NDArray

from ..errors import MapFileError
from ..obstacle_map import FloatArray, ObstacleMap
from .convex import _polygon_parts
from .files import _Fields

GRID_BLOCK_M = 0.2  # map_server obstacle cells are coarsened (conservatively) to blocks of about this size
CROP_MARGIN_M = 1.0  # map_server maps: bounds = free cells' bounding box + this (0 = the whole image)
_GRID_KEYS = {"image", "resolution", "origin", "occupied_thresh", "free_thresh", "negate", "mode"}
_GRID_MODES = ("trinary", "scale", "raw")
_PNM_SUFFIXES = {".pgm", ".pnm"}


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
        items: list[float] = []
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
