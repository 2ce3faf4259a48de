"""Greedy k-center (coordinator.kcenter): the 2-approximation, determinism, disconnected graphs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import shortest_path

from coordinator.kcenter import covering_radius, greedy_k_center, nearest_center
from ellipsoid_map.errors import ConfigError


@st.composite
def metric_graphs(draw: st.DrawFn) -> np.ndarray:
    """All-pairs shortest-path distances of a random connected weighted graph (a metric)."""
    n = draw(st.integers(min_value=2, max_value=8))
    weights = np.zeros((n, n))
    # a random spanning tree keeps it connected, then random extra edges
    for v in range(1, n):
        u = draw(st.integers(min_value=0, max_value=v - 1))
        weights[u, v] = weights[v, u] = draw(st.floats(min_value=0.1, max_value=10.0))
    for u, v in itertools.combinations(range(n), 2):
        if weights[u, v] == 0 and draw(st.booleans()):
            weights[u, v] = weights[v, u] = draw(st.floats(min_value=0.1, max_value=10.0))
    return shortest_path(weights, method="D", directed=False)


def brute_force_radius(dist: np.ndarray, k: int) -> float:
    return min(covering_radius(dist, np.array(c)) for c in itertools.combinations(range(len(dist)), k))


@settings(max_examples=150, deadline=None)
@given(metric_graphs(), st.integers(min_value=1, max_value=4), st.integers(min_value=0, max_value=2**32 - 1))
def test_farthest_first_is_within_twice_the_optimum(dist: np.ndarray, k: int, seed: int) -> None:
    k = min(k, len(dist))
    centers = greedy_k_center(dist, k, np.random.default_rng(seed))
    assert len(set(centers.tolist())) == k
    assert covering_radius(dist, centers) <= 2.0 * brute_force_radius(dist, k) + 1e-9


@given(metric_graphs(), st.integers(min_value=0, max_value=2**32 - 1))
def test_each_next_centre_is_the_farthest_vertex(dist: np.ndarray, seed: int) -> None:
    k = min(3, len(dist))
    centers = greedy_k_center(dist, k, np.random.default_rng(seed))
    for step in range(1, k):
        chosen = centers[:step]
        to_nearest = dist[chosen].min(axis=0)
        assert to_nearest[centers[step]] == pytest.approx(to_nearest.max())


def test_same_seed_same_partition_and_seed_picks_first_centre() -> None:
    rng = np.random.default_rng(5)
    pts = rng.uniform(-10, 10, size=(40, 2))
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    a = greedy_k_center(dist, 4, np.random.default_rng(123))
    b = greedy_k_center(dist, 4, np.random.default_rng(123))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(nearest_center(dist, a), nearest_center(dist, b))
    firsts = {int(greedy_k_center(dist, 4, np.random.default_rng(s))[0]) for s in range(30)}
    assert len(firsts) > 5, "the first centre should depend on the seed"


def test_nearest_center_owns_the_centres_and_splits_a_path() -> None:
    # a path graph 0-1-2-3-4-5 with unit edges
    idx = np.arange(6)
    dist = np.abs(idx[:, None] - idx[None, :]).astype(float)
    owners = nearest_center(dist, np.array([0, 5]))
    np.testing.assert_array_equal(owners, [0, 0, 0, 1, 1, 1])
    assert covering_radius(dist, np.array([0, 5])) == 2.0


def test_every_component_gets_a_centre_before_reuse() -> None:
    inf = np.inf
    dist = np.array(
        [
            [0, 1, inf, inf],
            [1, 0, inf, inf],
            [inf, inf, 0, 2],
            [inf, inf, 2, 0],
        ]
    )
    for seed in range(10):
        centers = greedy_k_center(dist, 2, np.random.default_rng(seed))
        assert {c // 2 for c in centers.tolist()} == {0, 1}
        assert np.isfinite(covering_radius(dist, centers))


def test_more_trackers_than_ellipsoids_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"num_trackers = 3 must be between 1 and the number of ellipsoids \(2\)"):
        greedy_k_center(np.zeros((2, 2)), 3, np.random.default_rng(0))
    # k == n is fine: every vertex a centre, radius 0
    dist = np.array([[0.0, 1.0], [1.0, 0.0]])
    assert covering_radius(dist, greedy_k_center(dist, 2, np.random.default_rng(0))) == 0.0
