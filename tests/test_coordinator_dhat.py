"""The coordinator's fast per-tick paths give exactly what the plain definitions give.

coordinator.dhat.AnchoredPlanner against ellipsoid_map.planning.Planner, the vectorised static
regions and visit orders against the per-target / per-tracker loops they replaced (kept here as
the reference), and whole CoordinatorCore ticks against a core on the plain Planner.
"""

from __future__ import annotations

import functools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from coordinator.assignment import Assigner, Method
from coordinator.core import CoordinatorConfig, CoordinatorCore, TrackerFix
from coordinator.dhat import AnchoredPlanner, anchored
from coordinator.visit_order import visit_order, visit_orders
from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.map_loading import load_map

SEEDS = st.integers(min_value=0, max_value=2**31 - 1)


@functools.cache
def jagged() -> FreeSpace:
    return build_free_space(load_map("jagged"))


def _points(fs: FreeSpace, rng: np.random.Generator, count: int, outside: int = 0) -> np.ndarray:
    """Free points, plus `outside` points anywhere in bounds (may lie in obstacles: snapped)."""
    free = fs.obstacle_map.sample_free(rng, count).reshape(-1, 2)
    lo, hi = fs.obstacle_map.bounds[:, 0], fs.obstacle_map.bounds[:, 1]
    anywhere = rng.uniform(lo, hi, size=(outside, 2))
    return np.vstack([free, anywhere])


class _Plain:
    """A planner without the coordinator's fast paths (what the coordinator computed before)."""

    def __init__(self, planner) -> None:
        self.planner = planner

    def containing(self, x):
        return self.planner.containing(x)

    def distance_matrix(self, a, b):
        return self.planner.distance_matrix(a, b)


def _target_regions_reference(assigner: Assigner, planner, target_xy: np.ndarray) -> np.ndarray:
    """The per-target loop of coordinator.assignment before it was vectorised."""
    owner = assigner.regions.owner_of_ellipsoid
    to_centres = None
    regions = np.empty(target_xy.shape[0], dtype=np.int64)
    for j, x in enumerate(target_xy):
        candidates = np.unique(owner[np.asarray(planner.containing(x), dtype=np.int64)])
        if candidates.size == 1:
            regions[j] = candidates[0]
            continue
        if to_centres is None:
            to_centres = np.asarray(planner.distance_matrix(target_xy, assigner.regions.center_points))
        if candidates.size == 0:
            candidates = np.arange(assigner.num_trackers)
        regions[j] = candidates[int(np.argmin(to_centres[j, candidates]))]
    return regions


@settings(max_examples=30, deadline=None)
@given(SEEDS, st.integers(1, 12), st.integers(1, 25), st.integers(0, 4))
def test_anchored_distance_matrix_is_the_planner_s_bit_for_bit(seed: int, na: int, nb: int, outside: int) -> None:
    fs = jagged()
    rng = np.random.default_rng(seed)
    a = _points(fs, rng, na, outside)
    b = _points(fs, rng, nb, outside)
    fast = AnchoredPlanner(fs.planner)
    expected = fs.planner.distance_matrix(a, b)
    got = fast.distance_matrix(a, b)
    assert got.shape == expected.shape
    assert np.array_equal(got, expected)  # inf where unreachable, equal everywhere else
    assert np.array_equal(fast.distance_matrix(a, b), expected)  # again, from the remembered anchors


@settings(max_examples=40, deadline=None)
@given(SEEDS, st.integers(1, 40), st.integers(0, 5), st.booleans())
def test_fast_anchor_costs_are_the_planner_s_or_defer(seed: int, count: int, outside: int, rim: bool) -> None:
    fs = jagged()
    rng = np.random.default_rng(seed)
    pts = _points(fs, rng, count, outside)
    if rim:  # points on an ellipsoid boundary: the guard must hand them to the planner
        e = fs.graph.ellipsoids[int(rng.integers(len(fs.graph.ellipsoids)))]
        axes = np.linalg.cholesky(np.linalg.inv(e.shape))
        angle = rng.uniform(0, 2 * np.pi, 2)
        pts = np.vstack([pts, e.center + (axes @ np.stack([np.cos(angle), np.sin(angle)])).T])
    fast = AnchoredPlanner(fs.planner)
    fs.planner._anchor_costs(np.array([[1e3, 1e3]]))  # noqa: SLF001 - the planner has warned once
    got = fast._fast_anchor_costs(pts)  # noqa: SLF001
    if got is not None:
        assert np.array_equal(got, fs.planner._anchor_costs(pts))  # noqa: SLF001


