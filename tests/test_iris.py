"""IRIS core: MVIE against an independent solver, and inflation properties on random maps."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.decomposition import decompose, free_lattice_points
from ellipsoid_map.ellipsoid import Ellipsoid, covered
from ellipsoid_map.errors import DecompositionError
from ellipsoid_map.iris import inflate_ellipsoid, max_volume_inscribed_ellipsoid
from ellipsoid_map.obstacle_map import ObstacleMap


def cvxpy_log_volume(a: np.ndarray, b: np.ndarray) -> float:
    dim = a.shape[1]
    c = cp.Variable((dim, dim), PSD=True)
    d = cp.Variable(dim)
    problem = cp.Problem(cp.Maximize(cp.log_det(c)), [cp.norm(c @ a[i]) + a[i] @ d <= b[i] for i in range(len(b))])
    problem.solve(solver=cp.CLARABEL)
    unit = np.log(np.pi if dim == 2 else 4.0 / 3.0 * np.pi)
    return float(unit + problem.value)


def random_polytope(rng: np.random.Generator, dim: int, faces: int) -> tuple[np.ndarray, np.ndarray]:
    a = rng.normal(size=(faces, dim))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = rng.uniform(0.3, 2.0, size=faces)
    box = np.vstack([np.eye(dim), -np.eye(dim)])
    return np.vstack([a, box]), np.concatenate([b, rng.uniform(1.0, 4.0, size=2 * dim)])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), dim=st.sampled_from([2, 3]), faces=st.integers(1, 20))
def test_mvie_matches_independent_solver(seed: int, dim: int, faces: int) -> None:
    a, b = random_polytope(np.random.default_rng(seed), dim, faces)
    ours = max_volume_inscribed_ellipsoid(a, b)
    assert abs(ours.log_volume() - cvxpy_log_volume(a, b)) < 1e-4
    # and it is inscribed: every boundary direction satisfies every face
    c = ours.affine_matrix()
    assert np.all(np.linalg.norm(a @ c, axis=1) + a @ ours.center <= b + 1e-9)


def test_mvie_of_a_box_is_the_inscribed_ball_scaled() -> None:
    a = np.vstack([np.eye(2), -np.eye(2)])
    b = np.array([2.0, 1.0, 2.0, 1.0])  # box [-2, 2] x [-1, 1]
    e = max_volume_inscribed_ellipsoid(a, b)
    semi, _ = e.principal_axes()
    np.testing.assert_allclose(np.sort(semi), [1.0, 2.0], atol=1e-5)
    np.testing.assert_allclose(e.center, [0.0, 0.0], atol=1e-5)


def test_mvie_rejects_an_empty_polytope() -> None:
    a = np.array([[1.0, 0.0], [-1.0, 0.0]])
    with pytest.raises(DecompositionError, match="empty"):
        max_volume_inscribed_ellipsoid(a, np.array([-1.0, -1.0]))


def random_box_map(seed: int, dim: int, count: int) -> ObstacleMap:
    rng = np.random.default_rng(seed)
    size = 8.0
    pieces = []
    for _ in range(count):
        center = rng.uniform(-size + 1, size - 1, dim)
        half = rng.uniform(0.2, 1.5, dim)
        corners = np.array(np.meshgrid(*[[-1, 1]] * dim, indexing="ij")).reshape(dim, -1).T
        if dim == 2:
            corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
            ang = rng.uniform(0, np.pi)
            rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
            pieces.append((corners * half) @ rot.T + center)
        else:
            pieces.append(corners * half + center)
    return ObstacleMap(f"random{seed}", [[-size, size]] * dim, pieces)


def boundary_samples(e: Ellipsoid, count: int = 400) -> np.ndarray:
    rng = np.random.default_rng(0)
    u = rng.normal(size=(count, e.dim))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u @ e.affine_matrix().T + e.center


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10_000), count=st.integers(1, 12))
def test_decomposition_is_obstacle_free_and_covers_the_lattice_2d(seed: int, count: int) -> None:
    obstacle_map = random_box_map(seed, 2, count)
    ellipsoids = decompose(obstacle_map, spacing=1.5)
    for e in ellipsoids:
        pts = np.vstack([boundary_samples(e), e.center[None]])
        assert not obstacle_map.in_obstacle(pts, tol=1e-7).any()
        assert obstacle_map.in_bounds(pts[:, :] * (1 - 1e-9)).all()
    seeds = free_lattice_points(obstacle_map, 1.5)
    assert covered(ellipsoids, seeds).all()


@settings(max_examples=3, deadline=None)
@given(seed=st.integers(0, 10_000), count=st.integers(1, 5))
def test_decomposition_is_obstacle_free_and_covers_the_lattice_3d(seed: int, count: int) -> None:
    obstacle_map = random_box_map(seed, 3, count)
    ellipsoids = decompose(obstacle_map, spacing=4.0)
    for e in ellipsoids:
        assert not obstacle_map.in_obstacle(boundary_samples(e), tol=1e-6).any()
    assert covered(ellipsoids, free_lattice_points(obstacle_map, 4.0)).all()


def test_seed_stays_inside_its_region_next_to_a_wall() -> None:
    wall = [np.array([[0.05, -5.0], [1.0, -5.0], [1.0, 5.0], [0.05, 5.0]])]
    seed = np.array([0.0, 0.0])
    region = inflate_ellipsoid(seed, wall, np.array([[-5.0, 5.0], [-5.0, 5.0]]))
    assert region.ellipsoid.contains(seed[None])[0]
    assert np.all(region.a_matrix @ seed <= region.b_vector)
    assert region.ellipsoid.volume() > 0.5  # it grows along the wall, not a speck


def test_seed_inside_an_obstacle_is_an_error() -> None:
    box = [np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])]
    with pytest.raises(DecompositionError, match="inside an obstacle"):
        inflate_ellipsoid(np.zeros(2), box, np.array([[-5.0, 5.0], [-5.0, 5.0]]))
