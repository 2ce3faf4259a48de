"""The `world` node: owns /clock, steps the World in lockstep with the trackers (docs/architecture.md §3).

Thin: parameters -> `WorldConfig`, map from the map node's latched topics (`MapListener`), messages
via `monitoring_common.codec.world_msgs`, protocol bookkeeping in `target_sim.lockstep`.  All waiting
uses a steady wall clock (never ROS time: this node is the source of simulation time).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from geometry_msgs.msg import AccelStamped, PoseArray
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.node import Node
from rclpy.timer import Timer
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Int32MultiArray, String

from monitoring_common import contract as c
from monitoring_common.codec import qos, sim_time, world_msgs
from monitoring_common.lean_executor import defer_or_run
from monitoring_common.map_listener import MapListener
from monitoring_common.ros_main import exit_process, run_node
from monitoring_common.ros_params import (
    R_MAX_M,
    VIEW_DISTANCE_M,
    VIEW_HALF_ANGLE_DEG,
    VISIT_RULE,
    Param,
    checked,
    declare_all,
)

from .config import TargetMotionConfig, WorldConfig, poses_from_flat
from .lockstep import EventKind, LockstepGate, RealtimeHold, TrackerEvent
from .world import World

NODE_NAME = "world"
# After the command timeout, one more short wait before declaring misses: if this process itself
# was stalled (CPU load, a blocking publish), the timer and the late-processed commands become
# ready together and rclpy runs timers first; the extra executor turn lets those commands count.
TIMEOUT_GRACE_S = 0.02
# Lockstep end: wall seconds from the last tick's last command (and the deferred publications after it) to the
# shutdown, for the messages in flight to reach their subscribers. Fast DDS acknowledges a reliable sample
# only on its next heartbeat, so waiting for acknowledgements (Publisher.wait_for_all_acked) took 0.05-0.5 s.
DELIVERY_S = 0.1


_MOTION = TargetMotionConfig()
_WORLD = WorldConfig(num_trackers=1, num_targets=1, seed=0)  # the model defaults

PARAMS: tuple[Param, ...] = (
    # Shared run parameters (params YAML under /**).
    Param("map_file", "", "Map name or file (recorded in /run/config; the map comes from /map/*)."),
    Param("lattice_spacing", 0.0,
          "Decomposition lattice spacing in m, 0 = adapted (recorded in /run/config)."),
    Param("num_trackers", 1, "Number of tracker plants N.", min=0),
    Param("num_targets", 1, "Number of targets M.", min=0),
    Param("seed", 0, "Seed of the one random generator (initial poses, destinations)."),
    Param("method", "", "Assignment method (recorded in /run/config)."),
    Param("duration_s", 60.0, "Simulated duration; the world then logs 'finished' and exits 0.",
          min=0.0, min_open=True),
    # Lockstep.
    Param("cmd_timeout_s", 2.0, "Wall seconds to wait for each live tracker's cmd_accel k.",
          min=0.0, min_open=True),
    Param("startup_timeout_s", 120.0, "Wall seconds to wait for the commands of tick 0.",
          min=0.0, min_open=True),
    Param("lost_after", 3, "Consecutive missed ticks after which a tracker is lost.", min=1),
    Param("realtime", False, "Advance at wall rate with the newest command of each tracker."),
    Param("realtime_rate", 1.0, "Realtime mode: simulated seconds per wall second.", min=0.0, min_open=True),
    Param("progress_period_s", 10.0, "Simulated seconds between progress log lines.", min=0.0, min_open=True),
    Param("finish_linger_s", 0.5, "Wall seconds at most to stay up after 'finished' (message delivery; lockstep: "
          f"until every live tracker answered the last tick, then {DELIVERY_S:g} s)."),
    # World model.
    Param("plant_substeps", _WORLD.plant_substeps, "RK4 substeps per tick of the tracker plants.", min=1),
    Param("initial_margin_m", _WORLD.initial_margin_m,
          "Clearance of random initial positions from obstacles and bounds.", min=0.0),
    VIEW_DISTANCE_M,
    # The coordinator's viewing cone and visit rule, declared here so /run/config records them for the scorer.
    R_MAX_M,
    VIEW_HALF_ANGLE_DEG,
    VISIT_RULE,
    Param("eta_offsets_rad", None, "eta = heading + offset: unset -> 0, one value -> all, or M.",
          kind="float[]"),
    Param("tracker_initial_poses", None, "Flat [x, y, theta] per tracker; unset -> random (seed).",
          kind="float[]"),
    Param("target_initial_poses", None, "Flat [x, y, heading] per target; unset -> random (seed).",
          kind="float[]"),
    Param("tracker_start_seed", _WORLD.tracker_start_seed,
          "-1: random tracker starts from seed; >= 0: from this seed (fixed starts).", min=-1),
    Param("target_speed_mps", _MOTION.speed_mps, "Constant target speed.", min=0.0),
    Param("target_heading_kp", _MOTION.heading_kp, "PD heading controller: proportional gain (1/s)."),
    Param("target_heading_kd", _MOTION.heading_kd, "PD heading controller: derivative gain."),
    Param("target_max_turn_rate_rps", _MOTION.max_turn_rate_rps, "Target turn-rate bound.",
          min=0.0, min_open=True),
    Param("waypoint_tolerance_m", _MOTION.waypoint_tolerance_m,
          "A target reaches a waypoint within this distance.",
          min=0.0, min_open=True),
    Param("destination_margin_m", _MOTION.destination_margin_m,
          "Clearance of target destinations from obstacles and bounds.", min=0.0),
)


def check_values(values: Mapping[str, Any]) -> dict[str, Any]:
    """The world's parameter values checked against PARAMS (types, ranges); ConfigError on a bad value."""
    return checked(NODE_NAME, PARAMS, values)


