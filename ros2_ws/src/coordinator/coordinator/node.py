"""`coordinator` node: lockstep target assignment, visit events and the static partition.

Waits for the map (MapListener), builds the core, logs "ready", then
subscribes to /tracker_<i>/odom, /targets/poses, /targets/viewpoints and
/world/live_trackers.  Decoded messages go to `coordinator.lockstep.TickAssembly`
(which tick is processed when); for each processed tick the node publishes one
/coordinator/assignments message with every tracker's targets in visit order (empty for
trackers not live; the trackers read theirs from it), /tracker_<i>/assignment [k, ids...] for each
tracker whose list changed (and at its first tick; latched, so a late subscriber gets the current
one) and, on a tick with visits, one /coordinator/visits message holding every
(tracker, target) pair in the viewing cone that counts, logs liveness changes, and runs the one-shot odometry grace timer.
Every TICK_TIME_EVERY ticks it logs its tick time so far (`tick time over N ticks: median ...`): wall
and CPU time of the callback that completed a tick, from the message's decoding to the last message
published (scripts/bench_scale.py reads the last such line; the wall time includes waiting for a core).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from functools import partial
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import Int32MultiArray

from ellipsoid_map.free_space import FreeSpace
from monitoring_common import contract as c
from monitoring_common.codec import qos, sim_time
from monitoring_common.codec.coordinator_msgs import (
    encode_assignment_cdr,
    encode_assignments_cdr,
    encode_partition,
    encode_visits_cdr,
)
from monitoring_common.codec.world_msgs import (
    decode_live_trackers_cdr,
    decode_odom_cdr,
    decode_pose_array_cdr,
)
from monitoring_common.lean_executor import defer_or_run
from monitoring_common.map_listener import MapListener
from monitoring_common.ros_main import run_node
from monitoring_common.ros_params import R_MAX_M, VIEW_HALF_ANGLE_DEG, VISIT_RULE, Param, checked, declare_all

from .assignment import METHODS, Method
from .core import (
    DEFAULT_ODOM_TIMEOUT_S,
    DEFAULT_W_STALENESS_MPS,
    CoordinatorConfig,
    CoordinatorCore,
    TickResult,
    TrackerFix,
)
from .lockstep import TickAssembly

NODE_NAME = "coordinator"

PARAMS: tuple[Param, ...] = (
    Param("method", Method.DYNAMIC_ELLIPSOID.value, "Assignment method.", choices=METHODS),
    Param("seed", 0, "Run seed; fixes the first k-center centre."),
    Param("num_trackers", 4, "Number of trackers (topics /tracker_0 .. /tracker_<N-1>).", min=1),
    Param("num_targets", 15, "Number of targets (entries of /targets/poses).", min=0),
    Param("w_staleness_mps", DEFAULT_W_STALENESS_MPS,
          "Staleness weight of the visit order h = D-hat - w (t_now - t_seen), m/s.", min=0.0),
    R_MAX_M,
    VIEW_HALF_ANGLE_DEG,
    VISIT_RULE,
    Param("odom_timeout_s", DEFAULT_ODOM_TIMEOUT_S,
          "A tracker without odometry for longer than this (sim s) is not live.", min=0.0),
    Param("odom_grace_s", 0.2, "Wall seconds to wait for the odometry of trackers live at the previous tick.",
          min=0.0),
)


def config_from_values(values: Mapping[str, Any]) -> tuple[CoordinatorConfig, float]:
    """(core config, odom grace in wall s) from the parameter values; ConfigError on a bad value."""
    p = checked(NODE_NAME, PARAMS, values)
    config = CoordinatorConfig(
        method=Method.parse(p["method"]),
        seed=p["seed"],
        num_trackers=p["num_trackers"],
        num_targets=p["num_targets"],
        dt_s=sim_time.DT_S,
        w_staleness_mps=p["w_staleness_mps"],
        r_max_m=p["r_max_m"],
        view_half_angle_rad=math.radians(p["view_half_angle_deg"]),
        odom_timeout_s=p["odom_timeout_s"],
        visit_rule=p["visit_rule"],
    )
    return config, p["odom_grace_s"]


TICK_TIME_EVERY = 80  # ticks (10 s of simulated time) between tick-time log lines


def _measured(callback: Callable[..., None]) -> Callable[..., None]:
    """An input callback whose wall time is recorded when it completed one or more ticks."""

    def run(self: CoordinatorNode, *args: Any) -> None:
        ticks, started, cpu = self._ticks_done, time.perf_counter(), time.thread_time()
        callback(self, *args)
        if self._ticks_done != ticks:
            self._record_tick_time(time.perf_counter() - started, time.thread_time() - cpu)

    return run


class CoordinatorNode(Node):
    def __init__(self, context: Context):
        super().__init__(NODE_NAME, context=context)
        values = declare_all(self, PARAMS, NODE_NAME)
        self._config, self._grace_s = config_from_values(values)
        self._was_live = np.zeros(self._config.num_trackers, dtype=bool)
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._ticks_done = 0
        self._tick_times: list[tuple[float, float]] = []  # (wall, CPU) s per completing callback (module doc)
        self._map_listener = MapListener(self, self._on_map)
        self.get_logger().info(f"{NODE_NAME} waiting for the map (method {self._config.method.value})")

    # -- start-up --------------------------------------------------------------------------------

    def _on_map(self, free_space: FreeSpace) -> None:
        cfg = self._config
        core = CoordinatorCore(cfg, free_space.graph, free_space.planner)
        self._assembly = TickAssembly(
            core, cfg.num_trackers, cfg.odom_timeout_ticks, self._grace_s, self._on_tick
        )
        self._assignments_pub = self.create_publisher(Int32MultiArray, c.ASSIGNMENTS, qos.LOCKSTEP)
        self._assignment_pubs = [
            self.create_publisher(Int32MultiArray, c.tracker_topic(i, c.ASSIGNMENT), qos.LATCHED)
            for i in range(cfg.num_trackers)
        ]
        self._last_sent: list[list[int] | None] = [None] * cfg.num_trackers  # per tracker, on its own topic
        self._visits_pub = self.create_publisher(Int32MultiArray, c.VISITS, qos.RELIABLE)
        partition_pub = self.create_publisher(Int32MultiArray, c.PARTITION, qos.LATCHED)
        partition_pub.publish(encode_partition(core.partition))
        self._partition_pub = partition_pub  # kept alive: it serves the latched message to late joiners
        self._subscribe_lockstep()
        # One-shot, armed only while a tick waits for the odometry of a live tracker.
        self._grace_timer = self.create_timer(1.0, self._on_grace, clock=self._wall, autostart=False)
        self._armed_for: float | None = None  # the TickAssembly deadline the grace timer is armed for
        regions = core.assigner.regions
        centres = "" if regions is None else f", k-center ellipsoids {regions.centers.tolist()}"
        self.get_logger().info(
            f"{NODE_NAME} ready: method {cfg.method.value}, {cfg.num_trackers} trackers, "
            f"{cfg.num_targets} targets{centres}"
        )

    def _subscribe_lockstep(self) -> None:
        for i in range(self._config.num_trackers):
            self.create_subscription(
                Odometry, c.tracker_topic(i, c.ODOM), lambda data, i=i: self._on_odom(i, data), qos.LOCKSTEP,  # type: ignore[misc]
                raw=True,
            )
        # Inputs and outputs as CDR bytes (codec *_cdr): no rclpy message objects per tick.
        self.create_subscription(PoseArray, c.TARGET_POSES, self._on_poses, qos.LOCKSTEP, raw=True)
        self.create_subscription(PoseArray, c.TARGET_VIEWPOINTS, self._on_viewpoints, qos.LOCKSTEP, raw=True)
        self.create_subscription(Int32MultiArray, c.LIVE_TRACKERS, self._on_live, qos.LOCKSTEP, raw=True)

    # -- inputs ----------------------------------------------------------------------------------

    @_measured
    def _on_odom(self, tracker: int, data: bytes) -> None:
        tick, state = decode_odom_cdr(data)
        self._waiting(self._assembly.on_odom(tracker, tick, state[:2].copy()))

    @_measured
    def _on_poses(self, data: bytes) -> None:
        tick, positions, _headings = decode_pose_array_cdr(data)
        self._waiting(self._assembly.on_poses(tick, positions))

    @_measured
    def _on_viewpoints(self, data: bytes) -> None:
        tick, _viewpoints, eta = decode_pose_array_cdr(data)
        self._waiting(self._assembly.on_viewpoints(tick, eta))

    @_measured
    def _on_live(self, data: bytes) -> None:
        tick, live = decode_live_trackers_cdr(data)
        self._waiting(self._assembly.on_live(tick, live))

    # -- processing (coordinator.lockstep) --------------------------------------------------------

    def _waiting(self, left_s: float | None) -> None:
        """Arm the one-shot grace timer while a tick waits for the odometry of a live tracker.

        Armed again only for a new deadline (a reset also wakes the executor's wait once)."""
        deadline = self._assembly.deadline if left_s is not None else None
        if deadline == self._armed_for:
            return
        self._armed_for = deadline
        if left_s is None:
            self._grace_timer.cancel()
            return
        self._grace_timer.timer_period_ns = max(int(left_s * 1e9), 1_000_000)
        self._grace_timer.reset()

    @_measured
    def _on_grace(self) -> None:
        self._grace_timer.cancel()
        self._armed_for = None
        self._waiting(self._assembly.poll())

    def _on_tick(self, result: TickResult, fixes: list[TrackerFix | None]) -> None:
        self._publish(result)
        self._log_liveness(result, fixes)
        self._ticks_done += 1

    def _record_tick_time(self, wall_s: float, cpu_s: float) -> None:
        self._tick_times.append((wall_s, cpu_s))
        if len(self._tick_times) % TICK_TIME_EVERY == 0:
            ms = 1e3 * np.asarray(self._tick_times)
            wall, cpu = (f"median {np.median(x):.2f} ms, p99 {np.percentile(x, 99):.2f} ms, max {x.max():.2f} ms"
                         for x in ms.T)
            self.get_logger().info(f"tick time over {len(ms)} ticks: {wall} (wall); CPU {cpu}")

    def _publish(self, result: TickResult) -> None:
        """The assignments now (the trackers wait for them); the rest when the executor is idle."""
        self._assignments_pub.publish(encode_assignments_cdr(result.tick, result.assignments))
        for i, targets in enumerate(result.assignments):
            if targets != self._last_sent[i]:
                defer_or_run(self, partial(self._assignment_pubs[i].publish, encode_assignment_cdr(result.tick, targets)))
                self._last_sent[i] = list(targets)
        if result.visits:
            tick, visits = result.tick, result.visits
            defer_or_run(self, lambda: self._visits_pub.publish(encode_visits_cdr(tick, visits)))

    def _log_liveness(self, result: TickResult, fixes: list[TrackerFix | None]) -> None:
        log = self.get_logger()
        for i in np.flatnonzero(result.live != self._was_live):
            if result.live[i]:
                log.info(f"tracker_{i} live at tick {result.tick}: it gets targets")
            else:
                fix = fixes[i]
                since = "none yet" if fix is None else f"last at tick {fix.odom_tick}"
                log.warning(
                    f"tracker_{i} not live at tick {result.tick} (odometry {since}): its targets go to the others"
                )
        self._was_live = result.live.copy()


def main(args: list[str] | None = None) -> int:
    return run_node(CoordinatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
