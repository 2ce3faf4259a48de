"""Hand-made maps and free spaces for the target_sim tests (small, exact, fast to build)."""

from __future__ import annotations

from functools import cache

import numpy as np

from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.graph import build_graph
from ellipsoid_map.obstacle_map import ObstacleMap


def wall_map() -> ObstacleMap:
    """[-6, 6] x [-3, 3] with a wall x in [-0.5, 0.5], y in [-3, 1]: the only passage is at the top."""
    wall = np.array([[-0.5, -3.0], [0.5, -3.0], [0.5, 1.0], [-0.5, 1.0]])
    return ObstacleMap("wall", [[-6.0, 6.0], [-3.0, 3.0]], [wall])


@cache
def wall_free_space() -> FreeSpace:
    """Three hand-placed ellipsoids: left room, top passage, right room (graph 0 - 1 - 2)."""
    ellipsoids = [
        Ellipsoid.from_axes([-3.25, 0.0], [2.6, 2.9]),
        Ellipsoid.from_axes([0.0, 2.0], [3.5, 0.95]),
        Ellipsoid.from_axes([3.25, 0.0], [2.6, 2.9]),
    ]
    return FreeSpace.from_graph(wall_map(), build_graph(ellipsoids))


def blocks_map() -> ObstacleMap:
    """[-6, 6]^2 with four convex obstacles (a square, a triangle, a slanted bar, a small box)."""
    obstacles = [
        np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]),
        np.array([[2.0, 2.0], [4.5, 2.0], [3.0, 4.5]]),
        np.array([[-4.5, 2.0], [-3.8, 1.6], [-1.8, 4.6], [-2.5, 5.0]]),
        np.array([[2.0, -4.0], [4.0, -4.0], [4.0, -2.5], [2.0, -2.5]]),
    ]
    return ObstacleMap("blocks", [[-6.0, 6.0], [-6.0, 6.0]], obstacles)


@cache
def blocks_free_space() -> FreeSpace:
    """The real decomposition (paper Alg. 1) of `blocks_map`."""
    return build_free_space(blocks_map(), spacing=1.0)


@cache
def wall_with_island_free_space() -> FreeSpace:
    """`wall_free_space` plus a small ellipsoid in a corner touching no other: a cut-off component."""
    from ellipsoid_map.ellipsoid import Ellipsoid as E

    ellipsoids = list(wall_free_space().graph.ellipsoids) + [E.from_axes([-5.6, -2.6], [0.4, 0.4])]
    return FreeSpace.from_graph(wall_map(), build_graph(ellipsoids))