def world_config(p: Mapping[str, Any]) -> WorldConfig:
    """The WorldConfig of these parameter values (PARAMS names); ConfigError on a bad value."""
    n, m = int(p["num_trackers"]), int(p["num_targets"])
    return WorldConfig(
        num_trackers=n,
        num_targets=m,
        seed=int(p["seed"]),
        dt_s=sim_time.DT_S,
        plant_substeps=int(p["plant_substeps"]),
        initial_margin_m=float(p["initial_margin_m"]),
        view_distance_m=float(p["view_distance_m"]),
        eta_offsets_rad=tuple(p["eta_offsets_rad"] or ()),
        tracker_initial_poses=poses_from_flat(
            "tracker_initial_poses", p["tracker_initial_poses"] or (), n
        ),
        target_initial_poses=poses_from_flat("target_initial_poses", p["target_initial_poses"] or (), m),
        tracker_start_seed=int(p["tracker_start_seed"]),
        targets=TargetMotionConfig(
            speed_mps=float(p["target_speed_mps"]),
            heading_kp=float(p["target_heading_kp"]),
            heading_kd=float(p["target_heading_kd"]),
            max_turn_rate_rps=float(p["target_max_turn_rate_rps"]),
            waypoint_tolerance_m=float(p["waypoint_tolerance_m"]),
            destination_margin_m=float(p["destination_margin_m"]),
        ),
    )


def _steady_clock() -> Clock:
    return Clock(clock_type=ClockType.STEADY_TIME)


