"""The compiled decomposition kernels against independent numpy/scipy references (property tests), and the
graph build's single all-pairs search and pair memo against a fresh build."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path
from scipy.spatial import ConvexHull

from ellipsoid_map.connectivity import free_raster
from ellipsoid_map.curve_kernel import curve_speeds
from ellipsoid_map.decomposition import decompose
from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.graph import build_graph
from ellipsoid_map.iris import ObstacleSet, _closest_point_hull, separating_hyperplanes
from ellipsoid_map.iris_kernel import min_norm_point, pull_toward_seed, seed_level
from ellipsoid_map.map_loading import load_map
from ellipsoid_map.mvie_kernel import _cholesky, _min_eig_sym3, _spd_solve

seeds = st.integers(0, 2**31 - 1)


def _spd(rng: np.random.Generator, dim: int, spread: float = 1.0) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(dim, dim)))
    return q @ np.diag(np.exp(rng.uniform(-spread, spread, dim))) @ q.T


@settings(max_examples=60, deadline=None)
@given(seed=seeds, dim=st.sampled_from([2, 3]), count=st.integers(1, 12), offset=st.floats(0.0, 5.0))
def test_min_norm_point_matches_nnls(seed: int, dim: int, count: int, offset: float) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(count, dim)) + offset * rng.normal(size=dim)
    if count > 2 and seed % 3 == 0:
        pts[:, -1] = pts[0, -1]  # coplanar points: a flat piece
    point, ok = min_norm_point(pts)
    _, dist = _closest_point_hull(pts)
    assert ok
    assert abs(np.linalg.norm(point) - dist) <= 1e-8 * max(1.0, dist)
    # optimality: no vertex lies below the supporting plane through the point
    assert (pts @ point).min() >= point @ point - 1e-9 * max(1.0, float((pts**2).sum(axis=1).max()))


@settings(max_examples=40, deadline=None)
@given(seed=seeds, dim=st.sampled_from([2, 3]), count=st.integers(1, 6))
def test_separating_planes_cut_every_obstacle_off_and_keep_the_ellipsoid(seed: int, dim: int, count: int) -> None:
    rng = np.random.default_rng(seed)
    ell = Ellipsoid(rng.normal(size=dim) * 0.1, np.linalg.inv(_spd(rng, dim, 0.5)) * 4.0)
    pieces = []
    for _ in range(count):  # convex pieces (hulls of few points) around a point well outside the ellipsoid
        direction = rng.normal(size=dim)
        centre = ell.center + direction / np.linalg.norm(direction) * rng.uniform(3.0, 6.0)
        piece = centre + 0.3 * rng.normal(size=(dim + 2, dim))
        if dim == 2:  # a convex polygon: its hull's vertices in order
            piece = piece[ConvexHull(piece).vertices]
        if ell.level(piece).min() > 1.0:
            pieces.append(piece)
    if not pieces:
        return
    a, b = separating_hyperplanes(ell, ObstacleSet.from_pieces(pieces))
    directions = rng.normal(size=(50, dim))
    surface = ell.center + (directions / np.linalg.norm(directions, axis=1, keepdims=True)) @ ell.affine_matrix()
    assert np.all(a @ ell.center < b)
    assert np.all(surface @ a.T <= b + 1e-9)  # the ellipsoid lies inside every plane
    for piece in pieces:  # each piece entirely beyond at least one plane
        assert np.any(np.all(piece @ a.T >= b - 1e-9, axis=0))


@settings(max_examples=30, deadline=None)
@given(seed=seeds, dim=st.sampled_from([2, 3]))
def test_curve_speeds_match_the_linear_solves(seed: int, dim: int) -> None:
    rng = np.random.default_rng(seed)
    n, q = 4, 9
    a_m = np.stack([_spd(rng, dim, 2.0) for _ in range(n)])
    b_m = np.stack([_spd(rng, dim, 2.0) for _ in range(n)])
    a_c, b_c = rng.normal(size=(n, dim)), rng.normal(size=(n, dim))
    aa, bb = np.einsum("nij,nj->ni", a_m, a_c), np.einsum("nij,nj->ni", b_m, b_c)
    lam = rng.uniform(0.0, 1.0, size=(n, q))
    got = curve_speeds(a_m, b_m, aa, bb, lam)
    for k in range(n):
        for j in range(q):
            e = lam[k, j] * a_m[k] + (1 - lam[k, j]) * b_m[k]
            m = np.linalg.solve(e, lam[k, j] * aa[k] + (1 - lam[k, j]) * bb[k])
            v = np.linalg.solve(e, (aa[k] - bb[k]) - (a_m[k] - b_m[k]) @ m)
            assert abs(got[k, j] - np.linalg.norm(v)) <= 1e-9 * max(1.0, np.linalg.norm(v))


@settings(max_examples=40, deadline=None)
@given(seed=seeds, size=st.integers(2, 9))
def test_cholesky_solve_and_3x3_eigenvalue_match_numpy(seed: int, size: int) -> None:
    rng = np.random.default_rng(seed)
    mat = _spd(rng, size, 3.0)
    rhs = rng.normal(size=size)
    low, out = np.zeros((size, size)), np.zeros(size)
    assert _cholesky(mat, low)
    _spd_solve(mat, rhs, low, np.zeros(size), out)
    np.testing.assert_allclose(out, np.linalg.solve(mat, rhs), rtol=1e-8, atol=1e-10)
    assert not _cholesky(-mat, np.zeros((size, size)))
    w = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-3, 3)
    assert abs(_min_eig_sym3(w) - np.linalg.eigvalsh(0.5 * (w + w.T)).min()) <= 1e-10 * max(1.0, np.abs(w).max())


@settings(max_examples=30, deadline=None)
@given(seed=seeds, dim=st.sampled_from([2, 3]), level=st.floats(0.2, 1.0))
def test_pull_toward_seed_ends_at_the_level_and_stays_between(seed: int, dim: int, level: float) -> None:
    rng = np.random.default_rng(seed)
    s = rng.normal(size=dim)
    c0, d0 = 0.1 * np.eye(dim), s.copy()  # the starting ball at the seed
    c1, d1 = _spd(rng, dim), s + rng.normal(size=dim) * 3.0
    c, d = pull_toward_seed(c1, d1, c0, d0, s, level)
    assert seed_level(c, d, s) <= min(level, 1.0 - 1e-9) + 1e-12
    t = (d - d0) @ (d1 - d0) / max((d1 - d0) @ (d1 - d0), 1e-300)
    np.testing.assert_allclose(c, t * c1 + (1 - t) * c0, atol=1e-9)


def test_cells_in_matches_the_grid_reference() -> None:
    m = load_map("jagged")
    raster = free_raster(m)
    rng = np.random.default_rng(3)
    for _ in range(20):
        ell = Ellipsoid(rng.uniform(m.bounds[:, 0], m.bounds[:, 1]), np.linalg.inv(_spd(rng, 2, 1.0)))
        for level in (0.994, 1.0):
            got = raster.cells_in(ell, level)
            want = np.flatnonzero(ell.level(raster.centers) <= level)
            np.testing.assert_array_equal(np.sort(got), want)
            assert np.all(np.diff(got) > 0)  # row-major order


def test_build_graph_memo_and_single_search_agree_with_a_fresh_build() -> None:
    m = load_map("spiral")
    ells = decompose(m)
    memo: dict = {}
    first = build_graph(ells[:60], warn=False, memo=memo)
    grown = build_graph(ells, warn=False, memo=memo)
    fresh = build_graph(ells, warn=False)
    assert len(memo) >= len(fresh.edges)
    assert [(e.i, e.j, e.weight) for e in grown.edges] == [(e.i, e.j, e.weight) for e in fresh.edges]
    assert grown.unusable_edges == fresh.unusable_edges and first.size == 60
    # distances are those of a Dijkstra on the metric graph itself, and paths follow edges with those lengths
    n = len(ells)
    w = csr_matrix(([e.weight for e in fresh.edges], ([e.i for e in fresh.edges], [e.j for e in fresh.edges])), (n, n))
    np.testing.assert_allclose(fresh.dist, shortest_path(w, method="D", directed=False), rtol=1e-12, atol=1e-12)
    path = fresh.path(0, n - 1)
    length = sum(fresh._edge_index[(min(i, j), max(i, j))].weight for i, j in zip(path, path[1:]))
    assert abs(length - fresh.dist[0, n - 1]) <= 1e-9 * max(1.0, length)


@settings(max_examples=30, deadline=None)
@given(seed=seeds)
def test_closest_hulls_certify_box_faces_without_the_nnls_fallback(seed: int) -> None:
    """Boxes (coplanar vertex quadruples) from random centres and metrics: Wolfe's algorithm with the
    in-place elimination certifies every piece and agrees with NNLS."""
    from ellipsoid_map.iris_kernel import closest_hulls

    rng = np.random.default_rng(seed)
    obstacles = ObstacleSet.from_pieces(load_map("box3d").convex_obstacles)
    centre = rng.uniform(0.0, 10.0, size=3)
    c_inv = np.linalg.inv(_spd(rng, 3, 1.0))
    points, dists, ok = closest_hulls(c_inv, centre, obstacles.vertices, obstacles.offsets, obstacles.counts)
    for k, piece in enumerate(obstacles.pieces):
        _, dist = _closest_point_hull((piece - centre) @ c_inv.T)
        if dist > 1e-6:  # outside the piece: a certified closest point
            assert ok[k]
            assert abs(dists[k] - dist) <= 1e-7 * max(1.0, dist)
