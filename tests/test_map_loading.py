"""Map loading: polygon maps (2D/3D), map_server grids, shipped maps, and every bad-map error."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ellipsoid_map.errors import MapFileError
from ellipsoid_map.map_loading import (
    BOUNDS_TOL,
    SHIPPED_MAPS,
    convex_pieces,
    inflation_offset,
    load_map,
    shipped_map_path,
    summarize_map,
)
from ellipsoid_map.map_loading.convex import MIN_PIECE_AREA, SLIVER_WIDTH_M

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data" / "maps"


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def assert_one_line_error(path: Path, match: str, **kwargs) -> str:
    """load_map(path) raises MapFileError: one line, starting with the path, matching ``match``."""
    with pytest.raises(MapFileError, match=match) as info:
        load_map(path, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path)), message
    return message


def is_convex_ccw(piece: np.ndarray) -> bool:
    d1 = np.roll(piece, -1, axis=0) - piece
    d2 = np.roll(d1, -1, axis=0)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    return bool(np.all(cross > 0))


# --------------------------------------------------------------------------- shipped maps


@pytest.mark.parametrize("name", SHIPPED_MAPS)
def test_shipped_maps_load_by_name_and_path(name: str) -> None:
    by_name = load_map(name)
    by_path = load_map(shipped_map_path(name))
    assert by_name.name == name
    assert len(by_name.convex_obstacles) == len(by_path.convex_obstacles) > 0
    for piece in by_name.convex_obstacles:  # pieces lie within the bounds
        assert np.all(piece >= by_name.bounds[:, 0] - 1e-9) and np.all(piece <= by_name.bounds[:, 1] + 1e-9)
    if by_name.dim == 2:
        assert all(is_convex_ccw(p) for p in by_name.convex_obstacles)


@pytest.mark.parametrize("name", ["jagged", "spiral"])
def test_paper_style_maps_match_the_brief(name: str) -> None:
    import yaml

    doc = yaml.safe_load(shipped_map_path(name).read_text())
    assert doc["bounds"] == [[-15, 15], [-15, 15]]
    assert 15 <= len(doc["obstacles"]) <= 20
    polygons = [shapely.Polygon(o) for o in doc["obstacles"]]
    assert any(abs(p.convex_hull.area - p.area) > 0.1 for p in polygons), "no non-convex polygon"
    pairs = [(a, b) for k, a in enumerate(polygons) for b in polygons[:k]]
    assert any(a.intersection(b).area > 0.01 for a, b in pairs), "no overlapping polygons"
    obstacle_map = load_map(name)
    summary = summarize_map(obstacle_map)
    assert 0.65 <= summary.free_fraction <= 0.8
    free = shapely.box(-15, -15, 15, 15).difference(shapely.union_all(list(obstacle_map.obstacle_polygons)))
    # connected free space with corridors of at least ~1.9 m: eroding by 0.95 m leaves one region
    assert len(shapely.get_parts(free.buffer(-0.95))) == 1
    # distinct obstacle groups are at least 2 m apart, and at least 2 m from the bounds
    parts = list(obstacle_map.obstacle_polygons)
    gaps = [parts[i].distance(parts[j]) for i in range(len(parts)) for j in range(i)]
    assert min(gaps) >= 2.0 - 1e-6
    assert min(shapely.box(-15, -15, 15, 15).exterior.distance(p) for p in parts) >= 2.0 - 1e-6


def test_box3d_is_3d_with_boxes_and_polyhedra() -> None:
    m = load_map("box3d")
    assert m.dim == 3 and 4 <= len(m.convex_obstacles) <= 8
    assert np.array_equal(m.bounds, [[0, 10], [0, 10], [0, 10]])
    inside = np.array([[2.75, 2.75, 3.0], [7.25, 2.5, 3.6], [2.5, 6.8, 5.5], [7.5, 2.0, 7.5]])
    outside = np.array([[5.0, 5.0, 5.0], [2.75, 2.75, 8.0], [9.5, 9.5, 9.5], [2.5, 7.0, 9.0]])
    assert m.in_obstacle(inside).all()
    assert not m.in_obstacle(outside).any()


def test_unknown_shipped_name_is_a_clear_error() -> None:
    with pytest.raises(MapFileError, match=r"no shipped map of that name"):
        shipped_map_path("maze")
    with pytest.raises(MapFileError, match=r"maze: file not found \(shipped maps: jagged"):
        load_map("maze")


# --------------------------------------------------------------------------- polygon maps


def test_overlapping_nonconvex_polygons_are_united_and_split() -> None:
    m = load_map(DATA / "overlap.yaml")
    import yaml

    doc = yaml.safe_load((DATA / "overlap.yaml").read_text())
    union = shapely.union_all([shapely.Polygon(o) for o in doc["obstacles"]])
    assert len(m.obstacle_polygons) == 2  # L and U merged into one, the triangle apart
    assert sum(shapely.Polygon(p).area for p in m.convex_obstacles) == pytest.approx(union.area)
    assert all(is_convex_ccw(p) for p in m.convex_obstacles)
    # the L/U overlap, the L's arm, the U's arm, the triangle
    assert m.in_obstacle([[4.6, 1.8], [1.5, 5.0], [7.5, 4.5], [7.5, 6.5]]).all()
    assert not m.in_obstacle([[6.0, 4.0], [3.0, 4.0], [9.5, 1.0]]).any()  # inside the U, inside the L, corner
    assert m.robot_radius == 0.0 and m.name == "overlap" and m.source == str(DATA / "overlap.yaml")


def test_json_map_equals_yaml_map() -> None:
    a, b = load_map(DATA / "overlap.yaml"), load_map(DATA / "overlap.json")
    assert len(a.convex_obstacles) == len(b.convex_obstacles)
    for p, q in zip(a.convex_obstacles, b.convex_obstacles):
        assert np.array_equal(p, q)


def test_convex_obstacle_stays_one_piece_and_l_shape_is_two() -> None:
    assert len(convex_pieces(shapely.Polygon([[0, 0], [2, 0], [3, 1], [1, 2]]))) == 1
    pieces = convex_pieces(shapely.Polygon([[0, 0], [4, 0], [4, 1], [1, 1], [1, 4], [0, 4]]))
    assert len(pieces) == 2 and all(is_convex_ccw(p) for p in pieces)


def test_enclosed_hole_stays_free(tmp_path: Path) -> None:
    # two U shapes facing each other close a ring around a free hole
    path = write(
        tmp_path,
        "ring.yaml",
        "bounds: [[0, 10], [0, 10]]\nobstacles:\n"
        "  - [[2, 2], [8, 2], [8, 3], [3, 3], [3, 7], [8, 7], [8, 8], [2, 8]]\n"
        "  - [[7, 2.5], [8, 2.5], [8, 7.5], [7, 7.5]]\n",
    )
    m = load_map(path)
    assert m.name == "ring"  # the file stem when no name is given
    assert len(m.obstacle_polygons) == 1 and len(m.obstacle_polygons[0].interiors) == 1
    assert not m.in_obstacle([[5, 5]]).any()
    assert m.in_obstacle([[2.5, 5], [7.5, 5], [5, 2.5], [5, 7.5]]).all()


def test_box_obstacles_in_2d_and_closed_rings(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "boxes.yaml",
        "bounds: [[0, 10], [0, 10]]\nobstacles:\n"
        "  - {box: {min: [1, 1], max: [3, 2]}}\n"
        "  - [[5, 5], [6, 5], [6, 6], [5, 6], [5, 5]]\n",
    )
    m = load_map(path)
    assert m.in_obstacle([[2, 1.5], [5.5, 5.5]]).all()
    assert not m.in_obstacle([[2, 2.5], [4, 4]]).any()


def test_exponent_floats_without_a_dot_are_numbers(tmp_path: Path) -> None:
    shutil.copy(DATA / "tiny_grid.pgm", tmp_path / "g.pgm")
    text = (
        "image: g.pgm\nresolution: 5e-1\norigin: [-15e-1, -1E+0, 0]\n"
        "occupied_thresh: 65e-2\nfree_thresh: 0.25\n"
    )
    m = load_map(write(tmp_path, "exp.yaml", text))
    assert np.allclose(m.bounds, [[-1.5, 1.5], [-1.0, 1.0]])


def test_obstacle_touching_the_bounds_is_fine(tmp_path: Path) -> None:
    text = "bounds: [[0, 10], [0, 10]]\nobstacles:\n  - [[0, 0], [10, 0], [10, 1e-10], [0, 1]]\n"
    path = write(tmp_path, "edge.yaml", text)
    assert load_map(path).in_obstacle([[0.5, 0.4]]).all()


@st.composite
def star_polygons(draw: st.DrawFn) -> list[list[float]]:
    """Random simple polygons: star-shaped around a centre, radii jagged, in [0, 10]^2."""
    n = draw(st.integers(3, 9))
    cx, cy = draw(st.floats(2.5, 7.5)), draw(st.floats(2.5, 7.5))
    offsets = draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n))
    radii = draw(st.lists(st.floats(0.3, 2.4), min_size=n, max_size=n))
    angles = (np.arange(n) + 0.8 * np.asarray(offsets)) * 2 * np.pi / n
    return [[float(cx + r * np.cos(a)), float(cy + r * np.sin(a))] for r, a in zip(radii, angles)]


def polygon_map_text(polygons: list[list[list[float]]], radius: float = 0.0) -> str:
    rows = "\n".join("  - [" + ", ".join(f"[{x!r}, {y!r}]" for x, y in p) + "]" for p in polygons)
    return f"bounds: [[0, 10], [0, 10]]\nrobot_radius: {radius!r}\nobstacles:\n{rows}\n"


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(star_polygons(), min_size=1, max_size=4), st.integers(0, 2**31 - 1))
@example(  # two near-equal hexagons: their union's convex split leaves a sliver that the loader fattens
    [[[4.0, 3.0], [3.5, 3.8660254037844384], [2.5, 3.866025403784439], [2.5, 3.0], [2.4999999999999996, 2.1339745962155616],
      [3.5, 2.1339745962155616]],
     [[4.0, 3.0], [3.5, 3.8660254037844384], [2.5, 3.866025403784439], [2.0, 3.0], [2.5014176994462414, 2.1331576327990645],
      [3.5, 2.1339745962155616]]], 0)
def test_pieces_reproduce_the_union(tmp_path: Path, polygons: list, seed: int) -> None:
    """in_obstacle(p) == (the union of the input polygons contains p), for points away from its boundary.

    The pieces tile the union, except that a sliver piece is fattened by up to SLIVER_WIDTH_M (a superset:
    it may overlap its neighbours and reach that far past the union's boundary)."""
    m = load_map(write(tmp_path, "random.yaml", polygon_map_text(polygons)))
    union = shapely.union_all([shapely.Polygon(p) for p in polygons])
    assert all(is_convex_ccw(p) for p in m.convex_obstacles)
    shapes = [shapely.Polygon(p) for p in m.convex_obstacles]
    pieces = shapely.union_all(shapes)
    assert union.difference(pieces).area <= 1e-9 * union.area  # no obstacle area lost
    # nothing added farther out (relative: the buffer's arcs are polygons, 1.5e-12 of rounding was seen)
    assert pieces.difference(union.buffer(SLIVER_WIDTH_M)).area <= 1e-9 * union.area
    # a fattened sliver has at most MIN_PIECE_AREA + perimeter x SLIVER_WIDTH_M + pi SLIVER_WIDTH_M^2
    fat_max = lambda p: MIN_PIECE_AREA + p.length * SLIVER_WIDTH_M + math.pi * SLIVER_WIDTH_M**2  # noqa: E731
    thin = sum(p.area for p in shapes if p.area <= fat_max(p))
    assert sum(p.area for p in shapes) - pieces.area <= 1e-9 * union.area + thin  # no other piece overlaps
    pts = np.random.default_rng(seed).uniform(0, 10, size=(400, 2))
    away = shapely.distance(union.boundary, shapely.points(pts)) > SLIVER_WIDTH_M
    expected = shapely.contains_xy(union, pts[:, 0], pts[:, 1])
    assert np.array_equal(m.in_obstacle(pts)[away], expected[away])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(star_polygons(), st.floats(0.05, 1.0), st.integers(0, 2**31 - 1))
def test_robot_radius_inflation_is_conservative_and_tight(
    tmp_path: Path, polygon: list, radius: float, seed: int
) -> None:
    """Every point within r of the obstacle is inside the inflated one; none beyond the buffer offset is."""
    m = load_map(write(tmp_path, "inflated.yaml", polygon_map_text([polygon], radius)))
    assert m.robot_radius == radius
    original = shapely.Polygon(polygon)
    pts = np.random.default_rng(seed).uniform(0, 10, size=(600, 2))
    dist = shapely.distance(original, shapely.points(pts))
    inside = m.in_obstacle(pts)
    assert inside[dist < radius * (1 - 1e-9)].all()
    limit = inflation_offset(radius)
    assert limit <= 1.05 * radius
    assert not inside[dist > limit * (1 + 1e-9)].any()


def test_inflation_is_clipped_to_the_bounds(tmp_path: Path) -> None:
    text = POLY_HEAD + "robot_radius: 0.5\nobstacles:\n  - [[0, 0], [10, 0], [10, 1], [0, 1]]\n"
    path = write(tmp_path, "wall.yaml", text)
    m = load_map(path)
    assert all(np.all(p >= -1e-12) and np.all(p <= 10 + 1e-12) for p in m.convex_obstacles)
    assert m.in_obstacle([[5, 1.45]]).all() and not m.in_obstacle([[5, 1.6]]).any()


def test_3d_boxes_polyhedra_and_inflation(tmp_path: Path) -> None:
    text = (
        "bounds: [[0, 4], [0, 4], [0, 4]]\nrobot_radius: 0.25\nobstacles:\n"
        "  - {box: {min: [1, 1, 0], max: [2, 2, 1]}}\n"
        "  - [[3, 3, 3], [4, 3, 3], [3, 4, 3], [3, 3, 4]]\n"
    )
    m = load_map(write(tmp_path, "small3d.yaml", text))
    assert m.dim == 3 and len(m.convex_obstacles) == 2
    box = m.convex_obstacles[0]
    assert np.allclose(box.min(axis=0), [0.75, 0.75, 0.0])  # the floor face stays at the bounds
    assert np.allclose(box.max(axis=0), [2.25, 2.25, 1.25])
    assert m.in_obstacle([[2.2, 1.5, 0.5], [3.1, 3.1, 3.1]]).all()
    assert not m.in_obstacle([[2.3, 1.5, 0.5], [1.5, 1.5, 1.3], [2.0, 2.0, 2.0]]).any()
    from scipy.spatial import ConvexHull

    tetra = m.convex_obstacles[1]  # faces moved out by 0.25, then clipped to the bounds at 4
    assert tetra.min(axis=0) == pytest.approx([2.75] * 3) and tetra.max(axis=0) == pytest.approx([4.0] * 3)
    obstacle_volume = 1.5 * 1.5 * 1.25 + ConvexHull(tetra).volume  # the two pieces are disjoint
    assert summarize_map(m).free_fraction == pytest.approx(1 - obstacle_volume / 64, abs=0.005)


# --------------------------------------------------------------------------- map_server grids


def cell_center(row: int, col: int, height: int = 4, res: float = 0.5, origin=(-1.5, -1.0)) -> list[float]:
    return [origin[0] + (col + 0.5) * res, origin[1] + (height - row - 0.5) * res]


def test_tiny_grid_trinary_defaults_negative_origin_and_comment() -> None:
    m = load_map(DATA / "tiny_grid.yaml")  # no mode key, PGM header comment, origin (-1.5, -1.0)
    assert m.name == "tiny_grid"
    assert np.allclose(m.bounds, [[-1.5, 1.5], [-1.0, 1.0]])
    occupied = [cell_center(1, 1), cell_center(1, 2), cell_center(2, 1)]
    unknown = [cell_center(1, 4)]  # 128: between the thresholds -> unknown -> obstacle
    grey_free = [cell_center(2, 2), cell_center(3, 3)]  # 205 (p 0.196) and 200 (p 0.216) < free_thresh 0.25
    white = [cell_center(0, 0), cell_center(3, 5), cell_center(2, 4)]
    assert m.in_obstacle(occupied + unknown).all()
    assert not m.in_obstacle(grey_free + white).any()
    # the three black cells in an L become two rectangles; the unknown cell one more
    assert len(m.convex_obstacles) == 3


def test_ascii_pgm_equals_binary_pgm() -> None:
    a, b = load_map(DATA / "tiny_grid.yaml"), load_map(DATA / "tiny_grid_ascii.yaml")
    assert len(a.convex_obstacles) == len(b.convex_obstacles)
    for p, q in zip(a.convex_obstacles, b.convex_obstacles):
        assert np.array_equal(p, q)


def test_grey_on_either_side_of_free_thresh() -> None:
    strict = load_map(DATA / "tiny_grid_strict.yaml")  # free_thresh 0.2
    assert not strict.in_obstacle([cell_center(2, 2)]).any()  # 205: p = 0.196 < 0.2, free
    assert strict.in_obstacle([cell_center(3, 3)]).all()  # 200: p = 0.216 >= 0.2, obstacle


def test_depot_grey_pixels_are_free() -> None:
    m = load_map("depot")
    assert np.allclose(m.bounds, [[0, 604 * 0.05], [0, 307 * 0.05]])
    from ellipsoid_map.map_loading import read_grey_image

    shade, _ = read_grey_image(shipped_map_path("depot").parent / "depot.pgm")
    values = np.rint(shade * 255).astype(int)
    assert values[0, 0] == 205  # the top-left corner is grey
    rows, cols = np.nonzero(values == 0)
    centers = np.stack([(cols + 0.5) * 0.05, (307 - rows - 0.5) * 0.05], axis=1)
    assert m.in_obstacle(centers).all()  # every black pixel is inside an obstacle piece (conservative)
    exact = load_map("depot", grid_block_m=0.0)  # single cells: exactly map_server's free set
    grey_rows, grey_cols = np.nonzero(values == 205)
    grey = np.stack([(grey_cols + 0.5) * 0.05, (307 - grey_rows - 0.5) * 0.05], axis=1)
    rng = np.random.default_rng(5)
    assert not exact.in_obstacle(rng.permutation(grey)[:400]).any()
    assert exact.in_obstacle(rng.permutation(centers)[:400]).all()
    assert len(m.convex_obstacles) < 250 < len(exact.convex_obstacles)


def test_negate_scale_and_raw_modes(tmp_path: Path) -> None:
    shutil.copy(DATA / "tiny_grid.pgm", tmp_path / "g.pgm")
    base = "image: g.pgm\nresolution: 0.5\norigin: [-1.5, -1.0, 0]\n" + THRESHOLDS
    negated = load_map(write(tmp_path, "neg.yaml", base + "negate: 1\n"))
    assert not negated.in_obstacle([cell_center(1, 1)]).any()  # black is free when negated
    assert negated.in_obstacle([cell_center(0, 0)]).all()  # white is occupied
    scale = load_map(write(tmp_path, "scale.yaml", base + "mode: scale\n"))
    assert scale.in_obstacle([cell_center(1, 4), cell_center(1, 1)]).all()
    assert not scale.in_obstacle([cell_center(2, 2)]).any()
    # raw: value = pixel; 0..100 is an occupancy percentage, > 100 unknown
    raw_pixels = bytes([0, 10, 30, 100, 150, 24])
    (tmp_path / "raw.pgm").write_bytes(b"P5\n6 1\n255\n" + raw_pixels)
    raw_text = "image: raw.pgm\nresolution: 1.0\norigin: [0, 0, 0]\n" + THRESHOLDS + "mode: raw\n"
    raw = load_map(write(tmp_path, "raw.yaml", raw_text))
    centers = [[c + 0.5, 0.5] for c in range(6)]
    assert raw.in_obstacle(centers).tolist() == [False, False, True, True, True, False]


def test_sixteen_bit_pgm_and_png(tmp_path: Path) -> None:
    from PIL import Image

    values = np.array([[1000, 0], [500, 1000]], dtype=">u2")
    (tmp_path / "deep.pgm").write_bytes(b"P5\n2 2\n1000\n" + values.tobytes())
    yaml_text = "resolution: 1.0\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.25\n"
    deep = load_map(write(tmp_path, "deep.yaml", "image: deep.pgm\n" + yaml_text))
    # black, and 500 of 1000 (p = 0.5, between the thresholds: unknown)
    assert deep.in_obstacle([[1.5, 1.5], [0.5, 0.5]]).tolist() == [True, True]
    assert deep.in_obstacle([[0.5, 1.5], [1.5, 0.5]]).tolist() == [False, False]
    Image.fromarray(np.array([[255, 0], [205, 255]], dtype=np.uint8)).save(tmp_path / "img.png")
    png = load_map(write(tmp_path, "png.yaml", "image: img.png\n" + yaml_text))
    assert png.in_obstacle([[1.5, 1.5], [0.5, 0.5], [0.5, 1.5]]).tolist() == [True, False, False]


def test_block_coarsening_is_conservative(tmp_path: Path) -> None:
    pixels = np.full((10, 10), 254, dtype=np.uint8)
    pixels[3, 6] = 0  # one black cell of 0.05 m
    (tmp_path / "speck.pgm").write_bytes(b"P5\n10 10\n255\n" + pixels.tobytes())
    text = "image: speck.pgm\nresolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.25\n"
    m = load_map(write(tmp_path, "speck.yaml", text))
    (piece,) = m.convex_obstacles  # the 4 x 4 block holding that cell: x in [0.2, 0.4], y in [0.3, 0.5]
    assert np.allclose(piece.min(axis=0), [0.2, 0.3]) and np.allclose(piece.max(axis=0), [0.4, 0.5])
    assert m.in_obstacle([[0.325, 0.325]]).all()  # the black cell's centre
    # the bottom block row is clipped to the bounds (10 rows = 2.5 blocks of 4)
    pixels[9, 0] = 0
    (tmp_path / "speck.pgm").write_bytes(b"P5\n10 10\n255\n" + pixels.tobytes())
    m = load_map(tmp_path / "speck.yaml")
    assert min(p[:, 1].min() for p in m.convex_obstacles) == pytest.approx(0.0)


# --------------------------------------------------------------------------- bad maps: one line each


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("bad_missing_bounds.yaml", r"missing key 'bounds'"),
        ("bad_type.yaml", r"bounds\[1\]\[1\]: expected a number, got 'ten' \(str\)"),
        ("bad_two_vertices.yaml", r"obstacles\[0\]: a polygon needs at least 3 distinct vertices, got 2"),
        (
            "bad_self_intersecting.yaml",
            r"obstacles\[1\]: polygon is self-intersecting \(Self-intersection\[6 6\]\)",
        ),
        (
            "bad_outside.yaml",
            r"obstacles\[0\]: vertex 1 \[11.0, 8.0\] lies outside the bounds .*obstacle outside bounds",
        ),
        ("bad_syntax.yaml", r"YAML syntax error at line 3, column \d+"),
        ("bad_no_free.yaml", r"no free space: the obstacles cover the whole bounds"),
        ("bad_mode.yaml", r"mode: unknown mode 'ternary' \(expected one of trinary, scale, raw\)"),
        ("truncated.yaml", r"truncated.pgm: truncated image: 6x4 needs 24 bytes of pixels, found 13"),
    ],
)
def test_bad_map_files(name: str, match: str) -> None:
    """Strict loading (today's rule for messy polygons); non-strict repairs are tested in test_map_repair."""
    path = DATA / name
    if name == "truncated.yaml":  # the message names the image file
        with pytest.raises(MapFileError, match=match) as info:
            load_map(path)
        assert "\n" not in str(info.value) and str(DATA / "truncated.pgm") in str(info.value)
        return
    assert_one_line_error(path, match, strict=True)


