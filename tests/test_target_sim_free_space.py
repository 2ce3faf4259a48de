"""Targets stay in free space: >= 99 % of all target samples free (in bounds, outside every obstacle).

Every sample that is not free is reported (map, seed, tick, target, position) on stdout (pytest -s).
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers.target_sim_worlds import blocks_free_space
from target_sim.config import WorldConfig
from target_sim.world import World


def target_samples_not_free(free_space, seed: int, num_targets: int, ticks: int) -> tuple[int, int, list]:
    world = World.from_free_space(WorldConfig(num_trackers=0, num_targets=num_targets, seed=seed), free_space)
    omap = free_space.obstacle_map
    bad: list[tuple[int, int, list[float]]] = []
    for _ in range(ticks):
        world.step({})
        not_free = np.flatnonzero(~omap.is_free(world.target_positions))
        bad.extend((world.tick, int(m), world.target_positions[m].round(3).tolist()) for m in not_free)
    for tick, m, xy in bad:
        where = "inside an obstacle" if omap.in_obstacle(xy)[0] else "out of bounds"
        print(f"map '{omap.name}' seed {seed}: target {m} {where} at tick {tick}, position {xy}")
    print(f"map '{omap.name}' seed {seed}: {len(bad)} of {ticks * num_targets} target samples not free")
    assert world.destinations_drawn > num_targets  # they really drove around (arrivals happened)
    return len(bad), ticks * num_targets, bad


def test_targets_stay_free_on_a_decomposed_map() -> None:
    n_bad, n_samples, _ = target_samples_not_free(blocks_free_space(), seed=2, num_targets=6, ticks=1500)
    assert n_bad <= 0.01 * n_samples


@pytest.mark.slow
@pytest.mark.parametrize("map_name", ["jagged", "spiral"])
def test_targets_stay_free_on_the_paper_maps(map_name: str) -> None:
    from ellipsoid_map.free_space import build_free_space
    from ellipsoid_map.map_loading import load_map

    free_space = build_free_space(load_map(map_name), spacing=1.0)
    # The paper's set-up: 15 targets for 625 s (5000 ticks).
    n_bad, n_samples, _ = target_samples_not_free(free_space, seed=1, num_targets=15, ticks=5000)
    assert n_bad <= 0.01 * n_samples
