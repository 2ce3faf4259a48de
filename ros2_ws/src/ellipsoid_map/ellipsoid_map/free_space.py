"""The free-space model every consumer uses: map + ellipsoid graph + planner."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from .decomposition import decompose
from .ellipsoid import Ellipsoid
from .graph import EllipsoidGraph, build_graph
from .obstacle_map import ObstacleMap
from .planning import Planner


@dataclass(eq=False)
class FreeSpace:
    obstacle_map: ObstacleMap
    graph: EllipsoidGraph
    planner: Planner

    @property
    def ellipsoids(self) -> list[Ellipsoid]:
        return self.graph.ellipsoids

    @classmethod
    def from_graph(cls, obstacle_map: ObstacleMap, graph: EllipsoidGraph) -> "FreeSpace":
        return cls(obstacle_map, graph, Planner(graph))


def build_free_space(
    obstacle_map: ObstacleMap,
    spacing: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
) -> FreeSpace:
    """Decompose (paper Alg. 1) and build the metric graph."""
    ellipsoids = decompose(obstacle_map, spacing, progress=progress)
    return FreeSpace.from_graph(obstacle_map, build_graph(ellipsoids))
