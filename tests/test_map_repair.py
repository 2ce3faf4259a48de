"""Loading what people actually have: messy polygons repaired, SLAM grids cropped, degenerate pieces,
seed failures retried or skipped, the adaptive lattice spacing."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ellipsoid_map import decomposition
from ellipsoid_map.decomposition import AUTO_SPACING_RANGE, auto_spacing, decompose
from ellipsoid_map.errors import DecompositionError, MapFileError
from ellipsoid_map.iris import ObstacleSet, _closest_points_2d, inflate_ellipsoid
from ellipsoid_map.map_loading import MIN_PIECE_AREA, load_map
from ellipsoid_map.obstacle_map import ObstacleMap
from ellipsoid_map.synthetic_maps import slam_arena

DATA = Path(__file__).resolve().parent / "data" / "maps"
HEAD = "bounds: [[0, 10], [0, 10]]\nobstacles:\n"


def polygon_map(tmp_path: Path, rings: list[list[list[float]]], name: str = "messy.yaml") -> Path:
    path = tmp_path / name
    path.write_text(HEAD + "".join(f"  - {ring}\n" for ring in rings))
    return path


def assert_solid_pieces(m: ObstacleMap) -> None:
    for piece in m.convex_obstacles:
        assert len(np.unique(piece, axis=0)) >= m.dim + 1, piece
        assert shapely.Polygon(piece).area > MIN_PIECE_AREA


def test_bow_tie_is_repaired_by_the_even_odd_rule_with_one_warning(tmp_path: Path, caplog) -> None:
    path = polygon_map(tmp_path, [[[1, 1], [2, 1], [2, 2], [1, 2]], [[4, 4], [6, 6], [6, 4], [4, 6]]])
    with caplog.at_level(logging.WARNING, "ellipsoid_map"):
        m = load_map(path)
    assert len(m.warnings) == 1 and "obstacles[1]" in m.warnings[0] and "even-odd" in m.warnings[0]
    assert [r.getMessage() for r in caplog.records if "obstacles[" in r.getMessage()] == list(m.warnings)
    union = shapely.union_all(list(m.obstacle_polygons))
    assert union.area == pytest.approx(1.0 + 2.0, rel=1e-9)  # the square + the two triangles of the bow-tie
    assert m.in_obstacle([[4.5, 5.0], [5.5, 5.0]]).all() and not m.in_obstacle([[5.0, 4.5]]).any()
    assert_solid_pieces(m)
    with pytest.raises(MapFileError, match=r"messy.yaml: obstacles\[1\]: polygon is self-intersecting"):
        load_map(path, strict=True)


def test_pentagram_keeps_its_points_and_loses_its_centre(tmp_path: Path) -> None:
    star = [[5 + 3 * math.cos(4 * math.pi * k / 5), 5 + 3 * math.sin(4 * math.pi * k / 5)] for k in range(5)]
    m = load_map(polygon_map(tmp_path, [star]))
    assert not m.in_obstacle([[5.0, 5.0]])[0]  # even-odd: the pentagon in the middle is outside
    assert m.in_obstacle([[5 + 2.5, 5.0]])[0]
    assert_solid_pieces(m)


def test_repeated_collinear_spike_and_degenerate_rings_load(tmp_path: Path) -> None:
    rings = [
        [[1, 1], [1, 1], [2, 1], [3, 1], [3, 1], [3, 3], [1, 3]],  # repeats + a collinear run
        [[5, 5], [7, 5], [7, 7], [7, 9], [7, 7], [5, 7]],  # a zero-area spike
        [[1, 6], [3, 8], [2, 7]],  # collinear: a segment wall
        [[8, 2], [8, 2], [8, 2]],  # a point
    ]
    m = load_map(polygon_map(tmp_path, rings))
    assert len(m.warnings) == 3  # the spike, the segment, the point
    assert m.in_obstacle([[2.0, 2.0], [6.0, 6.0]]).all()
    assert m.clearance([[2.0, 7.0]])[0] == 0.0  # the segment is still a (thin) wall
    assert m.clearance([[7.0, 8.5]])[0] > 0.0  # the spike is gone
    assert_solid_pieces(m)
    with pytest.raises(MapFileError, match=r"spike.yaml: obstacles\[0\]: polygon is self-intersecting"):
        load_map(polygon_map(tmp_path, rings[1:2], "spike.yaml"), strict=True)


def messy_rings() -> st.SearchStrategy[list[list[float]]]:
    """Random star polygons around a centre, then vertices duplicated, collinear points inserted, a sliver."""

    @st.composite
    def ring(draw) -> list[list[float]]:  # type: ignore[no-untyped-def]
        n = draw(st.integers(3, 12))
        cx, cy = draw(st.floats(3, 7)), draw(st.floats(3, 7))
        pts = []
        for _ in range(n):
            ang = draw(st.floats(0, 2 * math.pi))  # unsorted angles: self-crossings
            rad = draw(st.floats(0.0, 2.5))
            pts.append([cx + rad * math.cos(ang), cy + rad * math.sin(ang)])
        out: list[list[float]] = []
        for p in pts:
            out.append(p)
            if draw(st.booleans()):
                out.append(list(p))  # repeated vertex
            if draw(st.booleans()):
                q = out[-1]
                out.append([(q[0] + cx) / 2, (q[1] + cy) / 2])  # collinear-ish spike toward the centre
        if draw(st.booleans()):
            a = out[0]
            out.append([a[0] + 1e-9, a[1] + 1.0])  # near-degenerate sliver
            out.append([a[0], a[1] + 1.0])
        return [[min(max(x, 0.0), 10.0), min(max(y, 0.0), 10.0)] for x, y in out]

    return ring()


@given(st.lists(messy_rings(), min_size=1, max_size=3))
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_messy_polygons_load_into_solid_convex_pieces(tmp_path: Path, rings) -> None:
    path = polygon_map(tmp_path, rings)
    try:
        m = load_map(path)
    except MapFileError as exc:  # the only acceptable failure: nothing free is left
        assert "no free space" in str(exc)
        return
    assert_solid_pieces(m)
    for piece in m.convex_obstacles:  # convex, counter-clockwise
        d1 = np.roll(piece, -1, axis=0) - piece
        d2 = np.roll(d1, -1, axis=0)
        assert np.all(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] > -1e-9)
    # every input ring's interior (by the even-odd rule) is an obstacle
    for r in rings:
        fixed = shapely.make_valid(shapely.Polygon(r), method="linework") if len(r) >= 3 else shapely.Point()
        inner = shapely.get_parts(fixed.buffer(-1e-3)) if not fixed.is_empty else []
        for g in inner:
            if g.area > 1e-4:
                p = g.representative_point()
                assert m.in_obstacle([[p.x, p.y]])[0]


# --------------------------------------------------------------------------- map_server crop


def test_slam_map_is_cropped_to_its_explored_part(tmp_path: Path) -> None:
    path = slam_arena(tmp_path / "arena.yaml", seed=3)
    assert path.read_text().startswith("#") and "mode" not in path.read_text()
    cropped = load_map(path)
    whole = load_map(path, crop_margin_m=0)
    np.testing.assert_allclose(whole.bounds, [[-9.6, 9.6], [-9.6, 9.6]])
    span = cropped.bounds[:, 1] - cropped.bounds[:, 0]
    assert np.all(span < 8.0) and np.all(span > 5.0)  # ~4.7 m room + 1 m margin each side
    pts = cropped.sample_free(np.random.default_rng(0), 200)
    assert not whole.in_obstacle(pts).any()  # the crop keeps every free cell


def _shared_maps() -> Path:
    """../shared/maps of the clone, found the way the benchmarks find it (scripts/bench_support.py)."""
    import importlib
    import sys
    scripts = str(Path(__file__).resolve().parents[1] / "scripts")
    sys.path.insert(0, scripts)
    try:
        return importlib.import_module("bench_support").SHARED_MAPS
    finally:
        sys.path.remove(scripts)


@pytest.mark.parametrize("name", ["warehouse", "depot"])
def test_shared_nav2_maps_load(name: str) -> None:
    path = _shared_maps() / f"{name}.yaml"
    if not path.exists():
        pytest.skip(f"shared map {path} not present")
    m = load_map(path)
    assert m.dim == 2 and len(m.convex_obstacles) > 10


# --------------------------------------------------------------------------- degenerate obstacles


def test_point_and_segment_obstacles_have_no_inside() -> None:
    point = np.array([[1.0, 0.0]])
    segment = np.array([[2.0, -1.0], [2.0, 1.0]])
    collinear = np.array([[-3.0, 0.0], [-2.0, 0.0]])  # the origin lies on its line, outside it
    obstacles = ObstacleSet.from_pieces([point, segment, collinear])
    pts, dists = _closest_points_2d(obstacles.vertices, obstacles.seg_ends, obstacles)
    np.testing.assert_allclose(dists, [1.0, 2.0, 2.0])
    np.testing.assert_allclose(pts, [[1.0, 0.0], [2.0, 0.0], [-2.0, 0.0]])
    region = inflate_ellipsoid([0.0, 0.0], obstacles, np.array([[-5.0, 5.0], [-5.0, 5.0]]))
    assert region.ellipsoid.level(np.vstack([point, segment, collinear])).min() >= 1.0 - 1e-7


# --------------------------------------------------------------------------- seeds never abort


def test_a_failing_seed_is_retried_then_skipped(monkeypatch, caplog) -> None:
    m = load_map("spiral")
    real = decomposition.inflate_ellipsoid
    calls: dict[tuple, int] = {}

    def flaky(seed, obstacles, bounds, options):  # type: ignore[no-untyped-def]
        key = tuple(np.round(seed, 1))
        calls[key] = calls.get(key, 0) + 1
        if len(calls) == 1:
            raise DecompositionError("ellipsoid overlaps an obstacle while inflating (numerical failure)")
        if len(calls) == 3 and calls[key] == 1:
            raise DecompositionError("transient")
        return real(seed, obstacles, bounds, options)

    monkeypatch.setattr(decomposition, "inflate_ellipsoid", flaky)
    with caplog.at_level(logging.WARNING, "ellipsoid_map"):
        ells = decompose(m, 2.0)
    skipped = [r.getMessage() for r in caplog.records if "skipped after" in r.getMessage()]
    assert len(skipped) == 1 and "seed [" in skipped[0]
    assert len(ells) > 10


def test_decompose_raises_only_when_no_ellipsoid_at_all(monkeypatch) -> None:
    def broken(*_a, **_k):  # type: ignore[no-untyped-def]
        raise DecompositionError("numerical failure")

    monkeypatch.setattr(decomposition, "inflate_ellipsoid", broken)
    with pytest.raises(DecompositionError, match=r"map 'jagged': no ellipsoid could be made from \d+ free seeds"):
        decompose(load_map("jagged"), 3.0)


# --------------------------------------------------------------------------- adaptive spacing


def box_map(size: float) -> ObstacleMap:
    return ObstacleMap("box", np.array([[0.0, size], [0.0, size]]), ())


def test_auto_spacing_adapts_and_is_clipped() -> None:
    lo, hi = AUTO_SPACING_RANGE[2]
    assert auto_spacing(box_map(5.0)) == pytest.approx(lo)  # a 5 m arena gets the finest lattice
    assert auto_spacing(box_map(50.0)) == pytest.approx(hi)  # a 50 m warehouse the coarsest
    mid = auto_spacing(box_map(12.0))
    assert lo < mid < hi and mid == pytest.approx(12.0 / 20.0)
    n_arena = len(decomposition.free_lattice_points(box_map(5.0), auto_spacing(box_map(5.0))))
    n_big = len(decomposition.free_lattice_points(box_map(50.0), auto_spacing(box_map(50.0))))
    assert n_arena >= 300 and n_big <= 2500


def test_explicit_spacing_wins() -> None:
    m = load_map("spiral")
    assert len(decompose(m, 3.0)) < len(decompose(m))


def test_a_nearly_flat_polyhedron_is_a_one_line_error(tmp_path: Path) -> None:
    path = tmp_path / "flat.yaml"
    path.write_text("bounds: [[0, 1], [0, 1], [0, 1]]\nobstacles:\n"
                    "  - [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, 1.0e-7]]\n")
    with pytest.raises(MapFileError, match=r"flat.yaml: obstacles\[0\]: polyhedron is flat \(volume"):
        load_map(path)
