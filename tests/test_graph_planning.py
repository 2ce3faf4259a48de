"""Ellipsoid graph (metric update, components) and the planner on shipped maps."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.errors import PlanningError
from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.graph import build_graph, tightened
from ellipsoid_map.intersection import contact_function_max_many
from ellipsoid_map.map_loading import load_map
from ellipsoid_map.mpc_levels import MPC_EDGE_LEVEL
from ellipsoid_map.planning import Planner


@pytest.fixture(scope="module")
def jagged() -> FreeSpace:
    return build_free_space(load_map("jagged"))


@pytest.fixture(scope="module")
def spiral() -> FreeSpace:
    return build_free_space(load_map("spiral"))


def chain(n: int) -> list[Ellipsoid]:
    """n unit circles in a row, each overlapping the next."""
    return [Ellipsoid.from_axes([1.5 * k, 0.0], [1.0, 1.0]) for k in range(n)]


def test_edges_are_exactly_the_pairs_intersecting_at_the_mpc_level(jagged: FreeSpace) -> None:
    ells = jagged.ellipsoids
    tight = [tightened(e, MPC_EDGE_LEVEL) for e in ells]
    pairs = list(itertools.combinations(range(len(ells)), 2))
    exact = contact_function_max_many([(tight[i], tight[j]) for i, j in pairs])
    want = {p for p, f in zip(pairs, exact) if f <= 1.0 - 1e-9}
    have = {(e.i, e.j) for e in jagged.graph.edges}
    assert want <= have
    assert all(f <= 1.0 + 1e-9 for p, f in zip(pairs, exact) if p in have)
    for e in jagged.graph.edges:
        assert tight[e.i].contains(e.point[None], tol=1e-8)[0] and tight[e.j].contains(e.point[None], tol=1e-8)[0]


def test_pairs_touching_only_above_the_mpc_level_are_not_edges() -> None:
    gap = 2.0 * np.sqrt(MPC_EDGE_LEVEL) + 1e-3  # unit circles overlap, but not once tightened to 0.994
    touching = [Ellipsoid.from_axes([0.0, 0.0], [1.0, 1.0]), Ellipsoid.from_axes([gap, 0.0], [1.0, 1.0])]
    g = build_graph(touching)
    assert g.edges == [] and g.unusable_edges == 1
    close = [touching[0], Ellipsoid.from_axes([gap - 2e-3, 0.0], [1.0, 1.0])]
    g = build_graph(close)
    assert len(g.edges) == 1 and g.unusable_edges == 0


def test_metric_update_gives_the_triangle_inequality(jagged: FreeSpace) -> None:
    g = jagged.graph
    for e in g.edges:
        assert e.weight == pytest.approx(g.dist[e.i, e.j], rel=1e-12)
    d = g.dist[np.isfinite(g.dist).all(axis=1)][:, np.isfinite(g.dist).all(axis=0)]
    k = min(len(d), 40)
    sub = d[:k, :k]
    assert np.all(sub[:, None, :] <= sub[:, :, None] + sub[None, :, :] + 1e-9)


def test_chain_distances_and_path() -> None:
    g = build_graph(chain(5))
    assert [(e.i, e.j) for e in g.edges] == [(0, 1), (1, 2), (2, 3), (3, 4)]
    assert g.path(0, 4) == [0, 1, 2, 3, 4]
    np.testing.assert_allclose(g.dist[0, 4], 6.0, rtol=1e-9)  # equal circles: m_lambda is the segment


def test_components_and_connectivity_warning() -> None:
    ells = chain(3) + [Ellipsoid.from_axes([50.0, 0.0], [1.0, 1.0])]
    g = build_graph(ells)
    report = g.connectivity_report()
    assert sorted(map(len, report.components)) == [1, 3]
    assert "cut off" in (report.warning() or "") and "[3]" in (report.warning() or "")
    with pytest.raises(PlanningError, match="unreachable"):
        g.path(0, 3)
    planner = Planner(g)
    with pytest.raises(PlanningError, match="unreachable"):
        planner.plan([0.0, 0.0], [50.0, 0.0])
    assert planner.distance([0.0, 0.0], [50.0, 0.0]) == np.inf


def test_outside_points_snap_or_raise() -> None:
    g = build_graph(chain(3))
    with pytest.raises(PlanningError, match="outside every free-space ellipsoid"):
        Planner(g, snap_outside=False).plan([0.0, 5.0], [3.0, 0.0])
    plan = Planner(g, snap_outside=True).plan([0.0, 1.2], [3.0, 0.0])
    assert plan.ellipsoids[0] == 0


def test_same_ellipsoid_shortcut() -> None:
    g = build_graph(chain(3))
    plan = Planner(g).plan([1.4, 0.0], [1.6, 0.1])  # both in ellipsoids 0 and 1
    assert len(plan.ellipsoids) == 1
    np.testing.assert_allclose(plan.waypoints, [[1.6, 0.1]])
    assert plan.length == pytest.approx(np.hypot(0.2, 0.1))


def _segment_inside_one_of(points: np.ndarray, ellipsoids: list[Ellipsoid], a: np.ndarray, b: np.ndarray) -> bool:
    samples = a + np.linspace(0, 1, 50)[:, None] * (b - a)
    return any(e.contains(samples, tol=1e-7).all() for e in ellipsoids)


@pytest.mark.parametrize("name", ["jagged", "spiral"])
def test_waypoint_segments_lie_in_one_ellipsoid_of_the_path(name: str, request: pytest.FixtureRequest) -> None:
    fs: FreeSpace = request.getfixturevalue(name)
    rng = np.random.default_rng(5)
    main = set(max(fs.graph.components(), key=len))
    checked = 0
    while checked < 60:
        start, goal = fs.obstacle_map.sample_free(rng, 2, margin=0.3)
        ia, ib = fs.planner.containing(start), fs.planner.containing(goal)
        if not (set(ia) & main and set(ib) & main):
            continue
        plan = fs.planner.plan(start, goal)
        path_ells = [fs.ellipsoids[k] for k in plan.ellipsoids]
        pts = np.vstack([start[None], plan.waypoints])
        for a, b in zip(pts[:-1], pts[1:]):
            assert _segment_inside_one_of(pts, path_ells, a, b)
            assert not fs.obstacle_map.in_obstacle(a + np.linspace(0, 1, 50)[:, None] * (b - a), tol=1e-6).any()
        assert plan.length >= np.linalg.norm(goal - start) - 1e-9
        assert fs.planner.distance(start, goal) == pytest.approx(plan.length)
        checked += 1


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_distance_matrix_matches_pairwise_distance(seed: int) -> None:
    g = build_graph(chain(6))
    planner = Planner(g)
    rng = np.random.default_rng(seed)
    a = np.c_[rng.uniform(-0.5, 8.0, 3), rng.uniform(-0.4, 0.4, 3)]
    b = np.c_[rng.uniform(-0.5, 8.0, 4), rng.uniform(-0.4, 0.4, 4)]
    mat = planner.distance_matrix(a, b)
    for r in range(3):
        for c in range(4):
            assert mat[r, c] == pytest.approx(planner.distance(a[r], b[c]))
            assert mat[r, c] >= np.linalg.norm(a[r] - b[c]) - 1e-9


def _dense_distance_matrix(planner: Planner, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """D-hat minimised over every ellipsoid pair (inf where a point does not join): the reference."""
    ca, cb = planner._anchor_costs(pa), planner._anchor_costs(pb)
    via_a = np.min(ca[:, :, None] + planner.graph.dist[None, :, :], axis=1)
    out = np.min(via_a[:, None, :] + cb[None, :, :], axis=2)
    shared = np.isfinite(ca).astype(np.float64) @ np.isfinite(cb).T.astype(np.float64) > 0
    return np.where(shared, np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2), out)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), na=st.integers(1, 12), nb=st.integers(1, 12))
def test_distance_matrix_over_anchors_equals_the_dense_minimum(jagged: FreeSpace, seed: int, na: int, nb: int) -> None:
    """Minimising over each point's own anchors gives exactly (bit for bit) the minimum over all
    ellipsoids, for points inside and outside the ellipsoids (snapped)."""
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-15, 15, (na, 2)), rng.uniform(-15, 15, (nb, 2))
    assert np.array_equal(jagged.planner.distance_matrix(a, b), _dense_distance_matrix(jagged.planner, a, b))


# ------------------------------------------------------------------ the single-point fast paths, bit for bit
def _bits(values: np.ndarray) -> bytes:
    return np.asarray(values, dtype=np.float64).tobytes()


points_2d = st.tuples(st.floats(-3.0, 30.0), st.floats(-3.0, 30.0))  # inside and outside jagged's ellipsoids


@settings(max_examples=200, deadline=None)
@given(a=points_2d, b=points_2d)
def test_single_point_queries_equal_the_batch_formulas_bit_for_bit(jagged: FreeSpace, a: tuple, b: tuple) -> None:
    """point_levels, _anchors, plan's shared ellipsoid and distance give exactly the values of the
    formulas they replace (levels of a (1, d) batch, the finite entries of _anchor_costs, np.intersect1d,
    distance_matrix)."""
    planner = jagged.planner
    pa, pb = np.array(a), np.array(b)
    row = planner.point_levels(pa)
    assert _bits(row) == _bits(planner.levels(pa[None])[0]) and not row.flags.writeable
    assert planner.point_levels(pa) is row  # remembered
    assert np.array_equal(planner.containing(pa), np.flatnonzero(planner.levels(pa)[0] <= 1.0 + 1e-9))
    assert planner.nearest_ellipsoid(pa) == int(np.argmin(planner.levels(pa)[0]))
    costs = planner._anchor_costs(pa[None])[0]
    idx, w = planner._anchors(pa)
    assert np.array_equal(idx, np.flatnonzero(np.isfinite(costs))) and _bits(w) == _bits(costs[idx])
    ib, _ = planner._anchors(pb)
    common = np.intersect1d(idx, ib)
    plan_first = planner.plan(pa, pb).ellipsoids if np.isfinite(planner.distance(pa, pb)) else None
    if common.size:
        assert plan_first == [int(common[0])]
    assert _bits(planner.distance(pa, pb)) == _bits(planner.distance_matrix(pa[None], pb[None])[0, 0])


def test_point_levels_remembers_a_bounded_number_of_points(jagged: FreeSpace) -> None:
    from ellipsoid_map.planning import RECENT_POINTS

    planner = Planner(jagged.graph)
    for k in range(3 * RECENT_POINTS):
        planner.point_levels(np.array([0.1 * k, 1.0]))
        assert len(planner._recent) <= RECENT_POINTS


def test_distance_outside_without_snapping_raises(jagged: FreeSpace) -> None:
    strict = Planner(jagged.graph, snap_outside=False)
    inside = jagged.graph.ellipsoids[0].center
    with pytest.raises(PlanningError, match="outside every free-space ellipsoid"):
        strict.distance(inside, np.array([-50.0, -50.0]))
    with pytest.raises(PlanningError, match="outside every free-space ellipsoid"):
        strict.plan(np.array([-50.0, -50.0]), inside)


@settings(max_examples=200, deadline=None)
@given(a=st.sets(st.integers(0, 20)), b=st.sets(st.integers(0, 20)))
def test_shares_is_the_first_of_intersect1d(a: set, b: set) -> None:
    from ellipsoid_map.planning import _shares

    ia, ib = np.array(sorted(a), dtype=np.int64), np.array(sorted(b), dtype=np.int64)
    common = np.intersect1d(ia, ib)
    assert _shares(ia, ib) == (int(common[0]) if common.size else None)


def test_distance_where_the_shared_ellipsoid_is_index_0(jagged: FreeSpace) -> None:
    c = jagged.graph.ellipsoids[0].center
    a, b = c + 1e-3, c - 1e-3
    assert jagged.planner.distance(a, b) == jagged.planner.distance_matrix(a[None], b[None])[0, 0]
