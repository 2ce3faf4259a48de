"""`recorder` node: records every topic (raw CDR) into a rosbag2-layout MCAP bag.

Contract topics (known from num_trackers) are subscribed at start-up with the
contract QoS, so nothing from tick 0 is missed; other topics are found by
polling the graph and subscribed with a QoS every publisher is compatible with
(transient-local when all publishers are, so latched data is recorded).
Logs "recorder ready" once subscribed.  SIGINT/SIGTERM/SIGHUP close the bag (the
launcher's death arrives as SIGTERM, see monitoring_bringup.launch.processes); after a
SIGKILL `scripts/recover_bag.py BAG` rebuilds it (the bag is flushed often).

With `map_gate_prefix` set (the launcher does) it also holds the world's map
until every node has discovered it (see map_gate), and with `expected_nodes`
it reports nodes of another run in the same ROS domain (status file).
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from pathlib import Path

from rcl_interfaces.msg import Log
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription

from ellipsoid_map.errors import ConfigError, EllipsoidGraphsError
from monitoring_common.contract import TopicSpec, contract_topics
from monitoring_common.contract_qos import profile_of
from monitoring_common.ros_main import run_node
from monitoring_common.ros_params import Param, declare_all

from ..bag.qos_yaml import QosDict, profile_to_dict, recording_profile
from ..bag.schemas import message_class
from ..bag.writer import BagWriteError, BagWriter
from .map_gate import MAP_TOPICS, MapGate, gated_name, logger_name
from .recording import RecordingSession, write_status

DEFAULT_EXCLUDED = ["/rosout", "/parameter_events"]  # wall-clock logs; not part of a run's data
# rcl's /rosout publisher profile: reliable, transient-local (keep last 1000)
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
NODE_LABEL = "recorder"
# What RecorderNode declares; the launcher's preflight checks params against it.
PARAMS: tuple[Param, ...] = (
    Param("num_trackers", 0, "Trackers in the run (their topics are subscribed at start).", min=0),
    Param("bag_path", "", "Bag directory to create (must not exist or be empty)."),
    Param("exclude_topics", DEFAULT_EXCLUDED, "Topics never recorded."),
    Param("subscription_depth", 1000, "Reader history per topic.", min=1),
    Param("flush_period_s", 0.25, "Wall seconds between flushes to disk.", min=0.0, min_open=True),
    Param("drain_period_s", 0.05, "Wall seconds between takes of the received messages.",
          min=0.0, min_open=True),
    Param("discovery_period_s", 0.5, "Wall seconds between topic polls.", min=0.0, min_open=True),
    Param("status_file", "", "JSON progress file (empty: none)."),
    Param("map_gate_prefix", "", "Republish /map/* under this prefix once every node has discovered the "
          "recorder (empty: off; see map_gate)."),
    Param("map_gate_timeout_s", 30.0, "Open the map gate after this anyway.", min=0.0),
    Param("expected_nodes", [""], "Full names of the run's nodes; any other node in the domain is reported "
          "(['']: no check)."),
)


class RecorderNode(Node):
    def __init__(self, context: Context, stop_requested: threading.Event | None = None) -> None:
        super().__init__("recorder", context=context)
        self._stop_requested = stop_requested or threading.Event()

        p = declare_all(self, PARAMS, NODE_LABEL)
        num_trackers = p["num_trackers"]
        bag_path = p["bag_path"]
        self._excluded = set(p["exclude_topics"])
        self._depth = p["subscription_depth"]
        flush_s, drain_s, discovery_s = p["flush_period_s"], p["drain_period_s"], p["discovery_period_s"]
        status = p["status_file"]
        gate_prefix, gate_timeout_s = p["map_gate_prefix"], p["map_gate_timeout_s"]
        self._expected_nodes = set(p["expected_nodes"]) - {""}
        if not bag_path:
            raise ConfigError("recorder: parameter bag_path is empty (give -p bag_path:=DIR)")
        self._status_path = Path(status) if status else None
        self._session = RecordingSession(BagWriter(bag_path))
        self._session.on_first_message = lambda topic, t: self.get_logger().info(
            f"first message on {topic} (sim time {t * 1e-9:.3f} s)"
        )
        self._closed = False
        # The recording subscriptions live on a second node that no executor spins: a timer takes
        # their messages in batches, which costs a fraction of an executor callback per message.
        self._io = Node("recorder_io", context=context)
        self._recorded_subs: dict[str, Subscription] = {}
        self._types: dict[str, str] = {}
        self._contract: dict[str, TopicSpec] = {}
        for spec in contract_topics(num_trackers):
            self._contract[spec.name] = spec
            base = profile_of(spec.qos_kind)
            sub_qos = QoSProfile(
                history=base.history, depth=self._depth, reliability=base.reliability, durability=base.durability
            )
            self._subscribe(spec.name, spec.type_name, sub_qos)
        # Wall-clock timers: with use_sim_time the node clock stands still until the world starts.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._gate: MapGate | None = None
        if gate_prefix:
            others = frozenset(logger_name(n) for n in self._expected_nodes if n != self.get_fully_qualified_name())
            self._gate = MapGate(gate_prefix, gate_timeout_s, expected_loggers=others)
            self._excluded_prefix = gate_prefix.rstrip("/") + "/"
            self._gate_pubs = {
                t: self.create_publisher(message_class(self._contract[t].type_name), gated_name(gate_prefix, t),
                                         profile_of("latched"))
                for t in MAP_TOPICS
            }
            self._gate_timer = self.create_timer(0.1, self._check_gate, clock=steady)
            # Last, after every recording subscription (see map_gate): who has discovered us.
            self._rosout_sub = self.create_subscription(Log, "/rosout", self._on_rosout, ROSOUT_QOS)
        self.create_timer(drain_s, self._drain, clock=steady)
        self.create_timer(flush_s, self._flush, clock=steady)
        self.create_timer(discovery_s, self._discover, clock=steady)
        self._discover()
        self.get_logger().info(
            f"recorder ready: recording {len(self._recorded_subs)} topics to {bag_path}"
        )

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        cls = message_class(type_name)
        self._recorded_subs[topic] = self._io.create_subscription(cls, topic, _never_called, qos, raw=True)
        self._types[topic] = type_name

    def _drain(self) -> None:
        """Take every message the recording subscriptions hold (in order per topic) and record it."""
        for topic, sub in self._recorded_subs.items():
            while not self._closed:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                self._on_message(topic, self._types[topic], taken[0])

    def _offered_profiles(self, topic: str) -> list[QosDict]:
        spec = self._contract.get(topic)
        infos = self.get_publishers_info_by_topic(topic)
        profiles = []
        for info in infos:
            d = profile_to_dict(info.qos_profile)
            if spec is not None:  # discovery carries no history/depth; the contract knows them
                base = profile_of(spec.qos_kind)
                d["history"] = profile_to_dict(base)["history"]
                d["depth"] = int(base.depth)
            profiles.append(d)
        if not profiles and spec is not None:
            profiles = [profile_to_dict(profile_of(spec.qos_kind))]
        return profiles

    def _on_message(self, topic: str, type_name: str, data: bytes) -> None:
        if self._closed:
            return
        try:
            self._session.record(topic, type_name, data, lambda: self._offered_profiles(topic))
        except BagWriteError as exc:
            self._write_failed(exc)
        if self._gate is not None:
            self._gate.hold(topic, data)

    def _on_rosout(self, msg: Log) -> None:
        if self._gate is not None:
            self._gate.heard_from(msg.name)

    def _check_gate(self) -> None:
        assert self._gate is not None
        unmatched = [t for t in self._contract if self._recorded_subs[t].get_publisher_count() == 0]
        if not self._gate.should_open(time.monotonic(), unmatched):
            return
        missing = self._gate.missing(unmatched)
        for topic, data in self._gate.held.items():
            self._gate_pubs[topic].publish(data)
        self._gate.opened = True
        self._gate_timer.cancel()
        if missing:
            self.get_logger().warning(f"map gate opened after {self._gate.timeout_s:g} s still missing: "
                                      f"{', '.join(missing)}")
        else:
            self.get_logger().info(f"map gate open: every contract topic has a publisher and every node "
                                   f"knows the recorder; map on {self._gate.prefix}")

    def _check_domain(self) -> None:
        """Report nodes that are not part of this run (another run or test in the same ROS domain)."""
        if not self._expected_nodes:
            return
        names = {f"{ns.rstrip('/')}/{name}" for name, ns in self.get_node_names_and_namespaces()}
        ours = {self.get_fully_qualified_name(), self._io.get_fully_qualified_name()}
        foreign = sorted(n for n in names - self._expected_nodes - ours if not n.rsplit("/", 1)[-1].startswith("_"))
        new = [n for n in foreign if n not in self._session.status.foreign_nodes]
        if new:
            self._session.status.foreign_nodes.extend(new)
            self.get_logger().error(f"nodes of another run in this ROS domain: {', '.join(new)}")

    def _discover(self) -> None:
        self._check_domain()
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded_subs or topic in self._excluded or not types:
                continue
            if self._gate is not None and topic.startswith(self._excluded_prefix):
                continue  # our own gate topics
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # only subscribers so far: nothing to record yet
            if len(types) > 1:
                self.get_logger().warning(f"{topic} has several types {types}; recording {types[0]}")
            try:
                self._subscribe(topic, types[0], recording_profile([i.qos_profile for i in infos], self._depth))
            except EllipsoidGraphsError as exc:
                self._excluded.add(topic)
                self.get_logger().warning(f"not recording {topic}: {exc}")
                continue
            self.get_logger().info(f"recording discovered topic {topic} ({types[0]})")

    def _flush(self) -> None:
        if self._stop_requested.is_set():
            raise KeyboardInterrupt  # leave spin between callbacks; run_node then closes the bag
        if self._closed:
            return
        try:
            self._session.flush()
        except BagWriteError as exc:
            self._write_failed(exc)
        if self._status_path is not None:
            with contextlib.suppress(OSError):  # progress only; a full disk is handled by the bag writer
                write_status(self._status_path, self._session.status)

    def _write_failed(self, exc: BagWriteError) -> None:
        """Disk full or I/O error: the writer closed the bag at its last flush; tell the launcher, stop."""
        self._closed = True
        self._session.status.write_error = str(exc)
        if self._status_path is not None:
            with contextlib.suppress(OSError):
                write_status(self._status_path, self._session.status)
        raise exc  # run_node prints it as one line and exits 2

    def close_bag(self) -> None:
        if self._closed:
            return
        try:
            self._drain()  # what arrived since the last take
            self._closed = True
            for spec in self._contract.values():
                if not self._session.writer.has_topic(spec.name):
                    # Listed with 0 messages (like rosbag2), so the bag shows every contract topic.
                    self._session.writer.add_topic(spec.name, spec.type_name,
                                                   [profile_to_dict(profile_of(spec.qos_kind))])
            info = self._session.close()
        except BagWriteError as exc:  # the disk filled up at the very end: the bag is closed at its last flush
            with contextlib.suppress(BagWriteError):
                self._write_failed(exc)
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return
        if self._status_path is not None:
            write_status(self._status_path, self._session.status)
        print(
            f"[recorder] closed bag {self._session.writer.bag_dir}: {info.message_count} messages "
            f"on {len(info.topics)} topics",
            flush=True,
        )

    def destroy_node(self) -> None:
        self.close_bag()  # run_node calls this on every exit path (end, SIGINT, SIGTERM, errors)
        self._io.destroy_node()
        super().destroy_node()


def _never_called(_: bytes) -> None:
    """Callback of the recording subscriptions, which no executor spins (see _drain)."""


def main(args: list[str] | None = None) -> int:
    # SIGINT/SIGTERM/SIGHUP only set a flag; the flush timer stops the node between callbacks, so a
    # signal never lands in the middle of writing a record.
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, lambda *_: stop.set())
    return run_node(lambda context: RecorderNode(context, stop), args)


if __name__ == "__main__":
    raise SystemExit(main())
