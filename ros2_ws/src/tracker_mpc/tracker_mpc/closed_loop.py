"""Closed-loop runs of one controller against the RK4 plant (no ROS): used by the tests and the benchmark.

Each tick the controller sees the plant state and the target(s), its command
is held for dt over ``substeps`` RK4 substeps, and every substep is checked:
its position must lie inside the union of the two ellipsoids the controller
used that tick, v and omega inside their bounds, the command inside its box.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ellipsoid_map.unicycle import integrate_unicycle_substeps, wrap_angle
from ellipsoid_map.viewing_cone import DEFAULT_HALF_ANGLE_RAD, DEFAULT_R_MAX_M, in_viewing_cone

from .controller import ControlResult, StepStats, TargetObservation, TrackerController

if TYPE_CHECKING:
    from ellipsoid_map.free_space import FreeSpace

FloatArray = NDArray[np.float64]
TargetsAt = Callable[[int], Sequence[TargetObservation]]


@dataclass
class ClosedLoopLog:
    states: list[FloatArray] = field(default_factory=list)  # plant state at each tick (first = start)
    accels: list[FloatArray] = field(default_factory=list)
    stats: list[StepStats] = field(default_factory=list)
    max_level: list[float] = field(default_factory=list)  # worst substep level in its tick's ellipsoid union
    bounds_ok: list[bool] = field(default_factory=list)  # v, omega and the command inside their boxes
    visit_tick: int | None = None  # first tick whose end state is in the first target's viewing cone

    @property
    def ticks(self) -> int:
        return len(self.accels)

    def solve_times_s(self) -> FloatArray:
        return np.array([s.solve_time_s for s in self.stats])

    def cpu_times_s(self) -> FloatArray:
        return np.array([s.cpu_time_s for s in self.stats])

    def iterations(self) -> NDArray[np.int64]:
        return np.array([s.iterations for s in self.stats])

    def ellipsoids_visited(self) -> list[int]:
        """Distinct first-constraint ellipsoids in the order the tracker used them."""
        out: list[int] = []
        for s in self.stats:
            if not out or out[-1] != s.ellipsoids[0]:
                out.append(s.ellipsoids[0])
        return list(dict.fromkeys(out))


def run_closed_loop(
    controller: TrackerController,
    start_state: FloatArray,
    targets_at: TargetsAt,
    ticks: int,
    substeps: int = 10,
    stop_on_visit: bool = False,
    visit_radius_m: float = DEFAULT_R_MAX_M,
    visit_half_angle_rad: float = DEFAULT_HALF_ANGLE_RAD,
    on_tick: Callable[[int, ControlResult], None] | None = None,
    wrap_heading: bool = True,
) -> ClosedLoopLog:
    """Run ``ticks`` ticks (or until the first target's viewing cone is reached, with ``stop_on_visit``).

    With ``wrap_heading`` the controller sees theta wrapped to [-pi, pi), as
    odometry delivers it (the plant itself is continuous).
    """
    lim = controller.config.mpc.limits
    ells = controller.planner.graph.ellipsoids
    dt = controller.config.mpc.dt_s
    log = ClosedLoopLog()
    x = np.asarray(start_state, dtype=np.float64).copy()
    log.states.append(x.copy())
    for k in range(ticks):
        targets = list(targets_at(k))
        seen = x.copy()
        if wrap_heading:
            seen[2] = wrap_angle(seen[2])
        result = controller.step(seen, targets)
        controller.nlp.replenish()  # as the node does after publishing: off the measured solve time
        path = integrate_unicycle_substeps(x, result.accel, dt, substeps, lim)
        e1, e2 = result.stats.ellipsoids
        levels = np.minimum(ells[e1].level(path[:, :2]), ells[e2].level(path[:, :2]))
        log.accels.append(result.accel.copy())
        log.stats.append(result.stats)
        log.max_level.append(float(levels.max()))
        log.bounds_ok.append(
            lim.control_within(result.accel) and all(lim.state_within(w, 1e-9) for w in path)
        )
        if on_tick is not None:
            on_tick(k, result)
        x = path[-1]
        log.states.append(x.copy())
        if targets and log.visit_tick is None:
            t_next = list(targets_at(k + 1))[0] if targets else None
            if t_next is not None and bool(
                in_viewing_cone(x[:2], t_next.position, t_next.eta_rad, visit_radius_m, visit_half_angle_rad)
            ):
                log.visit_tick = k + 1
                if stop_on_visit:
                    break
    return log


def static_target(position: FloatArray, eta_rad: float) -> TargetsAt:
    """A goal that does not move: the tracker is done when it is in its viewing cone."""
    obs = TargetObservation(np.asarray(position, dtype=np.float64), 0.0, float(eta_rad), 0.0)
    return lambda _tick: [obs]


def straight_moving_target(start: FloatArray, heading_rad: float, speed_mps: float, eta_offset_rad: float,
                           dt_s: float) -> TargetsAt:
    """A target gliding along a straight line (for viewing-cone tests); eta = heading + offset."""
    p0 = np.asarray(start, dtype=np.float64)
    direction = np.array([np.cos(heading_rad), np.sin(heading_rad)])

    def at(tick: int) -> list[TargetObservation]:
        pos = p0 + speed_mps * dt_s * tick * direction
        return [TargetObservation(pos, heading_rad, heading_rad + eta_offset_rad, speed_mps)]

    return at


def start_goal_pairs(
    free_space: FreeSpace, seed: int, count: int, min_ellipsoids: int = 5
) -> list[tuple[FloatArray, FloatArray, float, float]]:
    """Free start/goal pairs whose planned route crosses at least ``min_ellipsoids`` ellipsoids,
    each with a random start heading and viewing direction (the closed-loop tests' and the
    benchmark's scenario generator; deterministic for a seed)."""
    rng = np.random.default_rng(seed)
    out: list[tuple[FloatArray, FloatArray, float, float]] = []
    planner = free_space.planner
    while len(out) < count:
        a, b = free_space.obstacle_map.sample_free(rng, 2, margin=0.5)
        if not (planner.containing(a).size and planner.containing(b).size):
            continue
        if len(planner.plan(a, b).ellipsoids) >= min_ellipsoids:
            out.append((a, b, float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(-np.pi, np.pi))))
    return out