POLY_HEAD = "bounds: [[0, 10], [0, 10]]\n"
CUBE_HEAD = "bounds: [[0, 1], [0, 1], [0, 1]]\n"
THRESHOLDS = "occupied_thresh: 0.65\nfree_thresh: 0.25\n"
GRID_HEAD = "image: g.pgm\nresolution: 0.5\norigin: [0, 0, 0]\n"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (POLY_HEAD, r"missing key 'obstacles'"),
        ("[1, 2]\n", r"expected a mapping at the top level, got list"),
        ("", r"expected a mapping at the top level, got nothing"),
        (POLY_HEAD + "obstacles: 3\n", r"obstacles: expected a list, got 3 \(int\)"),
        (POLY_HEAD + "obstacle: []\n", r"unknown key 'obstacle'"),
        ("bounds: [[0, 10]]\nobstacles: []\n", r"bounds: expected 2 rows \(2D\) or 3 rows \(3D\)"),
        ("bounds: [[0, 10], [5, 5]]\nobstacles: []\n", r"bounds\[1\]: min 5 must be less than max 5"),
        ("bounds: [[0, 10], [0, 10, 20]]\nobstacles: []\n", r"bounds\[1\]: expected 2 entries, got 3"),
        (POLY_HEAD + "robot_radius: -1\nobstacles: []\n", r"robot_radius: must be >= 0, got -1"),
        (
            POLY_HEAD + "robot_radius: true\nobstacles: []\n",
            r"robot_radius: expected a number, got True \(bool\)",
        ),
        (POLY_HEAD + "name: 7\nobstacles: []\n", r"name: expected a non-empty string, got 7"),
        (
            POLY_HEAD + "obstacles:\n  - [[1, 1], [2, 1], [1, 1]]\n",
            r"obstacles\[0\]: a polygon needs at least 3 distinct",
        ),
        (POLY_HEAD + "obstacles:\n  - [[1, 1], [2, 2], [3, 3]]\n", r"obstacles\[0\]: polygon has zero area"),
        (
            POLY_HEAD + "obstacles:\n  - [[1, 1], [2, 1, 0], [1, 2]]\n",
            r"obstacles\[0\]\[1\]: expected 2 entries, got 3",
        ),
        (
            POLY_HEAD + "obstacles:\n  - [[1, 1], [2, .nan], [1, 2]]\n",
            r"obstacles\[0\]\[1\]\[1\]: expected a finite number",
        ),
        (
            POLY_HEAD + "obstacles:\n  - [[20, 20], [21, 20], [21, 21]]\n",
            r"obstacles\[0\]: vertex 0 \[20.0, 20.0\] lies outside",
        ),
        (
            POLY_HEAD + f"obstacles:\n  - [[1, 1], [{10 + 10 * BOUNDS_TOL!r}, 1], [1, 2]]\n",
            r"vertex 1 .* lies outside",
        ),
        (
            POLY_HEAD + "obstacles:\n  - [[1, 1], [3, 3], [3, 1], [1, 3]]\n",
            r"obstacles\[0\]: polygon is self-intersecting",
        ),
        (
            POLY_HEAD + "obstacles:\n  - {box: {min: [3, 3], max: [1, 4]}}\n",
            r"obstacles\[0\].box: min \[3.0, 3.0\] must be less",
        ),
        (
            POLY_HEAD + "obstacles:\n  - {cube: 1}\n",
            r"obstacles\[0\]: expected a vertex list or \{box: \{min, max\}\}",
        ),
        (
            POLY_HEAD + "obstacles:\n  - {box: [1, 2]}\n",
            r"obstacles\[0\].box: expected a mapping with keys min and max",
        ),
        (
            "bounds: [[0, 1], [0, 1], [0, 1]]\nobstacles:\n  - [[0, 0, 0], [1, 0, 0], [0, 1, 0]]\n",
            r"polyhedron needs at least 4 vertices, got 3",
        ),
        (
            CUBE_HEAD + "obstacles:\n  - [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]\n",
            r"polyhedron is flat",
        ),
        (
            "bounds: [[0, 1], [0, 1], [0, 1]]\nobstacles:\n  - {box: {min: [0, 0, 0], max: [1, 1, 1]}}\n",
            r"no free space",
        ),
        ("bounds: [[0, 1], [0, 1]]\nobstacles:\n  - {box: {min: [0, 0], max: [1, 1]}}\n", r"no free space"),
    ],
)
def test_bad_polygon_maps(tmp_path: Path, text: str, match: str) -> None:
    assert_one_line_error(write(tmp_path, "bad.yaml", text), match, strict=True)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (GRID_HEAD + "occupied_thresh: 0.65\n", r"missing key 'free_thresh'"),
        (
            "image: g.pgm\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.25\n",
            r"missing key 'resolution'",
        ),
        (
            GRID_HEAD + "occupied_thresh: 0.25\nfree_thresh: 0.65\n",
            r"free_thresh: thresholds must satisfy 0 <= free_thresh < occupied_thresh <= 1",
        ),
        (GRID_HEAD + "occupied_thresh: 1.5\nfree_thresh: 0.25\n", r"thresholds must satisfy"),
        (
            GRID_HEAD + "occupied_thresh: 0.65\nfree_thresh: 0.25\nmode: Trinary\n",
            r"mode: unknown mode 'Trinary'",
        ),
        (
            GRID_HEAD + "occupied_thresh: 0.65\nfree_thresh: 0.25\nnegate: 2\n",
            r"negate: expected 0 or 1, got 2",
        ),
        (GRID_HEAD + "occupied_thresh: 0.65\nfree_thresh: 0.25\nunknown: 1\n", r"unknown key 'unknown'"),
        (
            "image: g.pgm\nresolution: 0\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.25\n",
            r"resolution: must be > 0, got 0",
        ),
        (
            "image: g.pgm\nresolution: '0.05'\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.25\n",
            r"resolution: expected a number, got '0.05' \(str\)",
        ),
        (
            "image: g.pgm\nresolution: 0.5\norigin: [0, 0, 0.5]\noccupied_thresh: 0.65\nfree_thresh: 0.25\n",
            r"origin: yaw 0.5 is not supported",
        ),
        (
            "image: g.pgm\nresolution: 0.5\norigin: [0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.25\n",
            r"origin: expected 3 entries, got 2",
        ),
        (
            "image: ''\nresolution: 0.5\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.25\n",
            r"image: expected a non-empty string",
        ),
    ],
)
def test_bad_grid_yaml(tmp_path: Path, text: str, match: str) -> None:
    shutil.copy(DATA / "tiny_grid.pgm", tmp_path / "g.pgm")
    assert_one_line_error(write(tmp_path, "grid.yaml", text), match)


