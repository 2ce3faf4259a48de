"""`tracker_mpc` node: one process per tracker (namespace /tracker_<i>), lockstep MPC.

Waits for the map (MapListener), builds the controller (the NLP, compiled on
first use), logs "tracker_<i> ready", then subscribes to its odom and
assignment and to /targets/poses and /targets/viewpoints.  Once odom k,
poses k and viewpoints k are in, tick k is solved for the first targets of the
assignment before k (speculatively: the controller steers for the first two
targets, or the first only with second_target off); it is answered when
assignment k is in (the speculative result if those targets are the same,
else a new solve) or after
`assignment_grace_s` wall seconds with the newest assignment it has; it
publishes cmd_accel, plan and mpc_stats stamped k.  Older ticks are ignored;
a gap in the ticks (the world braked or lost this tracker) resets the warm
start.

Run: python -m tracker_mpc.node --ros-args -r __ns:=/tracker_0 -p tracker_index:=0
     [--params-file tracker_mpc/config/default.yaml]
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import AccelStamped, PoseArray
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, Int32MultiArray

from ellipsoid_map.codec import qos, sim_time
from ellipsoid_map.codec.coordinator_msgs import decode_assignment
from ellipsoid_map.codec.tracker_msgs import MpcStats, encode_mpc_stats, encode_plan
from ellipsoid_map.codec.world_msgs import decode_odom, decode_target_poses, decode_viewpoints, encode_cmd
from ellipsoid_map.free_space import FreeSpace
from ellipsoid_map.map_listener import MapListener
from ellipsoid_map.ros_main import run_node
from ellipsoid_map.ros_params import declare_checked

from .controller import ControllerCheckpoint, ControlResult, TargetObservation, TrackerController
from .dynamics import braking_command
from .params import PARAMS, controller_config
from .target_tracking import TargetSpeedEstimator

NODE_NAME = "tracker_mpc"


@dataclass
class _Targets:
    positions: np.ndarray
    headings: np.ndarray


@dataclass
class _Speculation:
    """Tick k solved before assignment k arrived, for the first targets of the assignment before it."""

    tick: int
    steered: tuple[int, ...]
    checkpoint: ControllerCheckpoint
    result: ControlResult | None


class TrackerMpcNode(Node):
    def __init__(self, context: Context):
        super().__init__(NODE_NAME, context=context)
        values = {p.name: self._declare(p.name, p.default, p.description) for p in PARAMS}
        self._index = int(values["tracker_index"])
        self._name = f"tracker_{self._index}"
        self._config = controller_config(values, sim_time.DT_S)
        self._grace_s = float(values["assignment_grace_s"])
        self._speeds = TargetSpeedEstimator(float(values["target_speed_mps"]), sim_time.DT_S)
        self._controller: TrackerController | None = None
        self._odom: dict[int, np.ndarray] = {}
        self._poses: dict[int, _Targets] = {}
        self._etas: dict[int, np.ndarray] = {}
        self._assignments: dict[int, list[int]] = {}
        self._complete_since: dict[int, float] = {}
        self._last_tick = -1
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._plan_msg: Path | None = None  # reused by encode_plan every tick
        self._speculation: _Speculation | None = None
        self._speeds_tick = -1
        self._speeds_now = np.zeros(0)
        self._map_listener = MapListener(self, self._on_map)
        self.get_logger().info(f"{self._name} waiting for the map (solver {self._config.mpc.solver})")

    def _declare(self, name: str, default: object, description: str) -> Any:
        return declare_checked(self, name, default, description, is_float=isinstance(default, float))

    # ------------------------------------------------------------------ start-up
    def _on_map(self, free_space: FreeSpace) -> None:
        started = time.monotonic()
        self._controller = TrackerController(self._config, free_space.planner)
        build_s = time.monotonic() - started
        self._cmd_pub = self.create_publisher(AccelStamped, "cmd_accel", qos.LOCKSTEP)
        self._plan_pub = self.create_publisher(Path, "plan", qos.RELIABLE)
        self._stats_pub = self.create_publisher(Float64MultiArray, "mpc_stats", qos.RELIABLE)
        self.create_subscription(Odometry, "odom", self._on_odom, qos.LOCKSTEP)
        self.create_subscription(Int32MultiArray, "assignment", self._on_assignment, qos.LOCKSTEP)
        self.create_subscription(PoseArray, "/targets/poses", self._on_poses, qos.LOCKSTEP)
        self.create_subscription(PoseArray, "/targets/viewpoints", self._on_viewpoints, qos.LOCKSTEP)
        # One-shot, armed only while a complete tick waits for its assignment.
        self._grace_timer = self.create_timer(1.0, self._on_grace, clock=self._wall, autostart=False)
        compiled = "compiled" if self._controller.nlp.compiled else "uncompiled"
        self.get_logger().info(
            f"{self._name} ready: {self._config.mpc.solver} ({compiled}, {self._config.mpc.collocation}), "
            f"N = {self._config.mpc.horizon_steps}, solver built in {build_s:.1f} s"
        )

    # ------------------------------------------------------------------ inputs
    def _on_odom(self, msg: Odometry) -> None:
        tick, state = decode_odom(msg)
        if tick > self._last_tick:
            self._odom[tick] = state
            self._try_solve()

    def _on_poses(self, msg: PoseArray) -> None:
        tick, positions, headings = decode_target_poses(msg)
        if tick > self._last_tick:
            self._poses[tick] = _Targets(np.asarray(positions), np.asarray(headings))
            self._try_solve()

    def _on_viewpoints(self, msg: PoseArray) -> None:
        tick, _viewpoints, etas = decode_viewpoints(msg)
        if tick > self._last_tick:
            self._etas[tick] = np.asarray(etas)
            self._try_solve()

    def _on_assignment(self, msg: Int32MultiArray) -> None:
        tick, ids = decode_assignment(msg)
        self._assignments[tick] = ids
        self._try_solve()

    # ------------------------------------------------------------------ lockstep
    def _try_solve(self) -> None:
        if self._controller is None:
            return
        ready = sorted(t for t in self._odom if t > self._last_tick and t in self._poses and t in self._etas)
        if not ready:
            return
        tick = ready[-1]  # the newest complete tick; older ones are stale
        # Solve first for the first target of the assignment before k (usually assignment k's too), so
        # the work overlaps the coordinator's; publish when assignment k confirms it (see _solve).
        self._speculate(tick)
        if tick in self._assignments:
            self._grace_timer.cancel()
            self._solve(tick, self._assignments[tick])
            return
        since = self._complete_since.setdefault(tick, time.monotonic())
        left_s = self._grace_s - (time.monotonic() - since)
        if left_s > 0:
            self._grace_timer.timer_period_ns = max(int(left_s * 1e9), 1_000_000)
            self._grace_timer.reset()
            return
        older = [t for t in self._assignments if t <= tick]
        if older:
            self.get_logger().warning(
                f"{self._name}: no assignment for tick {tick} after {self._grace_s:.1f} s; "
                f"using the one of tick {max(older)}"
            )
        self._solve(tick, self._assignment_for(tick))

    def _on_grace(self) -> None:
        self._grace_timer.cancel()
        self._try_solve()

    def _assignment_for(self, tick: int) -> list[int]:
        older = [t for t in self._assignments if t <= tick]
        return self._assignments[max(older)] if older else []

    def _speculate(self, tick: int) -> None:
        """Solve tick k for the newest assignment before k, keeping the controller's state to undo."""
        if self._speculation is not None:
            if self._speculation.tick == tick:
                return
            self._controller.restore(self._speculation.checkpoint)  # type: ignore[union-attr]  # never answered
        self._prepare(tick)
        ids = self._assignment_for(tick - 1)
        checkpoint = self._controller.checkpoint()  # type: ignore[union-attr]
        self._speculation = _Speculation(tick, self._steered(tick, ids), checkpoint, self._step(tick, ids))

    def _solve(self, tick: int, ids: list[int]) -> None:
        """Answer tick k with assignment ``ids``: the speculative result if it was solved for the same
        steered targets (the controller uses no other), else undo it and solve again.

        Determinism: every tick is solved speculatively first, even when assignment k is already in, so
        the sequence of solves (and the solver's internal memory, which a solve changes) depends only on
        the data, not on which message arrived first.  A new first target gets a fresh solver instance
        (measured: FATROP's memory of the old problem made the new one slower, 4.3 against 3.8 ms CPU).
        """
        assert self._controller is not None
        spec, self._speculation = self._speculation, None
        assert spec is not None and spec.tick == tick, "_try_solve speculates before it solves"
        steered = self._steered(tick, ids)
        if spec.steered == steered:
            result = spec.result
        else:
            self._controller.restore(spec.checkpoint)
            if spec.steered[:1] != steered[:1]:
                self._controller.nlp.renew_solver()
            result = self._step(tick, ids)
        if result is None:
            self._publish_brake(tick, self._odom[tick])
        else:
            self._publish(tick, result)
        self._last_tick = tick
        self._prune(tick)
        self._controller.nlp.replenish()  # after the command went out: the world is not kept waiting

    def _prepare(self, tick: int) -> None:
        """What happens once per tick before its first solve (target speeds, the reset after a gap)."""
        assert self._controller is not None
        if self._speeds_tick == tick:
            return
        self._speeds_tick, self._speeds_now = tick, self._speeds.update(tick, self._poses[tick].positions)
        if self._last_tick >= 0 and tick != self._last_tick + 1:
            self._controller.reset()  # the plant did not follow our last plan (missed or lost ticks)

    def _known(self, tick: int, target_id: int) -> bool:
        return 0 <= target_id < len(self._poses[tick].positions) and target_id < len(self._etas[tick])

    def _steered(self, tick: int, ids: list[int]) -> tuple[int, ...]:
        """The targets the controller steers for: the first two known ones (the first only without
        second_target)."""
        assert self._controller is not None
        keep = 2 if self._controller.config.second_target else 1
        return tuple(t for t in ids if self._known(tick, t))[:keep]

    def _step(self, tick: int, ids: list[int]) -> ControlResult | None:
        """One controller step for tick k with the assigned ``ids`` (None: it raised; brake)."""
        assert self._controller is not None
        state = self._odom[tick]
        targets = self._poses[tick]
        etas = self._etas[tick]
        speeds = self._speeds_now
        observations = []
        for target_id in ids:
            if not self._known(tick, target_id):
                self.get_logger().warning(f"{self._name}: assignment names unknown target {target_id}; ignored")
                continue
            observations.append(
                TargetObservation(
                    position=targets.positions[target_id],
                    heading_rad=float(targets.headings[target_id]),
                    eta_rad=float(etas[target_id]),
                    speed_mps=float(speeds[target_id]),
                )
            )
        try:
            return self._controller.step(state, observations)
        except Exception as exc:  # noqa: BLE001 - a controller bug must not stall the lockstep: brake and say so
            self.get_logger().error(f"{self._name}: controller failed at tick {tick}: {exc!r}; braking")
            return None

    def _publish(self, tick: int, result: ControlResult) -> None:
        self._cmd_pub.publish(encode_cmd(tick, result.accel))
        self._plan_msg = encode_plan(tick, result.predicted_states, reuse=self._plan_msg)
        self._plan_pub.publish(self._plan_msg)
        s = result.stats
        self._stats_pub.publish(
            encode_mpc_stats(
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
        if s.status != 0:
            self.get_logger().warning(f"{self._name}: tick {tick} fallback {s.status} ({s.cause})")

    def _publish_brake(self, tick: int, state: np.ndarray) -> None:
        self._cmd_pub.publish(encode_cmd(tick, braking_command(state, sim_time.DT_S, self._config.mpc.limits)))

    def _prune(self, tick: int) -> None:
        """Drop inputs of solved ticks; keep the newest assignment at or before ``tick`` (the grace fallback)."""
        for buf in (self._odom, self._poses, self._etas, self._complete_since):
            for t in [t for t in buf if t <= tick]:
                del buf[t]
        newest = max((t for t in self._assignments if t <= tick), default=None)
        for t in [t for t in self._assignments if t < tick and t != newest]:
            del self._assignments[t]


def main(args: list[str] | None = None) -> int:
    return run_node(TrackerMpcNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
