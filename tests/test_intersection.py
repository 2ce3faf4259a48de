"""Bisection intersection vs the exact Perram-Wertheim test; arc-length accuracy."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import special_ortho_group

from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.intersection import (
    arc_length,
    arc_length_many,
    contact_function_max_many,
    intersect,
    intersect_many,
    m_lambda,
    m_lambda_batch,
)


def random_ellipsoid(rng: np.random.Generator, dim: int, spread: float = 3.0) -> Ellipsoid:
    rot = special_ortho_group.rvs(dim, random_state=rng) if dim > 1 else np.eye(1)
    semi = rng.uniform(0.1, 2.5, size=dim) * rng.choice([1.0, 0.05, 5.0], p=[0.8, 0.1, 0.1])
    return Ellipsoid.from_axes(rng.uniform(-spread, spread, size=dim), semi, rot)


def moved_to_contact(pairs: list[tuple[Ellipsoid, Ellipsoid]], factors: np.ndarray) -> list[tuple[Ellipsoid, Ellipsoid]]:
    """Each b slid along the centre line (vectorised bisection) until max F = factor (1 = tangent)."""
    direction = np.stack([b.center - a.center for a, b in pairs])
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    lo, hi = np.zeros(len(pairs)), np.full(len(pairs), 60.0)

    def moved(dist: np.ndarray) -> list[tuple[Ellipsoid, Ellipsoid]]:
        return [(a, Ellipsoid(a.center + t * u, b.shape)) for (a, b), t, u in zip(pairs, dist, direction)]

    for _ in range(80):
        mid = 0.5 * (lo + hi)
        below = contact_function_max_many(moved(mid)) < factors
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return moved(lo)


def check_pairs(pairs: list[tuple[Ellipsoid, Ellipsoid]], margin: float) -> None:
    exact = contact_function_max_many(pairs)
    results = intersect_many(pairs)
    for (a, b), f, r in zip(pairs, exact, results):
        if r.intersects:  # a returned point must be in both
            assert a.level(r.point[None])[0] <= 1 + 1e-8 and b.level(r.point[None])[0] <= 1 + 1e-8
        if f <= 1.0 - margin:
            assert r.intersects, f"missed an edge (max F = {f})"
        elif f >= 1.0 + margin:
            assert not r.intersects, f"false edge (max F = {f})"
            # the certificate is on the curve and in neither ellipsoid
            assert a.level(r.point[None])[0] > 1 - 1e-9 or b.level(r.point[None])[0] > 1 - 1e-9


def test_thousands_of_random_pairs_agree_with_the_exact_test() -> None:
    rng = np.random.default_rng(7)
    for dim in (2, 3):
        pairs = [(random_ellipsoid(rng, dim), random_ellipsoid(rng, dim)) for _ in range(2500)]
        check_pairs(pairs, margin=1e-9)


def test_near_tangent_pairs_agree_with_the_exact_test() -> None:
    rng = np.random.default_rng(11)
    for dim in (2, 3):
        pairs = [(random_ellipsoid(rng, dim), random_ellipsoid(rng, dim)) for _ in range(400)]
        signs = np.where(np.arange(400) % 2, 1.0, -1.0)
        factors = 1.0 + signs * 10.0 ** rng.uniform(-6, -2, size=400)
        check_pairs(moved_to_contact(pairs, factors), margin=1e-7)


def test_identical_and_nested_ellipsoids_intersect() -> None:
    a = Ellipsoid.from_axes([0.0, 0.0], [2.0, 1.0])
    inner = Ellipsoid.from_axes([0.3, 0.1], [0.2, 0.1])
    assert intersect(a, a).intersects
    assert intersect(a, inner).intersects and intersect(inner, a).intersects


def test_curve_end_points_are_the_centres() -> None:
    a = Ellipsoid.from_axes([1.0, 2.0], [1.0, 3.0])
    b = Ellipsoid.from_axes([-4.0, 0.5], [2.0, 0.5])
    np.testing.assert_allclose(m_lambda(a, b, 1.0), a.center)
    np.testing.assert_allclose(m_lambda(a, b, 0.0), b.center)


def polyline_length(a: Ellipsoid, b: Ellipsoid, count: int = 400_000) -> float:
    """Independent reference: a dense polyline through m_lambda, uniform in logit(lambda)."""
    s = np.linspace(-40.0, 40.0, count)
    lam = np.r_[0.0, 1.0 / (1.0 + np.exp(-s)), 1.0]
    n = lam.size
    pts = m_lambda_batch(
        np.repeat(a.center[None], n, 0), np.repeat(a.shape[None], n, 0),
        np.repeat(b.center[None], n, 0), np.repeat(b.shape[None], n, 0), lam,
    )
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 100_000), dim=st.sampled_from([2, 3]))
def test_arc_length_matches_a_dense_polyline(seed: int, dim: int) -> None:
    rng = np.random.default_rng(seed)
    a, b = random_ellipsoid(rng, dim), random_ellipsoid(rng, dim)
    reference = polyline_length(a, b)
    ours = arc_length(a, b)
    assert abs(ours - reference) <= 1e-6 * max(1e-3, reference)
    # a curve is never shorter than the straight segment between its end points
    assert ours >= np.linalg.norm(a.center - b.center) - 1e-9


def test_batched_and_single_arc_lengths_agree() -> None:
    rng = np.random.default_rng(3)
    pairs = [(random_ellipsoid(rng, 2), random_ellipsoid(rng, 2)) for _ in range(20)]
    np.testing.assert_allclose(arc_length_many(pairs), [arc_length(a, b) for a, b in pairs], rtol=1e-12)