class WorldNode(Node):
    """The world. ``held``: made ahead of the run (monitoring_bringup.node_host --held), it takes the map and
    builds the world but sends tick 0 only once `start` is called."""

    def __init__(self, context: Context, held: bool = False) -> None:
        super().__init__(NODE_NAME, context=context)
        self._held = held
        self._started = False
        self._p = self._declare_parameters()
        self._cfg = self._world_config()
        n = self._cfg.num_trackers
        self._dt_s = self._cfg.dt_s
        self._total_ticks = int(round(self._p["duration_s"] / self._dt_s))
        self._progress_every = max(1, int(round(self._p["progress_period_s"] / self._dt_s)))
        self._world: World | None = None
        self._waiting = False
        self._in_grace = False
        self._finished = False
        self._wall_start = time.monotonic()

        self._clock_pub = self.create_publisher(ClockMsg, c.CLOCK, 10)
        self._config_pub = self.create_publisher(String, c.RUN_CONFIG, qos.LATCHED)
        self._poses_pub = self.create_publisher(PoseArray, c.TARGET_POSES, qos.LOCKSTEP)
        self._view_pub = self.create_publisher(PoseArray, c.TARGET_VIEWPOINTS, qos.LOCKSTEP)
        # Who is live at each tick: the coordinator waits for exactly these trackers' odometry.
        self._live_pub = self.create_publisher(Int32MultiArray, c.LIVE_TRACKERS, qos.LOCKSTEP)
        self._odom_pubs = [
            self.create_publisher(Odometry, c.tracker_topic(i, c.ODOM), qos.LOCKSTEP) for i in range(n)
        ]
        self._cmd_subs: list = []
        # The lockstep topics go out as CDR bytes (codec *_cdr; Publisher.publish takes them as they are).
        self._early_odom: set[int] = set()  # lockstep: trackers whose odometry of tick k+1 is out
        self._early_targets_tick = -1  # lockstep: the tick whose targets were already published
        self._gate = LockstepGate(n, self._p["lost_after"])
        self._hold: RealtimeHold | None = None
        steady = _steady_clock()
        self._timeout_timer = self.create_timer(
            self._p["cmd_timeout_s"], self._on_timeout, clock=steady, autostart=False
        )
        self._idle_timer = self.create_timer(1e-4, self._on_idle, clock=steady, autostart=False)
        self._realtime_timer: Timer | None = None
        self._map_listener = MapListener(self, self._on_map)
        self.get_logger().info(
            f"waiting for the map on /map/* ({n} trackers, {self._cfg.num_targets} targets)"
        )

    # -- parameters ----------------------------------------------------------------------------
    def _declare_parameters(self) -> dict[str, Any]:
        return declare_all(self, PARAMS, NODE_NAME)

    def _world_config(self) -> WorldConfig:
        return world_config(self._p)

    def _run_config(self, world: World) -> dict[str, Any]:
        config: dict[str, Any] = {"map": world.obstacle_map.name}
        config.update(self._p)
        config["use_sim_time"] = bool(self.get_parameter("use_sim_time").value)
        config.update(
            dt_s=self._dt_s,
            total_ticks=self._total_ticks,
            initial_tracker_poses=world.initial_tracker_poses,
            initial_target_poses=world.initial_target_poses,
        )
        return config

    # -- start-up ------------------------------------------------------------------------------
    def _on_map(self, free_space: object) -> None:
        if self._world is not None:
            return
        self._world = World.from_free_space(self._cfg, free_space)
        if self._world.warning:
            self.get_logger().warning(self._world.warning)
        self._config_pub.publish(world_msgs.encode_run_config(self._run_config(self._world)))
        for i in range(self._cfg.num_trackers):
            self._cmd_subs.append(
                self.create_subscription(
                    AccelStamped,
                    c.tracker_topic(i, c.CMD_ACCEL),
                    lambda data, i=i: self._on_cmd(i, data),  # type: ignore[misc]
                    qos.LOCKSTEP,
                    raw=True,
                )
            )
        mode = "realtime" if self._p["realtime"] else "lockstep"
        self.get_logger().info(
            f"world ready: map '{self._world.obstacle_map.name}', {self._cfg.num_trackers} trackers, "
            f"{self._cfg.num_targets} targets, seed {self._cfg.seed}, {mode}, {self._total_ticks} ticks"
            + (" (tick 0 on the start signal)" if self._held else "")
        )
        if not self._held:
            self._begin()

    def start(self) -> None:
        """Send tick 0 now, or as soon as the map is in (a held world; a no-op once started)."""
        self._held = False
        if self._world is not None:
            self._begin()

    def _begin(self) -> None:
        if self._started:
            return
        self._started = True
        self._wall_start = time.monotonic()
        if self._p["realtime"]:
            self._hold = RealtimeHold(
                self._cfg.num_trackers,
                self._p["cmd_timeout_s"],
                self._p["startup_timeout_s"],
                time.monotonic(),
                self._p["lost_after"],
            )
            self._publish_tick(self._hold.live)
            period = self._dt_s / self._p["realtime_rate"]
            self._realtime_timer = self.create_timer(period, self._on_realtime_tick, clock=_steady_clock())
        else:
            self._publish_tick(self._gate.live)
            self._await_commands()

    # -- lockstep ------------------------------------------------------------------------------
    def _await_commands(self) -> None:
        assert self._world is not None
        answered = self._gate.begin_tick(self._world.tick)
        self._waiting = True
        self._publish_next_targets()
        commands = self._gate.commands()
        for i in answered:
            self._publish_next_odom(i, commands[i])
        if self._gate.complete:  # nobody to wait for: step on the next executor turn
            self._idle_timer.reset()
            return
        timeout = self._p["startup_timeout_s"] if self._world.tick == 0 else self._p["cmd_timeout_s"]
        self._in_grace = False
        self._timeout_timer.timer_period_ns = int(timeout * 1e9)
        self._timeout_timer.reset()

    def _on_cmd(self, tracker: int, data: bytes) -> None:
        tick, accel = world_msgs.decode_cmd_cdr(data)
        a, alpha = accel.tolist()
        if not (math.isfinite(a) and math.isfinite(alpha)):
            self.get_logger().warning(f"tracker_{tracker}: non-finite cmd_accel for tick {tick} ignored")
            return
        if self._world is None:
            return
        if self._finished:
            if self._hold is None and not self._gate.complete:  # lockstep: the last tick's answers
                self._gate.on_command(tracker, tick, accel)
                if self._gate.complete:
                    self._end_when_delivered()
            return
        if self._hold is not None:
            self._log_event(self._hold.on_command(tracker, self._world.tick, accel, time.monotonic()))
            return
        was_pending = tracker in self._gate.pending
        self._log_event(self._gate.on_command(tracker, tick, accel))
        if was_pending and tracker not in self._gate.pending and self._waiting:
            self._publish_next_odom(tracker, accel)
        if self._waiting and self._gate.complete:
            self._timeout_timer.cancel()
            self._advance()

    def _on_timeout(self) -> None:
        self._timeout_timer.cancel()
        if not self._waiting or self._finished:
            return
        if not self._in_grace:  # let already-received commands run first (TIMEOUT_GRACE_S)
            self._in_grace = True
            self._timeout_timer.timer_period_ns = int(TIMEOUT_GRACE_S * 1e9)
            self._timeout_timer.reset()
            return
        for event in self._gate.expire():
            self._log_event(event)
        self._advance()

    def _on_idle(self) -> None:
        self._idle_timer.cancel()
        if self._waiting and not self._finished:
            self._advance()

    def _publish_next_targets(self) -> None:
        """Tick k+1's targets as soon as tick k is out: they do not depend on the trackers, and a tracker
        whose next odometry is out too can start on tick k+1 while the others still work on tick k."""
        world = self._world
        assert world is not None
        k = world.tick + 1
        nxt = world.next_targets()
        self._publish_targets(k, nxt.positions, nxt.headings, nxt.eta_angles)
        self._early_targets_tick = k

    def _publish_targets(self, k: int, positions: np.ndarray, headings: np.ndarray, eta: np.ndarray) -> None:
        self._poses_pub.publish(world_msgs.encode_target_poses_cdr(k, positions, headings))
        self._view_pub.publish(world_msgs.encode_viewpoints_cdr(k, positions, eta, self._cfg.view_distance_m))

    def _publish_odom(self, tracker: int, k: int, state: np.ndarray) -> None:
        self._odom_pubs[tracker].publish(world_msgs.encode_odom_cdr(tracker, k, state))

    def _publish_next_odom(self, tracker: int, accel: np.ndarray) -> None:
        """Tracker i's odometry of tick k+1 as soon as its command of tick k is in (its plant depends on
        nothing else; the step reuses this state)."""
        world = self._world
        assert world is not None
        state = world.next_tracker_state(tracker, accel)
        self._publish_odom(tracker, world.tick + 1, state)
        self._early_odom.add(tracker)

    def _advance(self) -> None:
        assert self._world is not None
        self._waiting = False
        # The live set of tick k+1 is final now: out first, so the coordinator's tick k+1 (which waits
        # for it last) starts while the world steps.
        self._publish_live(self._world.tick + 1, self._gate.live)
        self._world.step(self._gate.commands())
        self._publish_tick(self._gate.live, live_sent=True)
        if not self._check_finished():
            self._await_commands()

    # -- realtime ------------------------------------------------------------------------------
    def _on_realtime_tick(self) -> None:
        assert self._world is not None and self._hold is not None
        if self._finished:
            return
        commands, events = self._hold.commands(self._world.tick, time.monotonic())
        for event in events:
            self._log_event(event)
        self._world.step(commands)
        self._publish_tick(self._hold.live)
        self._check_finished()

    # -- output --------------------------------------------------------------------------------
    def _publish_live(self, k: int, live: list[int]) -> None:
        self._live_pub.publish(world_msgs.encode_live_trackers_cdr(k, live))

    def _publish_tick(self, live: list[int], live_sent: bool = False) -> None:
        """Tick k: what was not published early (targets, odometry of trackers that answered k-1), the live
        trackers (unless `live_sent`), then /clock."""
        world = self._world
        assert world is not None
        k = world.tick
        states = world.tracker_states
        for i in live:
            if i not in self._early_odom:
                self._publish_odom(i, k, states[i])
        self._early_odom = set()
        if self._early_targets_tick != k:
            self._publish_targets(k, world.target_positions, world.target_headings, world.eta_angles)
        if not live_sent:
            self._publish_live(k, live)
        defer_or_run(self, lambda: self._clock_pub.publish(sim_time.clock_cdr_of_tick(k)))  # for the recorder only
        if k > 0 and k % self._progress_every == 0:
            self.get_logger().info(
                f"tick {k}, sim time {world.time_s:.3f} s, "
                f"live trackers {len(live)}/{self._cfg.num_trackers}, "
                f"wall {time.monotonic() - self._wall_start:.1f} s"
            )

    def _check_finished(self) -> bool:
        assert self._world is not None
        if self._world.tick < self._total_ticks:
            return False
        self._finished = True
        self._waiting = False
        if self._realtime_timer is not None:
            self._realtime_timer.cancel()
        self.get_logger().info(
            f"finished: tick {self._world.tick}, sim time {self._world.time_s:.3f} s, "
            f"wall {time.monotonic() - self._wall_start:.1f} s"
        )
        self._finished_at = time.monotonic()
        self._linger_timer = self.create_timer(
            self._p["finish_linger_s"], self._shutdown, clock=_steady_clock()
        )
        if self._hold is None:  # lockstep: wait for the last tick's commands (they are in the bag), no longer
            self._gate.begin_tick(self._world.tick)
            if self._gate.complete:
                self._end_when_delivered()
        return True

    def _end_when_delivered(self) -> None:
        """Every live tracker answered the last tick: shut down DELIVERY_S after the executor's deferred
        publications went out (within the linger bound)."""
        defer_or_run(self, self._deliver_then_shutdown)

    def _deliver_then_shutdown(self) -> None:
        self._linger_timer.cancel()
        left = self._finished_at + self._p["finish_linger_s"] - time.monotonic()
        self._linger_timer = self.create_timer(max(0.0, min(DELIVERY_S, left)), self._shutdown,
                                               clock=_steady_clock())

    def _shutdown(self) -> None:
        self._linger_timer.cancel()
        self.context.try_shutdown()

    def _log_event(self, event: TrackerEvent | None) -> None:
        if event is None:
            return
        log = self.get_logger()
        i, k = event.tracker, event.tick
        if event.kind is EventKind.MISSED:
            log.warning(
                f"tracker_{i} missed its cmd_accel for tick {k} "
                f"({event.consecutive_misses} in a row): braking"
            )
        elif event.kind is EventKind.LOST:
            log.warning(
                f"tracker_{i} lost after {event.consecutive_misses} missed ticks (tick {k}): "
                "no longer waited for, odometry stopped, plant braking"
            )
        else:
            log.info(f"tracker_{i} rejoined at tick {k}: odometry resumes next tick")


def main(args: list[str] | None = None) -> int:
    return run_node(WorldNode, args)


if __name__ == "__main__":
    exit_process(main())
