"""The world on maps with several free regions: one region for everyone, one warning, a clear error."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from ellipsoid_map.errors import PlanningError
from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.map_loading import load_map
from ellipsoid_map.synthetic_maps import FREE, OCCUPIED, slam_arena, write_map_server
from target_sim.config import WorldConfig
from target_sim.world import World


def two_rooms(tmp_path: Path, small_m: float) -> FreeSpace:
    """A 4 m x 3 m room and a separate ``small_m`` square room (walls between, no passage)."""
    res = 0.05
    img = np.full((80, 160), OCCUPIED, dtype=np.uint8)
    img[10:70, 10:90] = FREE
    side = int(round(small_m / res))
    img[40 - side // 2:40 - side // 2 + side, 110:110 + side] = FREE
    fs = build_free_space(load_map(write_map_server(tmp_path / "rooms.yaml", img, res, (0.0, 0.0)), grid_block_m=0))
    assert len(fs.graph.components()) == 2
    return fs


def test_agents_share_the_largest_region_with_one_warning(tmp_path: Path, caplog) -> None:
    fs = two_rooms(tmp_path, 1.6)
    with caplog.at_level(logging.WARNING, "target_sim"):
        world = World.from_free_space(WorldConfig(num_trackers=3, num_targets=5, seed=1), fs)
    assert world.warning is not None and "2 separate free regions" in world.warning
    assert [r.getMessage() for r in caplog.records] == [world.warning]
    big = max(fs.graph.components(), key=len)
    for p in np.vstack([world.initial_tracker_poses[:, :2], world.initial_target_poses[:, :2]]):
        assert np.intersect1d(fs.planner.containing(p), big).size


def test_no_region_with_room_is_one_clear_error(tmp_path: Path) -> None:
    fs = two_rooms(tmp_path, 1.6)
    with pytest.raises(PlanningError, match=r"map 'rooms': no free region has room for 2 tracker\(s\) and 2 "
                                            r"target\(s\) with clearance 5.0 m \(2 region\(s\) tried\)"):
        World.from_free_space(WorldConfig(num_trackers=2, num_targets=2, seed=0, initial_margin_m=5.0), fs)


def test_slam_arena_world_starts_without_warning(tmp_path: Path) -> None:
    fs = build_free_space(load_map(slam_arena(tmp_path / "arena.yaml", seed=5)))
    world = World.from_free_space(WorldConfig(num_trackers=2, num_targets=4, seed=3), fs)
    assert world.warning is None
    for _ in range(40):
        world.step({0: np.zeros(2), 1: np.zeros(2)})
        assert not fs.obstacle_map.in_obstacle(world.target_positions).any()
