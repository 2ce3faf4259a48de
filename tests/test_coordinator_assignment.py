"""The four assignment methods (coordinator.assignment) on real ellipsoid graphs."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coordinator.assignment import NO_OWNER, Assigner, Method, build_static_regions, partition_for_drawing
from coordinator.kcenter import greedy_k_center
from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.errors import ConfigError
from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.graph import build_graph
from ellipsoid_map.map_loading import load_map
from ellipsoid_map.planning import Planner

WALL_MAP = Path(__file__).parent / "data" / "coord_wall.yaml"


@functools.cache
def wall() -> FreeSpace:
    """tests/data/coord_wall.yaml decomposed by the real pipeline (wall y in [-0.25, 0.25], x <= 3)."""
    return build_free_space(load_map(WALL_MAP), spacing=1.0)


def _dhat(fs: FreeSpace, trackers: np.ndarray, targets: np.ndarray) -> np.ndarray:
    return fs.planner.distance_matrix(trackers, targets)


def _owners(fs: FreeSpace, method: Method, trackers, live, targets, seed: int = 0) -> np.ndarray:
    trackers = np.asarray(trackers, dtype=float)
    targets = np.asarray(targets, dtype=float)
    assigner = Assigner(method, fs.graph, fs.planner, len(trackers), seed)
    return assigner.owners(trackers, np.asarray(live, dtype=bool), targets, _dhat(fs, trackers, targets))


def test_target_behind_the_wall_goes_to_the_tracker_nearer_by_path() -> None:
    fs = wall()
    above = np.array([-4.0, 1.5])  # 3 m from the target in a straight line, through the wall
    below = np.array([2.0, -4.0])  # 6.5 m in a straight line, on the target's side
    target = np.array([[-4.0, -1.5]])
    trackers = np.stack([above, below])
    dhat = _dhat(fs, trackers, target)[:, 0]
    assert dhat[0] > 15.0 > dhat[1]  # the path from above goes round the wall's end at x = 3
    assert np.linalg.norm(above - target[0]) < np.linalg.norm(below - target[0])
    assert _owners(fs, Method.DYNAMIC_ELLIPSOID, trackers, [True, True], target).tolist() == [1]
    assert _owners(fs, Method.DYNAMIC_VORONOI, trackers, [True, True], target).tolist() == [0]


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=0, max_value=2**31 - 1), st.integers(min_value=1, max_value=4))
def test_dynamic_ellipsoid_equals_brute_force_nearest_by_dhat(seed: int, num_trackers: int) -> None:
    fs = wall()
    rng = np.random.default_rng(seed)
    trackers = fs.obstacle_map.sample_free(rng, num_trackers)
    targets = fs.obstacle_map.sample_free(rng, 8)
    live = rng.random(num_trackers) < 0.7
    live[rng.integers(num_trackers)] = True
    owners = _owners(fs, Method.DYNAMIC_ELLIPSOID, trackers, live, targets)
    for j, x in enumerate(targets):
        best, best_d = -1, np.inf
        for i, p in enumerate(trackers):
            d = fs.planner.distance(p, x)
            if live[i] and d < best_d:  # strict: ties keep the lower index
                best, best_d = i, d
        assert owners[j] == best


def test_dynamic_voronoi_is_straight_line_nearest_and_ignores_dead_trackers() -> None:
    fs = wall()
    trackers = np.array([[-5.0, 2.0], [5.0, 2.0], [0.0, -4.0]])
    targets = np.array([[-4.0, 1.0], [4.0, 1.0], [0.5, -3.0], [-4.0, -1.0]])
    all_live = _owners(fs, Method.DYNAMIC_VORONOI, trackers, [True] * 3, targets)
    assert all_live.tolist() == [0, 1, 2, 0]
    no_left = _owners(fs, Method.DYNAMIC_VORONOI, trackers, [False, True, True], targets)
    # (-4, 1): 9.06 m to tracker 1, 6.40 m to tracker 2; (-4, -1): 9.49 m vs 5.0 m
    assert no_left.tolist() == [2, 1, 2, 2]


@pytest.mark.parametrize("method", [Method.STATIC_ELLIPSOID, Method.STATIC_VORONOI])
def test_static_regions_same_seed_same_partition(method: Method) -> None:
    fs = wall()
    a = build_static_regions(fs.graph, method, 3, seed=11)
    b = build_static_regions(fs.graph, method, 3, seed=11)
    np.testing.assert_array_equal(a.centers, b.centers)
    np.testing.assert_array_equal(a.owner_of_ellipsoid, b.owner_of_ellipsoid)
    # the centres are the k-center run from a generator seeded with the run seed
    np.testing.assert_array_equal(a.centers, greedy_k_center(fs.graph.dist, 3, np.random.default_rng(11)))
    partitions = {tuple(build_static_regions(fs.graph, method, 3, s).owner_of_ellipsoid) for s in range(12)}
    assert len(partitions) > 1, "the seed should change the partition"


def test_static_ellipsoid_owners_are_nearest_centre_by_graph_distance() -> None:
    fs = wall()
    regions = build_static_regions(fs.graph, Method.STATIC_ELLIPSOID, 3, seed=4)
    dist = fs.graph.dist
    for e, owner in enumerate(regions.owner_of_ellipsoid):
        assert dist[regions.centers[owner], e] == pytest.approx(dist[regions.centers, e].min())
    assert regions.owner_of_ellipsoid[regions.centers].tolist() == [0, 1, 2]
    np.testing.assert_allclose(regions.center_points, [fs.graph.ellipsoids[c].center for c in regions.centers])


def test_static_voronoi_uses_the_same_centres_and_straight_lines() -> None:
    fs = wall()
    ell = build_static_regions(fs.graph, Method.STATIC_ELLIPSOID, 3, seed=8)
    vor = build_static_regions(fs.graph, Method.STATIC_VORONOI, 3, seed=8)
    np.testing.assert_array_equal(ell.centers, vor.centers)
    centres = np.array([e.center for e in fs.graph.ellipsoids])
    for e, owner in enumerate(vor.owner_of_ellipsoid):
        d = np.linalg.norm(vor.center_points - centres[e], axis=1)
        assert d[owner] == pytest.approx(d.min())
    rng = np.random.default_rng(2)
    targets = fs.obstacle_map.sample_free(rng, 20)
    trackers = fs.obstacle_map.sample_free(rng, 3)
    owners = _owners(fs, Method.STATIC_VORONOI, trackers, [True] * 3, targets, seed=8)
    expected = np.argmin(np.linalg.norm(vor.center_points[:, None] - targets[None], axis=2), axis=0)
    np.testing.assert_array_equal(owners, expected)


def test_static_ellipsoid_target_takes_its_ellipsoids_region() -> None:
    fs = wall()
    assigner = Assigner(Method.STATIC_ELLIPSOID, fs.graph, fs.planner, 3, seed=5)
    assert assigner.regions is not None
    rng = np.random.default_rng(9)
    targets = fs.obstacle_map.sample_free(rng, 40)
    regions = assigner.target_regions(targets)
    checked = 0
    for x, region in zip(targets, regions):
        owners = set(assigner.regions.owner_of_ellipsoid[fs.planner.containing(x)].tolist())
        if len(owners) == 1:
            assert region == owners.pop()
            checked += 1
        elif owners:
            assert region in owners
    assert checked > 20
    # the trackers' positions do not matter while every tracker is live
    trackers = fs.obstacle_map.sample_free(rng, 3)
    owners = assigner.owners(trackers, np.ones(3, bool), targets, _dhat(fs, trackers, targets))
    np.testing.assert_array_equal(owners, regions)


def _three_discs() -> FreeSpace:
    """Three overlapping discs in a row (hand-made); with k = 3 each disc is its own region."""
    discs = [Ellipsoid.from_axes(np.array([x, 0.0]), np.array([1.5, 1.5])) for x in (0.0, 2.0, 4.0)]
    graph = build_graph(discs)
    return FreeSpace(obstacle_map=None, graph=graph, planner=Planner(graph))  # type: ignore[arg-type]


def test_static_ellipsoid_several_or_no_containing_ellipsoid() -> None:
    fs = _three_discs()
    assigner = Assigner(Method.STATIC_ELLIPSOID, fs.graph, fs.planner, 3, seed=0)
    assert assigner.regions is not None
    tracker_of_disc = {int(c): i for i, c in enumerate(assigner.regions.centers)}
    assert sorted(tracker_of_disc) == [0, 1, 2]
    # in discs 0 and 1 only, nearer disc 1's centre: region of disc 1 (not disc 2's, though it is a region too)
    # in discs 0 and 1, nearer disc 0's centre: region of disc 0
    # in none (beyond disc 2, snapped by the planner): nearest centre by D-hat = disc 2
    targets = np.array([[1.2, 0.0], [0.7, 0.0], [6.0, 0.0], [-0.3, 0.1]])
    regions = assigner.target_regions(targets)
    assert regions.tolist() == [tracker_of_disc[1], tracker_of_disc[0], tracker_of_disc[2], tracker_of_disc[0]]


def test_centres_avoid_cut_off_ellipsoids() -> None:
    # a chain of four overlapping discs plus a stray disc that touches none of them
    discs = [Ellipsoid.from_axes(np.array([x, 0.0]), np.array([1.5, 1.5])) for x in (0.0, 2.0, 4.0, 6.0)]
    discs.append(Ellipsoid.from_axes(np.array([-3.0, 5.0]), np.array([0.5, 0.5])))
    graph = build_graph(discs)
    assert len(graph.components()) == 2
    for seed in range(20):
        for method in (Method.STATIC_ELLIPSOID, Method.STATIC_VORONOI):
            regions = build_static_regions(graph, method, 2, seed)
            assert set(regions.centers.tolist()) <= {0, 1, 2, 3}, "farthest-first on the whole graph would pick 4"
            # the stray disc goes to the centre nearest in a straight line
            d = np.linalg.norm(regions.center_points - discs[4].center, axis=1)
            assert regions.owner_of_ellipsoid[4] == int(np.argmin(d))
    with pytest.raises(ConfigError, match="num_trackers: 5 exceeds the 4 ellipsoids of the largest"):
        build_static_regions(graph, Method.STATIC_ELLIPSOID, 5, 0)


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from(list(Method)),
    st.integers(min_value=0, max_value=2**31 - 1),
    st.lists(st.booleans(), min_size=4, max_size=4),
)
def test_every_target_has_exactly_one_live_owner(method: Method, seed: int, live: list[bool]) -> None:
    fs = wall()
    rng = np.random.default_rng(seed)
    trackers = fs.obstacle_map.sample_free(rng, 4)
    targets = fs.obstacle_map.sample_free(rng, 10)
    live_mask = np.array(live)
    owners = _owners(fs, method, trackers, live_mask, targets, seed=seed)
    assert owners.shape == (10,)
    if not live_mask.any():
        assert (owners == NO_OWNER).all()
    else:
        assert live_mask[owners].all()


@pytest.mark.parametrize("method", [Method.STATIC_ELLIPSOID, Method.STATIC_VORONOI])
def test_orphaned_region_goes_to_nearest_live_tracker_by_the_methods_distance(method: Method) -> None:
    fs = wall()
    rng = np.random.default_rng(3)
    trackers = fs.obstacle_map.sample_free(rng, 3)
    targets = fs.obstacle_map.sample_free(rng, 30)
    assigner = Assigner(method, fs.graph, fs.planner, 3, seed=1)
    dhat = _dhat(fs, trackers, targets)
    regions = assigner.target_regions(targets)
    live = np.array([True, False, True])
    owners = assigner.owners(trackers, live, targets, dhat)
    if method is Method.STATIC_ELLIPSOID:
        distance = dhat
    else:
        distance = np.linalg.norm(trackers[:, None] - targets[None], axis=2)
    orphans = regions == 1
    assert orphans.any() and (~orphans).any()
    np.testing.assert_array_equal(owners[~orphans], regions[~orphans])
    for j in np.flatnonzero(orphans):
        assert owners[j] in (0, 2)
        assert distance[owners[j], j] == pytest.approx(distance[[0, 2], j].min())


def test_partition_for_drawing_and_config_errors() -> None:
    fs = wall()
    n = len(fs.graph.ellipsoids)
    dyn = Assigner(Method.DYNAMIC_ELLIPSOID, fs.graph, fs.planner, 3, seed=0)
    assert dyn.regions is None
    np.testing.assert_array_equal(partition_for_drawing(dyn.regions, n), np.full(n, -1))
    stat = Assigner(Method.STATIC_ELLIPSOID, fs.graph, fs.planner, 3, seed=0)
    part = partition_for_drawing(stat.regions, n)
    assert set(part.tolist()) == {0, 1, 2}
    with pytest.raises(ConfigError, match="parameter method: 'voronoi' is not one of dynamic-ellipsoid"):
        Method.parse("voronoi")
    assert Method.parse("static-voronoi") is Method.STATIC_VORONOI
    with pytest.raises(ConfigError, match="num_trackers: 99 exceeds the 15 ellipsoids of the largest connected"):
        Assigner(Method.STATIC_ELLIPSOID, fs.graph, fs.planner, 99, seed=0)
    with pytest.raises(ConfigError, match="parameter num_trackers: 0 must be at least 1"):
        Assigner(Method.DYNAMIC_VORONOI, fs.graph, fs.planner, 0, seed=0)
