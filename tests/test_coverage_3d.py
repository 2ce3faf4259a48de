"""3D coverage seeding (`connectivity._fill_deep`): ellipsoids stay obstacle-free, coverage rises, box3d >= 0.90.

Hypothesis draws small 3D box maps (a few boxes in a room); each is decomposed
and bridged.  Invariants: no ellipsoid reaches into an obstacle, coverage of
free space (Monte Carlo, as scripts/bench_map.py measures it)
rises whenever seeds were added, seeds were added whenever the raster coverage
is below the 3D target, graph components = free regions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ellipsoid_map.connectivity import COVERAGE_TARGET_3D, connect, free_raster
from ellipsoid_map.decomposition import decompose
from ellipsoid_map.ellipsoid import Ellipsoid, covered
from ellipsoid_map.map_loading import load_map
from ellipsoid_map.obstacle_map import ObstacleMap


def sphere_points(n: int = 200) -> np.ndarray:
    """Fibonacci points on the unit sphere."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (1.0 + 5**0.5) * k
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def assert_obstacle_free(m: ObstacleMap, ellipsoids: list[Ellipsoid]) -> None:
    shell = sphere_points() * (1.0 - 1e-7)
    for e in ellipsoids:
        pts = np.vstack([e.center, e.center + shell @ e.affine_matrix().T])
        assert not m.in_obstacle(pts, tol=1e-6).any(), f"ellipsoid at {e.center} overlaps an obstacle"


def mc_coverage(m: ObstacleMap, ellipsoids: list[Ellipsoid], samples: int) -> float:
    """The coverage measure of scripts/bench_map.py (uniform free samples, seed 12345)."""
    return float(covered(ellipsoids, m.sample_free(np.random.default_rng(12345), samples)).mean())


@st.composite
def box_maps(draw) -> str:  # type: ignore[no-untyped-def]
    size = (draw(st.floats(2.5, 4.0)), draw(st.floats(2.5, 4.0)), draw(st.floats(2.0, 3.0)))
    boxes = []
    for _ in range(draw(st.integers(0, 2))):
        lo = [round(draw(st.floats(0.0, s - 0.6)), 3) for s in size]
        hi = [round(min(s, a + draw(st.floats(0.3, 1.5))), 3) for a, s in zip(lo, size)]
        boxes.append(f"  - {{box: {{min: {lo}, max: {hi}}}}}\n")
    bounds = [[0, round(s, 3)] for s in size]
    return f"name: fuzz3d\nbounds: {bounds}\n" + ("obstacles:\n" + "".join(boxes) if boxes else "obstacles: []\n")


@given(box_maps())
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_3d_coverage_seeding_keeps_ellipsoids_free_and_raises_coverage(tmp_path: Path, text: str) -> None:
    path = tmp_path / "box.yaml"
    path.write_text(text)
    m = load_map(path)
    before = decompose(m, 1.0)
    graph, report = connect(m, before, free_raster(m))
    assert_obstacle_free(m, graph.ellipsoids)
    assert report.graph_components == report.free_components == len(graph.components()), report
    cov_before, cov_after = mc_coverage(m, before, 3000), mc_coverage(m, graph.ellipsoids, 3000)
    if report.bridging_seeds:  # (without seeds, dropping a sliver may lower it a little)
        assert cov_after > cov_before
    if report.coverage < COVERAGE_TARGET_3D:  # below the target the seeding ran
        assert report.bridging_seeds > 0, report


@pytest.mark.slow
def test_box3d_coverage_reaches_the_bar() -> None:
    m = load_map("box3d")
    graph, report = connect(m, decompose(m), free_raster(m))
    assert_obstacle_free(m, graph.ellipsoids)
    assert report.graph_components == report.free_components == 1
    assert mc_coverage(m, graph.ellipsoids, 20000) >= 0.90
