"""`coordinator` node: lockstep target assignment, visit events and the static partition.

Waits for the map (MapListener), builds the core, logs "ready", then
subscribes to /tracker_<i>/odom, /targets/poses and /targets/viewpoints.
Tick k is processed once poses k and viewpoints k are in and the odometry k
of every tracker the world holds live at k (/world/live_trackers; a world
without that topic: every tracker live at k - 1, at the first tick every
tracker) is in, or odom_grace_s wall seconds after poses and viewpoints k
were in, or at once when a newer tick has all its odometry.  It publishes /tracker_<i>/assignment
[k, ids in visit order...] for every tracker (empty for trackers not live)
and one /coordinator/visits event per (tracker, target) in the viewing cone.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import Int32MultiArray

from ellipsoid_map.codec import qos, sim_time
from ellipsoid_map.codec.coordinator_msgs import encode_assignment, encode_partition, encode_visit
from ellipsoid_map.codec.world_msgs import (
    LIVE_TRACKERS_TOPIC,
    decode_live_trackers,
    decode_odom,
    decode_target_poses,
    decode_viewpoints,
)
from ellipsoid_map.errors import ConfigError
from ellipsoid_map.free_space import FreeSpace
from ellipsoid_map.map_listener import MapListener
from ellipsoid_map.ros_main import run_node
from ellipsoid_map.ros_params import declare_checked

from .assignment import Method
from .core import CoordinatorConfig, CoordinatorCore, TickResult, TrackerFix
from .liveness import NEVER, awaited_odometry
from .visits import DEFAULT_VISIT_RULE

NODE_NAME = "coordinator"

# name -> (default, description); floats accept ints from a params YAML (dynamic typing, checked here)
PARAMETERS: dict[str, tuple[object, str]] = {
    "method": ("dynamic-ellipsoid", "dynamic-ellipsoid | static-ellipsoid | static-voronoi | dynamic-voronoi"),
    "seed": (0, "run seed; fixes the first k-center centre"),
    "num_trackers": (4, "number of trackers (topics /tracker_0 .. /tracker_<N-1>)"),
    "num_targets": (15, "number of targets (entries of /targets/poses)"),
    "w_staleness_mps": (8.0, "staleness weight of the visit order h = D-hat - w (t_now - t_seen), m/s"),
    "r_max_m": (2.0, "viewing cone radius, m"),
    "view_half_angle_deg": (30.0, "viewing cone half opening angle, degrees"),
    "visit_rule": (DEFAULT_VISIT_RULE, "which cone entries count: current | assigned | any (coordinator/visits.py)"),
    "odom_timeout_s": (0.5, "a tracker without odometry for longer than this (sim s) is not live"),
    "odom_grace_s": (0.2, "wall seconds to wait for the odometry of trackers live at the previous tick"),
}
FLOAT_PARAMETERS = {"w_staleness_mps", "r_max_m", "view_half_angle_deg", "odom_timeout_s", "odom_grace_s"}


def config_from_values(values: dict[str, object]) -> tuple[CoordinatorConfig, float]:
    """(core config, odom grace in wall s) from the parameter values; ConfigError on a bad value."""
    config = CoordinatorConfig(
        method=Method.parse(str(values["method"])),
        seed=int(values["seed"]),  # type: ignore[call-overload]
        num_trackers=int(values["num_trackers"]),  # type: ignore[call-overload]
        num_targets=int(values["num_targets"]),  # type: ignore[call-overload]
        dt_s=sim_time.DT_S,
        w_staleness_mps=float(values["w_staleness_mps"]),  # type: ignore[arg-type]
        r_max_m=float(values["r_max_m"]),  # type: ignore[arg-type]
        view_half_angle_rad=math.radians(float(values["view_half_angle_deg"])),  # type: ignore[arg-type]
        odom_timeout_s=float(values["odom_timeout_s"]),  # type: ignore[arg-type]
        visit_rule=str(values["visit_rule"]),
    )
    grace_s = float(values["odom_grace_s"])  # type: ignore[arg-type]
    if not grace_s >= 0:
        raise ConfigError(f"parameter odom_grace_s: {grace_s} must not be negative")
    return config, grace_s


@dataclass
class _TickInputs:
    target_xy: np.ndarray | None = None
    eta: np.ndarray | None = None
    complete_since: float | None = None  # wall time (monotonic) when poses and viewpoints were both in


@dataclass
class _OdomBuffer:
    """Newest tracker positions by tick (a few ticks kept; liveness needs only the newest)."""

    by_tick: dict[int, np.ndarray] = field(default_factory=dict)

    def newest_at_or_before(self, tick: int) -> tuple[int, np.ndarray] | None:
        ticks = [t for t in self.by_tick if t <= tick]
        if not ticks:
            return None
        t = max(ticks)
        return t, self.by_tick[t]

    def prune_before(self, tick: int) -> None:
        newest = self.newest_at_or_before(tick)
        self.by_tick = {t: xy for t, xy in self.by_tick.items() if t >= tick or (newest and t == newest[0])}


class CoordinatorNode(Node):
    def __init__(self, context: Context):
        super().__init__(NODE_NAME, context=context)
        values = {name: self._declare(name, default, text) for name, (default, text) in PARAMETERS.items()}
        self._config, self._grace_s = config_from_values(values)
        self._core: CoordinatorCore | None = None
        self._inputs: dict[int, _TickInputs] = {}
        self._odom = [_OdomBuffer() for _ in range(self._config.num_trackers)]
        self._last_tick = -1
        self._was_live = np.zeros(self._config.num_trackers, dtype=bool)
        self._world_live: dict[int, list[int]] = {}  # tick -> trackers the world holds live
        self._world_reports_live = False
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._map_listener = MapListener(self, self._on_map)
        self.get_logger().info(f"{NODE_NAME} waiting for the map (method {self._config.method.value})")

    def _declare(self, name: str, default: object, description: str) -> object:
        return declare_checked(self, name, default, description, is_float=name in FLOAT_PARAMETERS)

    # -- start-up --------------------------------------------------------------------------------

    def _on_map(self, free_space: FreeSpace) -> None:
        cfg = self._config
        self._core = CoordinatorCore(cfg, free_space.graph, free_space.planner)
        self._assignment_pubs = [
            self.create_publisher(Int32MultiArray, f"/tracker_{i}/assignment", qos.LOCKSTEP)
            for i in range(cfg.num_trackers)
        ]
        self._visits_pub = self.create_publisher(Int32MultiArray, "/coordinator/visits", qos.RELIABLE)
        partition_pub = self.create_publisher(Int32MultiArray, "/coordinator/partition", qos.LATCHED)
        partition_pub.publish(encode_partition(self._core.partition))
        self._partition_pub = partition_pub  # kept alive: it serves the latched message to late joiners
        self._subscribe_lockstep()
        # One-shot, armed only while a tick waits for the odometry of a live tracker.
        self._grace_timer = self.create_timer(1.0, self._on_grace, clock=self._wall, autostart=False)
        regions = self._core.assigner.regions
        centres = "" if regions is None else f", k-center ellipsoids {regions.centers.tolist()}"
        self.get_logger().info(
            f"{NODE_NAME} ready: method {cfg.method.value}, {cfg.num_trackers} trackers, "
            f"{cfg.num_targets} targets{centres}"
        )

    def _subscribe_lockstep(self) -> None:
        for i in range(self._config.num_trackers):
            self.create_subscription(
                Odometry, f"/tracker_{i}/odom", lambda msg, i=i: self._on_odom(i, msg), qos.LOCKSTEP  # type: ignore[misc]
            )
        self.create_subscription(PoseArray, "/targets/poses", self._on_poses, qos.LOCKSTEP)
        self.create_subscription(PoseArray, "/targets/viewpoints", self._on_viewpoints, qos.LOCKSTEP)
        self.create_subscription(Int32MultiArray, LIVE_TRACKERS_TOPIC, self._on_live, qos.LOCKSTEP)

    # -- inputs ----------------------------------------------------------------------------------

    def _on_odom(self, tracker: int, msg: Odometry) -> None:
        tick, state = decode_odom(msg)
        self._odom[tracker].by_tick[tick] = np.asarray(state[:2], dtype=np.float64)
        self._try_process()

    def _on_poses(self, msg: PoseArray) -> None:
        tick, positions, _headings = decode_target_poses(msg)
        if tick > self._last_tick:
            self._tick_inputs(tick).target_xy = np.asarray(positions, dtype=np.float64)
        self._try_process()

    def _on_viewpoints(self, msg: PoseArray) -> None:
        tick, _viewpoints, eta = decode_viewpoints(msg)
        if tick > self._last_tick:
            self._tick_inputs(tick).eta = np.asarray(eta, dtype=np.float64)
        self._try_process()

    def _on_live(self, msg: Int32MultiArray) -> None:
        tick, live = decode_live_trackers(msg)
        self._world_reports_live = True
        if tick > self._last_tick:
            self._world_live[tick] = live
        self._try_process()

    def _tick_inputs(self, tick: int) -> _TickInputs:
        return self._inputs.setdefault(tick, _TickInputs())

    # -- processing ------------------------------------------------------------------------------

    def _newest_odom_ticks(self, tick: int) -> np.ndarray:
        newest = [buf.newest_at_or_before(tick) for buf in self._odom]
        return np.array([n[0] if n is not None else NEVER for n in newest], dtype=np.int64)

    def _odom_complete(self, tick: int) -> bool:
        cfg = self._config
        expected = awaited_odometry(cfg.num_trackers, tick, self._world_live, self._world_reports_live,
                                    self._newest_odom_ticks(tick - 1), cfg.odom_timeout_ticks, self._last_tick < 0)
        return expected is not None and all(tick in self._odom[i].by_tick for i in np.flatnonzero(expected))

    def _try_process(self) -> None:
        if self._core is None:
            return
        now = time.monotonic()
        complete = sorted(
            t for t, inp in self._inputs.items() if inp.target_xy is not None and inp.eta is not None
        )
        for k, tick in enumerate(complete):
            inputs = self._inputs[tick]
            if inputs.complete_since is None:
                inputs.complete_since = now
            # A newer tick with its odometry in: do not hold this one back.  (Targets alone do not count:
            # the world publishes tick k+1's targets as soon as tick k is out.)
            superseded = any(self._odom_complete(t) for t in complete[k + 1 :])
            waited_out = now - inputs.complete_since >= self._grace_s
            if not (superseded or waited_out or self._odom_complete(tick)):
                left_s = self._grace_s - (now - inputs.complete_since)
                self._grace_timer.timer_period_ns = max(int(left_s * 1e9), 1_000_000)
                self._grace_timer.reset()
                return
            self._grace_timer.cancel()
            self._process(tick, inputs)

    def _on_grace(self) -> None:
        self._grace_timer.cancel()
        self._try_process()

    def _process(self, tick: int, inputs: _TickInputs) -> None:
        assert self._core is not None and inputs.target_xy is not None and inputs.eta is not None
        fixes: list[TrackerFix | None] = []
        for buf in self._odom:
            newest = buf.newest_at_or_before(tick)
            fixes.append(None if newest is None else TrackerFix(odom_tick=newest[0], xy=newest[1]))
        result = self._core.step(tick, fixes, inputs.target_xy, inputs.eta)
        self._publish(result)
        self._log_liveness(result, fixes)
        self._last_tick = tick
        self._inputs = {t: inp for t, inp in self._inputs.items() if t > tick}
        self._world_live = {t: ids for t, ids in self._world_live.items() if t > tick}
        for buf in self._odom:
            buf.prune_before(tick)

    def _publish(self, result: TickResult) -> None:
        for pub, targets in zip(self._assignment_pubs, result.assignments):
            pub.publish(encode_assignment(result.tick, targets))
        for tracker, target in result.visits:
            self._visits_pub.publish(encode_visit(result.tick, tracker, target))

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
