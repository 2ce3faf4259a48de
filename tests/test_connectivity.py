"""One graph component per free region, MPC-usable edges, coverage: shipped maps and fuzzed maps.

Hypothesis draws random occupancy grids (noise, blobs, mazes, a small arena in
unknown space) and random messy polygon maps; each is loaded, decomposed,
bridged and planned on.  Invariants: only the documented error for a map
without usable free space; no ellipsoid reaches into an obstacle; every edge
overlaps at the MPC level; graph components = free regions; two points of one
region have a plan.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ellipsoid_map.connectivity import MIN_PASSAGE_WIDTH_M, free_raster
from ellipsoid_map.ellipsoid import covered
from ellipsoid_map.errors import DecompositionError, MapFileError
from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.map_loading import load_map
from ellipsoid_map.mpc_levels import MPC_EDGE_LEVEL
from ellipsoid_map.synthetic_maps import FREE, OCCUPIED, UNKNOWN, maze, slam_arena, write_map_server

NO_FREE_SPACE = (r"no free space|no free lattice point|no ellipsoid could be made|no free region at least")


def check_invariants(fs: FreeSpace, rng: np.random.Generator) -> None:
    m, g, r = fs.obstacle_map, fs.graph, fs.report
    assert r is not None
    # no ellipsoid reaches into an obstacle: its boundary and centre are free
    t = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
    circle = np.stack([np.cos(t), np.sin(t)], axis=1) * (1.0 - 1e-7)
    for e in g.ellipsoids:
        pts = np.vstack([e.center, e.center + circle @ e.affine_matrix().T])
        assert not m.in_obstacle(pts, tol=1e-6).any(), f"ellipsoid at {e.center} overlaps an obstacle"
    # every edge survives the MPC tightening
    for edge in g.edges:
        for k in (edge.i, edge.j):
            assert g.ellipsoids[k].level(edge.point[None])[0] <= MPC_EDGE_LEVEL * (1 + 1e-7)
    assert r.graph_components == r.free_components == len(g.components()), r
    # two random points of one component have a plan whose waypoints are covered
    comp = max(g.components(), key=len)
    a, b = rng.choice(comp, 2, replace=True)
    plan = fs.planner.plan(g.ellipsoids[a].center, g.ellipsoids[b].center)
    assert covered(g.ellipsoids, plan.waypoints, tol=1e-6).all()


def build_or_documented_error(path: Path) -> FreeSpace | None:
    try:
        return build_free_space(load_map(path))
    except (MapFileError, DecompositionError) as exc:
        assert re.search(NO_FREE_SPACE, str(exc)), str(exc)
        return None


# --------------------------------------------------------------------------- shipped and generated maps


@pytest.mark.parametrize("name", ["jagged", "spiral", "depot"])
def test_shipped_maps_have_one_component_per_free_region(name: str) -> None:
    fs = build_free_space(load_map(name))
    check_invariants(fs, np.random.default_rng(0))
    samples = fs.obstacle_map.sample_free(np.random.default_rng(1), 4000)
    assert covered(fs.ellipsoids, samples).mean() >= 0.90


@pytest.mark.parametrize("kind", ["arena", "maze"])
def test_generated_maps_connect_and_cover(tmp_path: Path, kind: str) -> None:
    path = slam_arena(tmp_path / "a.yaml", seed=1) if kind == "arena" else maze(tmp_path / "m.yaml", seed=2)
    fs = build_free_space(load_map(path))
    check_invariants(fs, np.random.default_rng(2))
    assert fs.report.free_components == 1
    samples = fs.obstacle_map.sample_free(np.random.default_rng(1), 4000)
    assert covered(fs.ellipsoids, samples).mean() >= 0.90


def test_two_rooms_are_two_regions_and_a_narrow_slit_does_not_join_them(tmp_path: Path) -> None:
    img = np.full((80, 120), OCCUPIED, dtype=np.uint8)
    img[10:70, 10:55] = FREE
    img[10:70, 65:110] = FREE
    img[38:42, 55:65] = FREE  # a 0.2 m slit (< MIN_PASSAGE_WIDTH_M) between the rooms
    path = write_map_server(tmp_path / "rooms.yaml", img, 0.05, (0.0, 0.0))
    fs = build_free_space(load_map(path, grid_block_m=0))
    assert MIN_PASSAGE_WIDTH_M > 0.2
    raster = free_raster(fs.obstacle_map)
    assert raster.regions == 2
    assert fs.report.free_components == len(fs.graph.components()) == 2


def test_separate_ellipsoids_touching_unusably_are_bridged(tmp_path: Path) -> None:
    """An open room: whatever the lattice gives, bridging leaves one component with usable edges."""
    img = np.full((60, 200), FREE, dtype=np.uint8)
    img[:, :2] = img[:, -2:] = img[:2, :] = img[-2:, :] = OCCUPIED
    img[25:35, 40:160:20] = OCCUPIED  # a row of posts
    path = write_map_server(tmp_path / "posts.yaml", img, 0.05, (0.0, 0.0))
    fs = build_free_space(load_map(path, grid_block_m=0))
    check_invariants(fs, np.random.default_rng(3))


# --------------------------------------------------------------------------- fuzzing


@st.composite
def occupancy_grids(draw) -> tuple[str, int, np.ndarray]:  # type: ignore[no-untyped-def]
    kind = draw(st.sampled_from(["noise", "blobs", "maze", "arena"]))
    seed = draw(st.integers(0, 10_000))
    rng = np.random.default_rng(seed)
    if kind in ("maze", "arena"):
        return kind, seed, np.empty(0)
    h, w = draw(st.integers(40, 90)), draw(st.integers(40, 90))
    img = np.full((h, w), FREE, dtype=np.uint8)
    if kind == "noise":
        p = draw(st.floats(0.0, 0.08))
        img[rng.random((h, w)) < p] = rng.choice([OCCUPIED, UNKNOWN])
    else:
        for _ in range(draw(st.integers(1, 8))):
            r, c, s = rng.integers(0, h), rng.integers(0, w), rng.integers(2, 14)
            img[max(0, r - s):r + s, max(0, c - s):c + s] = OCCUPIED
    return kind, seed, img


@given(occupancy_grids())
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_fuzzed_grids_decompose_connect_and_plan(tmp_path: Path, grid) -> None:
    kind, seed, img = grid
    path = tmp_path / f"{kind}.yaml"
    if kind == "maze":
        maze(path, seed=seed, cells=3)
    elif kind == "arena":
        slam_arena(path, seed=seed, image_m=8.0, arena_m=3.5, pillars=3)
    else:
        write_map_server(path, img, 0.05, (-1.0, -2.0))
    fs = build_or_documented_error(path)
    if fs is not None:
        check_invariants(fs, np.random.default_rng(seed))


@st.composite
def messy_polygon_maps(draw) -> str:  # type: ignore[no-untyped-def]
    rings = []
    for _ in range(draw(st.integers(1, 4))):
        cx, cy = draw(st.floats(1.5, 8.5)), draw(st.floats(1.5, 8.5))
        n = draw(st.integers(3, 9))
        ring = []
        for _ in range(n):
            ang, rad = draw(st.floats(0, 2 * math.pi)), draw(st.floats(0.0, 1.5))
            ring.append([round(cx + rad * math.cos(ang), 6), round(cy + rad * math.sin(ang), 6)])
            if draw(st.booleans()):
                ring.append(list(ring[-1]))
        rings.append(ring)
    return "bounds: [[0, 10], [0, 10]]\nobstacles:\n" + "".join(f"  - {r}\n" for r in rings)


@given(messy_polygon_maps())
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_fuzzed_messy_polygon_maps_decompose_connect_and_plan(tmp_path: Path, text: str) -> None:
    path = tmp_path / "poly.yaml"
    path.write_text(text)
    fs = build_or_documented_error(path)
    if fs is not None:
        check_invariants(fs, np.random.default_rng(len(text)))


@pytest.mark.slow
@given(st.one_of(occupancy_grids().map(lambda g: ("grid", g)), messy_polygon_maps().map(lambda t: ("poly", t))))
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_fuzzed_maps_at_length(tmp_path: Path, case) -> None:
    kind, value = case
    if kind == "grid":
        test_fuzzed_grids_decompose_connect_and_plan.hypothesis.inner_test(tmp_path, value)
    else:
        test_fuzzed_messy_polygon_maps_decompose_connect_and_plan.hypothesis.inner_test(tmp_path, value)
