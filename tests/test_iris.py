"""IRIS core: MVIE against an independent solver, and inflation properties on random maps."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.decomposition import (
    SEED_RULE,
    DecompositionOptions,
    auto_spacing,
    decompose,
    free_lattice_points,
)
from ellipsoid_map.ellipsoid import Ellipsoid, covered
from ellipsoid_map.errors import DecompositionError
from ellipsoid_map.iris import (
    MVIE_SCHEDULE,
    IrisOptions,
    _mvie,
    hold_seed,
    inflate_ellipsoid,
    max_volume_inscribed_ellipsoid,
)
from ellipsoid_map.mvie_kernel import mvie_affine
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


# ------------------------------------------------------------- seed rules (IrisOptions.seed_rule)

BOX3 = np.array([[0.0, 10.0]] * 3)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), count=st.integers(1, 6))
def test_polytope_rule_region_and_its_held_copy_are_free_and_hold_the_seed(seed: int, count: int) -> None:
    obstacle_map = random_box_map(seed, 3, count)
    rng = np.random.default_rng(seed)
    pieces = obstacle_map.convex_obstacles
    point = obstacle_map.sample_free(rng, 1)[0]
    region = inflate_ellipsoid(point, pieces, obstacle_map.bounds, IrisOptions(seed_rule="polytope"))
    assert np.all(region.a_matrix @ point < region.b_vector)  # IRIS's rule: the polytope holds the seed
    inside = region.ellipsoid if region.held is None else region.held
    assert inside.contains(point[None])[0]
    assert np.all(boundary_samples(region.ellipsoid) @ region.a_matrix.T <= region.b_vector + 1e-6)
    for e in [region.ellipsoid] + ([] if region.held is None else [region.held]):  # held: an earlier round's
        pts = boundary_samples(e)
        assert not obstacle_map.in_obstacle(pts, tol=1e-6).any() and obstacle_map.in_bounds(pts * (1 - 1e-9)).all()
    for piece in pieces:  # the polytope excludes every obstacle: some plane has the whole piece beyond it
        assert np.any(np.all(piece @ region.a_matrix.T >= region.b_vector - 1e-6, axis=0))


def test_hold_seed_pulls_an_ellipsoid_onto_the_seed_inside_the_polytope() -> None:
    a, b = np.vstack([np.eye(3), -np.eye(3)]), np.array([4.0, 1.0, 1.0, 4.0, 1.0, 1.0])  # [-4, 4] x [-1, 1]^2
    c, d = np.diag([1.0, 0.5, 0.5]), np.array([2.5, 0.0, 0.0])  # misses the seed at the origin
    seed = np.zeros(3)
    c_h, d_h = hold_seed(c, d, seed, a, b)
    held = Ellipsoid.from_affine(c_h, d_h)
    assert held.contains(seed[None])[0] and not Ellipsoid.from_affine(c, d).contains(seed[None])[0]
    assert np.all(boundary_samples(held) @ a.T <= b + 1e-9)
    assert held.volume() > 0.3 * Ellipsoid.from_affine(c, d).volume()  # it moved, it did not collapse


def test_seed_rule_defaults_and_bad_rule() -> None:
    assert SEED_RULE == {2: "hold", 3: "polytope"} and IrisOptions().seed_rule == "hold"
    with pytest.raises(DecompositionError, match="unknown seed_rule 'nearest'"):
        inflate_ellipsoid(np.full(3, 5.0), [], BOX3, IrisOptions(seed_rule="nearest"))


def test_3d_decomposition_is_deterministic_and_beats_the_hold_rule_on_box3d() -> None:
    from ellipsoid_map.map_loading import load_map

    m = load_map("box3d")
    first, second = decompose(m), decompose(m)
    assert [(e.center.tobytes(), e.shape.tobytes()) for e in first] == [
        (e.center.tobytes(), e.shape.tobytes()) for e in second]
    assert covered(first, free_lattice_points(m, auto_spacing(m))).all()
    held = decompose(m, options=DecompositionOptions(spacing_m=auto_spacing(m), iris=IrisOptions(seed_rule="hold")))
    pts = m.sample_free(np.random.default_rng(12345), 5000)
    assert covered(first, pts).mean() > covered(held, pts).mean()


def test_mvie_3d_schedule_matches_the_2d_schedule() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        a, b = random_polytope(rng, 3, 12)
        c0, d0 = 1e-3 * np.eye(3), np.zeros(3)
        fast = _mvie(a, b, c0, d0)
        slow = mvie_affine(a, b, c0, d0, 1e-6, *MVIE_SCHEDULE[2])
        assert np.log(np.linalg.det(fast[0])) == pytest.approx(np.log(np.linalg.det(slow[0])), abs=1e-6)


def test_mvie_3d_retries_from_the_path_start_after_a_singular_newton_system(monkeypatch: pytest.MonkeyPatch) -> None:
    from ellipsoid_map import iris

    calls = []

    def flaky(a, b, c0, d0, gap, t0, growth):  # type: ignore[no-untyped-def]
        calls.append(t0)
        if t0 > 1.0:
            raise np.linalg.LinAlgError("Matrix is singular to machine precision.")
        return mvie_affine(a, b, c0, d0, gap, t0, growth)

    monkeypatch.setattr(iris, "mvie_affine", flaky)
    a, b = np.vstack([np.eye(3), -np.eye(3)]), np.ones(6)
    c, d = iris._mvie(a, b, 0.1 * np.eye(3), np.zeros(3))
    assert calls == [MVIE_SCHEDULE[3][0], 1.0]
    assert np.allclose(c, np.eye(3), atol=1e-4) and np.allclose(d, 0.0, atol=1e-6)
