"""Every graph edge is usable by the MPC: a tracker crosses it in closed loop (tracker_mpc core, no ROS).

For an edge (i, j) the controller gets a two-ellipsoid graph holding only E_i,
E_j and that edge, starts deep in E_i and is sent to the centre of E_j: it must
reach E_j (level <= MPC_EDGE_LEVEL) with every RK4 substep inside E_i or E_j.
The default suite checks the 6 edges of jagged with the thinnest overlap;
the slow suite checks every edge of spiral.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.graph import Edge, build_graph, tightened
from ellipsoid_map.intersection import contact_function_max_many
from ellipsoid_map.map_loading import load_map
from ellipsoid_map.mpc_levels import MPC_EDGE_LEVEL
from ellipsoid_map.planning import Planner
from tracker_mpc.closed_loop import run_closed_loop, static_target
from tracker_mpc.controller import ControllerConfig, TrackerController
from tracker_mpc.nlp import MpcConfig, MpcNlp

CONFIG = ControllerConfig(mpc=MpcConfig(codegen=False))
def ticks_for(distance_m: float) -> int:
    """Time to drive ``distance_m`` at 1 m/s plus 6 s to turn and accelerate (ticks of 0.125 s)."""
    return int(math.ceil((distance_m + 6.0) / 0.125))


@pytest.fixture(scope="module")
def nlp() -> MpcNlp:
    return MpcNlp(CONFIG.mpc)


def follow_edge(fs: FreeSpace, edge: Edge, nlp: MpcNlp) -> tuple[int | None, float]:
    """(first tick the tracker is in E_j at the MPC level or None, worst substep level in the pair up
    to that tick).  Only the crossing is checked: what the controller does afterwards, alone with
    two ellipsoids and a viewpoint at the centre of a possibly tiny E_j, is not this test's concern."""
    ei, ej = fs.ellipsoids[edge.i], fs.ellipsoids[edge.j]
    pair = build_graph([ei, ej], warn=False)
    assert len(pair.edges) == 1, "the edge must be rebuilt from its two ellipsoids alone"
    away = ei.center - edge.point
    norm = math.sqrt(float(away @ ei.shape @ away)) or 1.0
    start = ei.center + 0.5 * away / norm  # level 0.25 in E_i, on the far side from E_j
    heading = math.atan2(edge.point[1] - start[1], edge.point[0] - start[0])
    toward = ej.center - edge.point
    eta = math.atan2(toward[1], toward[0]) if np.linalg.norm(toward) > 1e-9 else heading
    goal = ej.center - CONFIG.mpc.view_distance_m * np.array([math.cos(eta), math.sin(eta)])
    ctl = TrackerController(CONFIG, Planner(pair), nlp)
    ticks = ticks_for(float(np.linalg.norm(ej.center - start)))
    log = run_closed_loop(ctl, np.array([start[0], start[1], heading, 0.0, 0.0]), static_target(goal, eta), ticks)
    states = np.array(log.states)[:, :2]
    inside = np.flatnonzero(ej.level(states) <= MPC_EDGE_LEVEL)
    until = int(inside[0]) if inside.size else len(states) - 1
    assert not fs.obstacle_map.in_obstacle(states[: until + 1]).any()
    return (until if inside.size else None), max(log.max_level[: max(until, 1)])


def thinnest_edges(fs: FreeSpace, count: int) -> list[Edge]:
    """The edges whose tightened pair overlaps least (largest contact function value, still <= 1)."""
    pairs = [(tightened(fs.ellipsoids[e.i], MPC_EDGE_LEVEL), tightened(fs.ellipsoids[e.j], MPC_EDGE_LEVEL))
             for e in fs.graph.edges]
    contact = contact_function_max_many(pairs)
    assert np.all(contact <= 1.0 + 1e-9), "an edge whose tightened pair does not overlap"
    return [fs.graph.edges[k] for k in np.argsort(-contact)[:count]]


def check_edges(fs: FreeSpace, edges: list[Edge], nlp: MpcNlp) -> None:
    failed = []
    for edge in edges:
        tick, worst = follow_edge(fs, edge, nlp)
        assert worst <= 1.0 + 1e-9, f"edge ({edge.i}, {edge.j}): left the pair (level {worst:.6f})"
        if tick is None:
            failed.append((edge.i, edge.j))
    assert not failed, f"edges the tracker could not cross in time: {failed}"


def test_thinnest_edges_of_jagged_are_followed(nlp: MpcNlp) -> None:
    fs = build_free_space(load_map("jagged"))
    check_edges(fs, thinnest_edges(fs, 6), nlp)


@pytest.mark.slow
def test_every_edge_of_spiral_is_followed(nlp: MpcNlp) -> None:
    fs = build_free_space(load_map("spiral"))
    check_edges(fs, fs.graph.edges, nlp)