GOOD_GRID = "resolution: 0.5\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.25\n"


@pytest.mark.parametrize(
    ("image_name", "content", "match"),
    [
        ("missing.pgm", None, r"missing.pgm: image file not found"),
        (
            "color.pgm",
            b"P6\n2 2\n255\n" + bytes(12),
            r"color.pgm: unreadable image: not a greyscale PGM \(magic b'P6'",
        ),
        (
            "header.pgm",
            b"P5\n2 x\n255\n" + bytes(4),
            r"header.pgm: unreadable image: bad PGM header value b'x'",
        ),
        ("zero.pgm", b"P5\n0 2\n255\n", r"zero.pgm: unreadable image: bad PGM header \(width 0"),
        ("over.pgm", b"P2\n2 1\n15\n3 99\n", r"over.pgm: unreadable image: pixel value 99 exceeds maxval 15"),
        ("short.pgm", b"P2\n2 2\n255\n1 2 3\n", r"short.pgm: truncated image: 2x2 needs 4 values, found 3"),
        ("garbage.png", b"this is not a png", r"garbage.png: unreadable image \(cannot identify image file"),
        (
            "black.pgm",
            b"P5\n2 2\n255\n" + bytes(4),
            r"grid.yaml: no free space: no cell of black.pgm is below free_thresh 0.25",
        ),
    ],
)
def test_bad_grid_images(tmp_path: Path, image_name: str, content: bytes | None, match: str) -> None:
    if content is not None:
        (tmp_path / image_name).write_bytes(content)
    path = write(tmp_path, "grid.yaml", f"image: {image_name}\n" + GOOD_GRID)
    with pytest.raises(MapFileError, match=match) as info:
        load_map(path)
    assert "\n" not in str(info.value) and str(info.value).startswith(str(tmp_path))


