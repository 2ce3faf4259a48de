"""One coordinator tick, without ROS: liveness, visits, t_seen, assignment, visit order.

Order within tick k: the trackers live at k are found from their newest
odometry; visits are detected with the trackers whose odometry is from tick
k itself (a stale position detects nothing) and stamp t_seen = k dt; then
every target is given to one live tracker (assignment.Assigner) and each
tracker's targets are ordered by the staleness heuristic (visit_order).
The D-hat tracker -> target matrix is computed once per tick and serves both
the dynamic-ellipsoid assignment and the visit order (all four methods order
visits by D-hat: the methods differ only in who owns a target).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ellipsoid_map.errors import ConfigError
from ellipsoid_map.viewing_cone import DEFAULT_HALF_ANGLE_RAD, DEFAULT_R_MAX_M

from .assignment import Assigner, GraphLike, Method, PlannerLike, partition_for_drawing
from .dhat import anchored
from .liveness import NEVER, live_mask, timeout_ticks
from .visit_order import DEFAULT_W_STALENESS_MPS, SeenTimes, visit_orders
from .visits import DEFAULT_VISIT_RULE, check_visit_rule, counted_visits, detect_visits

DEFAULT_ODOM_TIMEOUT_S = 0.5


@dataclass(frozen=True)
class CoordinatorConfig:
    method: Method
    seed: int
    num_trackers: int
    num_targets: int
    dt_s: float
    w_staleness_mps: float = DEFAULT_W_STALENESS_MPS
    r_max_m: float = DEFAULT_R_MAX_M
    view_half_angle_rad: float = DEFAULT_HALF_ANGLE_RAD
    odom_timeout_s: float = DEFAULT_ODOM_TIMEOUT_S
    visit_rule: str = DEFAULT_VISIT_RULE

    def __post_init__(self) -> None:
        check_visit_rule(self.visit_rule)
        checks = [
            ("num_trackers", self.num_trackers, self.num_trackers >= 1, "must be at least 1"),
            ("num_targets", self.num_targets, self.num_targets >= 0, "must not be negative"),
            ("dt_s", self.dt_s, self.dt_s > 0, "must be positive"),
            ("w_staleness_mps", self.w_staleness_mps, self.w_staleness_mps >= 0, "must not be negative"),
            ("r_max_m", self.r_max_m, self.r_max_m > 0, "must be positive"),
            (
                "view_half_angle_deg",
                math.degrees(self.view_half_angle_rad),
                0 < self.view_half_angle_rad <= math.pi,
                "must be in (0, 180]",
            ),
            ("odom_timeout_s", self.odom_timeout_s, self.odom_timeout_s >= 0, "must not be negative"),
        ]
        for name, value, ok, why in checks:
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"parameter {name}: {value} is not a finite number")
            if not ok:
                raise ConfigError(f"parameter {name}: {value} {why}")

    @property
    def odom_timeout_ticks(self) -> int:
        return timeout_ticks(self.odom_timeout_s, self.dt_s)


@dataclass(frozen=True)
class TrackerFix:
    """Newest odometry of one tracker at or before the tick being processed."""

    odom_tick: int
    xy: np.ndarray


@dataclass(frozen=True)
class TickResult:
    tick: int
    live: np.ndarray  # (N,) bool
    owner_of_target: np.ndarray  # (M,) tracker index, -1 only if no tracker is live
    assignments: list[list[int]]  # per tracker: its targets in visit order (empty if not live)
    visits: list[tuple[int, int]]  # (tracker, target) pairs in the viewing cone at this tick that count (visit_rule)


class CoordinatorCore:
    def __init__(self, config: CoordinatorConfig, graph: GraphLike, planner: PlannerLike):
        self.config = config
        self._planner = anchored(planner)  # the same D-hat, over anchors only (dhat.py)
        self.assigner = Assigner(config.method, graph, self._planner, config.num_trackers, config.seed)
        self.seen = SeenTimes(config.num_targets)
        self.partition = partition_for_drawing(self.assigner.regions, len(graph.ellipsoids))
        # the assignment each tracker follows while tick k is measured: the one computed at k-1
        self._following: list[list[int]] = [[] for _ in range(config.num_trackers)]

    def step(
        self, tick: int, fixes: list[TrackerFix | None], target_xy: np.ndarray, eta_angles: np.ndarray
    ) -> TickResult:
        cfg = self.config
        if len(fixes) != cfg.num_trackers:
            raise ConfigError(f"coordinator: {len(fixes)} tracker fixes for num_trackers = {cfg.num_trackers}")
        target_xy = np.asarray(target_xy, dtype=np.float64)
        if target_xy.shape[0] != cfg.num_targets:
            raise ConfigError(
                f"parameter num_targets: {cfg.num_targets}, but tick {tick} has {target_xy.shape[0]} targets"
            )
        dim = target_xy.shape[1] if target_xy.ndim == 2 else 2
        n = cfg.num_trackers
        last = np.array([f.odom_tick if f is not None else NEVER for f in fixes], dtype=np.int64)
        tracker_xy = np.array([f.xy if f is not None else np.full(dim, np.nan) for f in fixes], dtype=np.float64)
        live = live_mask(last, tick, cfg.odom_timeout_ticks)
        fresh = last == tick

        in_cone = detect_visits(
            tracker_xy, fresh, target_xy, eta_angles, cfg.r_max_m, cfg.view_half_angle_rad
        )
        visits = counted_visits(in_cone, self._following, cfg.visit_rule)
        t_now = tick * cfg.dt_s
        self.seen.mark((j for _, j in visits), t_now)

        dhat = np.full((n, target_xy.shape[0]), np.inf)
        if live.any() and target_xy.shape[0] > 0:
            dhat[live] = np.asarray(self._planner.distance_matrix(tracker_xy[live], target_xy))
        owners = self.assigner.owners(tracker_xy, live, target_xy, dhat)
        ages = self.seen.ages_s(t_now)
        assignments = visit_orders(owners, dhat, ages, cfg.w_staleness_mps)
        self._following = [list(a) for a in assignments]
        return TickResult(tick=tick, live=live, owner_of_target=owners, assignments=assignments, visits=visits)
