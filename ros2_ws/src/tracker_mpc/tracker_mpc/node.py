"""`tracker_mpc` node: one tracker (namespace /tracker_<i>), lockstep MPC; its own process, or
several in one `tracker_mpc.host` process.

Waits for the map (MapListener), builds the controller (the NLP, compiled on
first use), logs "tracker_<i> ready", then subscribes to its odom, to /coordinator/assignments
(its own row: by tracker index) and to /targets/poses and /targets/viewpoints.  Decoded messages go
to `tracker_mpc.lockstep.TrackerLockstep` (when tick k is solved, for which
targets, when it is answered); the node publishes its answers as cmd_accel,
plan and mpc_stats stamped k (the plan and the statistics once the executor is idle), and runs the one-shot assignment grace timer.

Run: python -m tracker_mpc.node --ros-args -r __ns:=/tracker_0 -p tracker_index:=0
     [--params-file tracker_mpc/config/default.yaml]
"""

from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import AccelStamped, PoseArray
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, Int32MultiArray

from ellipsoid_map.free_space import FreeSpace
from ellipsoid_map.unicycle import braking_command
from monitoring_common import contract as c
from monitoring_common.codec import qos, sim_time
from monitoring_common.codec.coordinator_msgs import decode_tracker_assignment_cdr
from monitoring_common.codec.tracker_msgs import MpcStats, encode_mpc_stats_cdr, encode_plan_cdr
from monitoring_common.codec.world_msgs import decode_odom_cdr, decode_pose_array_cdr, encode_cmd_cdr
from monitoring_common.lean_executor import defer_or_run
from monitoring_common.map_listener import MapListener
from monitoring_common.ros_main import run_node
from monitoring_common.ros_params import declare_all

from .controller import ControlResult, TrackerController
from .lockstep import TrackerLockstep
from .params import NODE_LABEL, PARAMS, controller_config
from .target_tracking import TargetSpeedEstimator

NODE_NAME = "tracker_mpc"


class TrackerMpcNode(Node):
    def __init__(self, context: Context, cli_args: list[str] | None = None):
        """`cli_args`: this node's own ROS arguments (namespace, tracker_index) when it shares a process."""
        super().__init__(NODE_NAME, context=context, cli_args=cli_args)
        values = declare_all(self, PARAMS, NODE_LABEL)
        self._index = int(values["tracker_index"])
        self._name = f"tracker_{self._index}"
        self._config = controller_config(values, sim_time.DT_S)
        self._grace_s = float(values["assignment_grace_s"])
        self._speeds = TargetSpeedEstimator(float(values["target_speed_mps"]), sim_time.DT_S)
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._map_listener = MapListener(self, self._on_map)
        self.get_logger().info(f"{self._name} waiting for the map (solver {self._config.mpc.solver})")

    # ------------------------------------------------------------------ start-up
    def _on_map(self, free_space: FreeSpace) -> None:
        started = time.monotonic()
        controller = TrackerController(self._config, free_space.planner)
        build_s = time.monotonic() - started
        self._lockstep = TrackerLockstep(
            self._name, controller, self._speeds, self._grace_s, self._on_answer, self.get_logger()
        )
        self._cmd_pub = self.create_publisher(AccelStamped, c.CMD_ACCEL, qos.LOCKSTEP)
        self._plan_pub = self.create_publisher(Path, c.PLAN, qos.RELIABLE)
        self._stats_pub = self.create_publisher(Float64MultiArray, c.MPC_STATS, qos.RELIABLE)
        # Every input and output as CDR bytes (codec *_cdr): no rclpy message objects per tick.
        self.create_subscription(Odometry, c.ODOM, self._on_odom, qos.LOCKSTEP, raw=True)
        self.create_subscription(Int32MultiArray, c.ASSIGNMENTS, self._on_assignment, qos.LOCKSTEP, raw=True)
        self.create_subscription(PoseArray, c.TARGET_POSES, self._on_poses, qos.LOCKSTEP, raw=True)
        self.create_subscription(PoseArray, c.TARGET_VIEWPOINTS, self._on_viewpoints, qos.LOCKSTEP, raw=True)
        # One-shot, armed only while a complete tick waits for its assignment.
        self._grace_timer = self.create_timer(1.0, self._on_grace, clock=self._wall, autostart=False)
        compiled = "compiled" if controller.nlp.compiled else "uncompiled"
        self.get_logger().info(
            f"{self._name} ready: {self._config.mpc.solver} ({compiled}, {self._config.mpc.collocation}), "
            f"N = {self._config.mpc.horizon_steps}, solver built in {build_s:.1f} s"
        )

    # ------------------------------------------------------------------ inputs
    def _on_odom(self, data: bytes) -> None:
        tick, state = decode_odom_cdr(data)
        self._waiting(self._lockstep.on_odom(tick, state))

    def _on_poses(self, data: bytes) -> None:
        tick, positions, headings = decode_pose_array_cdr(data)
        self._waiting(self._lockstep.on_poses(tick, positions, headings))

    def _on_viewpoints(self, data: bytes) -> None:
        tick, _viewpoints, etas = decode_pose_array_cdr(data)
        self._waiting(self._lockstep.on_viewpoints(tick, etas))

    def _on_assignment(self, data: bytes) -> None:
        tick, ids = decode_tracker_assignment_cdr(data, self._index)
        self._waiting(self._lockstep.on_assignment(tick, ids))

    # ------------------------------------------------------------------ lockstep (tracker_mpc.lockstep)
    def _waiting(self, left_s: float | None) -> None:
        """Arm the one-shot grace timer while a complete tick waits for its assignment."""
        if left_s is None:
            self._grace_timer.cancel()
            return
        self._grace_timer.timer_period_ns = max(int(left_s * 1e9), 1_000_000)
        self._grace_timer.reset()

    def _on_grace(self) -> None:
        self._grace_timer.cancel()
        self._waiting(self._lockstep.poll())

    def _on_answer(self, tick: int, result: ControlResult | None, state: np.ndarray) -> None:
        if result is None:
            self._publish_brake(tick, state)
        else:
            self._publish(tick, result)

    def _publish(self, tick: int, result: ControlResult) -> None:
        """The command now (the world waits for it); the plan and the statistics when the executor is idle."""
        self._cmd_pub.publish(encode_cmd_cdr(tick, result.accel))
        defer_or_run(self, lambda: self._plan_pub.publish(encode_plan_cdr(tick, result.predicted_states)))
        defer_or_run(self, lambda: self._publish_stats(tick, result))
        if result.stats.status != 0:
            self.get_logger().warning(f"{self._name}: tick {tick} fallback {result.stats.status} ({result.stats.cause})")

    def _publish_stats(self, tick: int, result: ControlResult) -> None:
        s = result.stats
        self._stats_pub.publish(
            encode_mpc_stats_cdr(
                MpcStats(
                    tick=tick,
                    solve_time_s=s.solve_time_s,
                    solve_cpu_s=s.cpu_time_s,
                    iterations=s.iterations,
                    status=s.status,
                    fallbacks_total=s.fallbacks_total,
                    fallbacks_by_cause=s.fallbacks_by_cause,
                    cost_mode=s.cost_mode,
                    h_t=s.h_t,
                    h_e=s.h_e,
                    ellipsoids=s.ellipsoids,
                )
            )
        )

    def _publish_brake(self, tick: int, state: np.ndarray) -> None:
        self._cmd_pub.publish(encode_cmd_cdr(tick, braking_command(state, sim_time.DT_S, self._config.mpc.limits)))


def main(args: list[str] | None = None) -> int:
    return run_node(TrackerMpcNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