@settings(max_examples=30, deadline=None)
@given(SEEDS, st.integers(0, 30))
def test_containing_mask_is_containing_per_point(seed: int, count: int) -> None:
    fs = jagged()
    rng = np.random.default_rng(seed)
    pts = _points(fs, rng, count, 3)
    # points on ellipsoid boundaries too (level exactly 1 up to rounding): the guarded rows
    e = fs.graph.ellipsoids[int(rng.integers(len(fs.graph.ellipsoids)))]
    axes = np.linalg.cholesky(np.linalg.inv(e.shape))
    angle = rng.uniform(0, 2 * np.pi, 4)
    rim = e.center + (axes @ np.stack([np.cos(angle), np.sin(angle)])).T
    pts = np.vstack([pts, rim])
    mask = AnchoredPlanner(fs.planner).containing_mask(pts)
    for p, x in enumerate(pts):
        assert np.flatnonzero(mask[p]).tolist() == fs.planner.containing(x).tolist()


@settings(max_examples=30, deadline=None)
@given(SEEDS, st.integers(1, 8), st.integers(0, 30), st.sampled_from([Method.STATIC_ELLIPSOID, Method.STATIC_VORONOI]))
def test_static_regions_equal_the_per_target_loop(seed: int, k: int, m: int, method: Method) -> None:
    fs = jagged()
    rng = np.random.default_rng(seed)
    assigner = Assigner(method, fs.graph, fs.planner, k, seed % 1000)
    targets = _points(fs, rng, m, 3)
    expected = (_target_regions_reference(assigner, fs.planner, targets) if method is Method.STATIC_ELLIPSOID
                else assigner.target_regions(targets))
    assert assigner.target_regions(targets).tolist() == expected.tolist()


@settings(max_examples=60, deadline=None)
@given(SEEDS, st.integers(1, 10), st.integers(0, 40))
def test_visit_orders_equal_visit_order_per_tracker(seed: int, n: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    owners = rng.integers(-1, n, size=m)
    # coarse values so ties in h are common; some unreachable targets
    dhat = np.round(rng.uniform(0, 20, size=(n, m)), 0)
    dhat[rng.random((n, m)) < 0.1] = np.inf
    ages = np.round(rng.uniform(0, 5, size=m) * 8) / 8
    w = float(rng.choice([0.0, 1.0, 8.0]))
    got = visit_orders(owners, dhat, ages, w)
    for i in range(n):
        mine = np.flatnonzero(owners == i)
        assert got[i] == visit_order(mine, dhat[i, mine], ages[mine], w)


@settings(max_examples=12, deadline=None)
@given(SEEDS, st.integers(1, 6), st.integers(0, 16), st.sampled_from(list(Method)),
       st.sampled_from(["any", "assigned", "current"]))
def test_core_ticks_equal_a_core_on_the_plain_planner(seed: int, n: int, m: int, method: Method, rule: str) -> None:
    fs = jagged()
    rng = np.random.default_rng(seed)
    cfg = CoordinatorConfig(method=method, seed=seed % 1000, num_trackers=n, num_targets=m, dt_s=0.125,
                            visit_rule=rule)
    fast = CoordinatorCore(cfg, fs.graph, fs.planner)
    plain = CoordinatorCore(cfg, fs.graph, fs.planner)
    # the core before: the dense planner everywhere and the loops of the reference above
    plain._planner = _Plain(fs.planner)  # noqa: SLF001
    plain.assigner._planner = _Plain(fs.planner)  # noqa: SLF001
    plain.assigner.target_regions = lambda xy: (  # type: ignore[method-assign]
        _target_regions_reference(plain.assigner, fs.planner, np.asarray(xy, dtype=float))
        if method is Method.STATIC_ELLIPSOID else Assigner.target_regions(plain.assigner, xy))
    trackers = fs.obstacle_map.sample_free(rng, n)
    targets = fs.obstacle_map.sample_free(rng, m).reshape(-1, 2)
    eta = rng.uniform(-np.pi, np.pi, m)
    for k in range(6):
        fixes = [None if rng.random() < 0.15 else TrackerFix(k - int(rng.integers(0, 2)), trackers[i].copy())
                 for i in range(n)]
        a = fast.step(k, fixes, targets, eta)
        b = plain.step(k, fixes, targets, eta)
        assert a.live.tolist() == b.live.tolist()
        assert a.owner_of_target.tolist() == b.owner_of_target.tolist()
        assert a.assignments == b.assignments
        assert a.visits == b.visits
        # close passes so visits happen: trackers step towards targets
        if m:
            goal = targets[rng.integers(0, m, size=n)]
            trackers = np.where(fs.obstacle_map.is_free(0.5 * (trackers + goal))[:, None],
                                0.5 * (trackers + goal), trackers)
        targets = targets + rng.uniform(-0.05, 0.05, size=targets.shape)


def test_anchored_wraps_once() -> None:
    fs = jagged()
    fast = anchored(fs.planner)
    assert anchored(fast) is fast