def test_truncated_png(tmp_path: Path) -> None:
    from PIL import Image

    Image.fromarray(np.full((40, 40), 254, dtype=np.uint8)).save(tmp_path / "full.png")
    data = (tmp_path / "full.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    path = write(tmp_path, "grid.yaml", "image: cut.png\n" + GOOD_GRID)
    with pytest.raises(MapFileError, match=r"cut.png: unreadable image \(") as info:
        load_map(path)
    assert "\n" not in str(info.value)


def test_file_level_errors(tmp_path: Path) -> None:
    assert_one_line_error(tmp_path / "nowhere.yaml", r"nowhere.yaml: file not found")
    txt = write(tmp_path, "map.txt", "bounds: []")
    assert_one_line_error(txt, r"unknown map file extension '.txt' \(expected .yaml, .yml or .json\)")
    bad_json = write(tmp_path, "bad.json", '{"bounds": [[0, 1], [0, 1]],\n "obstacles": [}')
    assert_one_line_error(bad_json, r"JSON syntax error at line 2, column 16")
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00bounds")
    assert_one_line_error(binary, r"not a UTF-8 text file")
    (tmp_path / "dir.yaml").mkdir()
    assert_one_line_error(tmp_path / "dir.yaml", r"dir.yaml: not a file")
    tabs = write(tmp_path, "tabs.yaml", "bounds:\n\t- [0, 1]\n")
    message = assert_one_line_error(tabs, r"YAML syntax error at line 2, column 1")
    assert re.search(r"line 2, column 1: found character '\\t'", message)


def test_draw_map_script_reports_a_bad_map_in_one_line() -> None:
    proc = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "draw_map.py"), str(DATA / "bad_self_intersecting.yaml"), "--strict"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr and proc.stdout == ""
    assert lines[0].startswith("error: ")
    assert "bad_self_intersecting.yaml: obstacles[1]: polygon is self-intersecting" in lines[0]
