"""scripts/bench_map.py's fresh-process measure: a new process loads, decomposes and bridges a map and
reports its seconds (numba's cache load included)."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _bench_map():  # type: ignore[no-untyped-def]
    """scripts/bench_map.py as a module."""
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        return importlib.import_module("bench_map")
    finally:
        sys.path.remove(str(ROOT / "scripts"))


def test_fresh_process_measure_reports_the_seconds_of_a_real_run(tmp_path: Path) -> None:
    bench_map = _bench_map()
    path = bench_map.resolve("gen:maze1", tmp_path)
    assert Path(path).exists()
    seconds = bench_map.fresh(path)
    assert 0.0 < seconds < 120.0


def test_generated_3d_rooms_are_seeded_3d_maps_with_free_space(tmp_path: Path) -> None:
    """gen:roomsK (synthetic_maps.rooms_3d): a loadable 3D map, the same file for the same seed."""
    from ellipsoid_map.map_loading import load_map

    bench_map = _bench_map()
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first = Path(bench_map.resolve("gen:rooms2", tmp_path / "a"))
    second = Path(bench_map.resolve("gen:rooms2", tmp_path / "b"))
    assert first.read_text() == second.read_text()
    m = load_map(str(first))
    assert m.dim == 3 and len(m.convex_obstacles) == 8
    probe = np.random.default_rng(0).uniform(0.0, 10.0, size=(4000, 3))
    assert 0.5 < float(np.mean(~m.in_obstacle(probe))) < 0.98
