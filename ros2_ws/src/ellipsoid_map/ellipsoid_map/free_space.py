"""The free-space model every consumer uses: map + ellipsoid graph + planner."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from .connectivity import ConnectReport, connect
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
    report: ConnectReport | None = None  # set by build_free_space (None when rebuilt from messages)

    @property
    def ellipsoids(self) -> list[Ellipsoid]:
        return self.graph.ellipsoids

    @classmethod
    def from_graph(cls, obstacle_map: ObstacleMap, graph: EllipsoidGraph) -> FreeSpace:
        return cls(obstacle_map, graph, Planner(graph))


def build_free_space(
    obstacle_map: ObstacleMap,
    spacing: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    bridge: bool = True,
) -> FreeSpace:
    """Decompose (paper Alg. 1; spacing None = `auto_spacing`), bridge until there is one graph
    component per free region (`connectivity.connect`; ``bridge=False`` skips it) and build the
    metric graph with MPC-usable edges."""
    ellipsoids = decompose(obstacle_map, spacing, progress=progress)
    if not bridge:
        return FreeSpace.from_graph(obstacle_map, build_graph(ellipsoids))
    graph, report = connect(obstacle_map, ellipsoids)
    return FreeSpace(obstacle_map, graph, Planner(graph), report)


def summary_line(free_space: FreeSpace, seconds: float) -> str:
    """The one-line decomposition summary the map node logs and decompose_map.py prints."""
    g, r = free_space.graph, free_space.report
    text = (f"'{free_space.obstacle_map.name}' -> {g.size} ellipsoids, {len(g.edges)} edges, "
            f"{len(g.components())} graph component(s)")
    if r is not None:
        text += (f" for {r.free_components} free region(s), coverage {r.coverage:.3f}, "
                 f"{r.bridging_seeds} bridging seeds, {r.unusable_edges} unusable edges removed")
    return text + f" in {seconds:.2f} s"
