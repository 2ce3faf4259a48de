"""Recorder: schemas, QoS records, log times, the MCAP bag writer/reader, crash recovery,
and the `recorder` node as a real process (SIGINT closes the bag; SIGKILL + recover_bag.py)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Header, Int32MultiArray, String

from ellipsoid_map.errors import BagError
from monitoring_bringup.bag.cdr_stamp import leading_stamp_ns
from monitoring_bringup.bag.log_time import LogClock
from monitoring_bringup.bag.qos_yaml import (
    dict_to_profile,
    dump_profiles,
    parse_profiles,
    profile_to_dict,
    recording_profile,
    replay_profile,
)
from monitoring_bringup.bag.reader import open_bag
from monitoring_bringup.bag.recovery import recover_bag
from monitoring_bringup.bag.schemas import SEPARATOR, ros2msg_schema, type_hash
from monitoring_bringup.bag.writer import BagWriter
from monitoring_bringup.record.map_gate import MAP_TOPICS, MapGate, gated_name, logger_name
from monitoring_bringup.record.recording import RecordingSession, read_status
from monitoring_common.codec import qos
from monitoring_common.codec.coordinator_msgs import (
    encode_assignment,
    encode_assignments,
    encode_assignments_cdr,
    encode_visits,
    encode_visits_cdr,
)
from monitoring_common.codec.sim_time import DT_NS, clock_of_tick, stamp_of_tick
from monitoring_common.codec.world_msgs import encode_odom
from monitoring_common.contract import contract_topics

REPO = Path(__file__).resolve().parents[1]
RECOVER = REPO / "scripts" / "recover_bag.py"


# ------------------------------------------------------------------ schemas and hashes


def test_schema_lists_each_dependency_once_in_rosbag2_form() -> None:
    text = ros2msg_schema("nav_msgs/msg/Odometry")
    assert text.splitlines()[0].startswith("#")  # the .msg file itself first, comments kept
    deps = [line[len("MSG: "):] for line in text.splitlines() if line.startswith("MSG: ")]
    assert len(deps) == len(set(deps))
    assert {"std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseWithCovariance",
            "geometry_msgs/Point", "geometry_msgs/Quaternion", "geometry_msgs/Vector3"} <= set(deps)
    assert text.count(SEPARATOR) == len(deps)


@pytest.mark.parametrize("type_name", ["nav_msgs/msg/Odometry", "std_msgs/msg/Int32MultiArray",
                                       "visualization_msgs/msg/MarkerArray", "rosgraph_msgs/msg/Clock"])
def test_type_hash_agrees_with_rosbags_jazzy_store(type_name: str) -> None:
    assert type_hash(type_name) == get_typestore(Stores.ROS2_JAZZY).hash_rihs01(type_name)


def test_unknown_type_is_a_bag_error() -> None:
    with pytest.raises(BagError, match="no_such_msgs/msg/Thing"):
        ros2msg_schema("no_such_msgs/msg/Thing")


# ------------------------------------------------------------------ stamps and log times


@given(st.integers(0, 2**31 - 1), st.integers(0, 999_999_999))
def test_leading_stamp_of_a_serialized_header(sec: int, nanosec: int) -> None:
    header = Header()
    header.stamp.sec, header.stamp.nanosec, header.frame_id = sec, nanosec, "map"
    assert leading_stamp_ns(serialize_message(header)) == sec * 1_000_000_000 + nanosec


def test_leading_stamp_big_endian_and_garbage() -> None:
    big = bytes([0, 0, 0, 0]) + (3).to_bytes(4, "big") + (5).to_bytes(4, "big")
    assert leading_stamp_ns(big) == 3_000_000_005
    assert leading_stamp_ns(b"\x00\x01\x00") is None
    assert leading_stamp_ns(b"\x07\x07\x00\x00" + bytes(8)) is None


def test_log_time_rules() -> None:
    clock = LogClock()
    config = serialize_message(String(data="a: 1"))
    assert clock.log_time_ns("/run/config", "std_msgs/msg/String", config) == 0  # before any /clock
    assert clock.log_time_ns("/clock", "rosgraph_msgs/msg/Clock", serialize_message(clock_of_tick(7))) == 7 * DT_NS
    odom = serialize_message(encode_odom(0, 5, np.zeros(5)))
    assert clock.log_time_ns("/tracker_0/odom", "nav_msgs/msg/Odometry", odom) == 5 * DT_NS  # header stamp
    assign = serialize_message(encode_assignment(4, [1, 2]))
    assert clock.log_time_ns("/tracker_1/assignment", "std_msgs/msg/Int32MultiArray", assign) == 4 * DT_NS
    batched = encode_assignments_cdr(6, [[1, 2], []])
    assert clock.log_time_ns("/coordinator/assignments", "std_msgs/msg/Int32MultiArray", batched) == 6 * DT_NS
    visit = serialize_message(encode_visits(3, [(0, 2), (1, 0)]))
    assert clock.log_time_ns("/coordinator/visits", "std_msgs/msg/Int32MultiArray", visit) == 3 * DT_NS
    assert clock.log_time_ns("/other", "std_msgs/msg/String", config) == 7 * DT_NS  # newest /clock


def test_status_counts_every_visit_of_a_batched_visits_message(tmp_path: Path) -> None:
    """One /coordinator/visits message carries every visit of its tick; a malformed one is kept, counted 0."""
    session = RecordingSession(BagWriter(tmp_path / "bag"))
    int32 = "std_msgs/msg/Int32MultiArray"
    session.record("/coordinator/visits", int32, encode_visits_cdr(3, [(0, 2), (1, 0), (2, 5)]), lambda: [])
    session.record("/coordinator/visits", int32, encode_visits_cdr(4, [(1, 1)]), lambda: [])
    session.record("/coordinator/visits", int32, serialize_message(encode_assignment(5, [1, 2])), lambda: [])
    assert session.status.visits == 4 and session.status.messages == 3
    assert session.close().message_count == 3


def test_map_gate_opens_when_everything_is_matched_and_settled() -> None:
    loggers = frozenset({logger_name("/world"), logger_name("/tracker_0/tracker_mpc")})
    assert loggers == {"world", "tracker_0.tracker_mpc"}
    gate = MapGate("/gate/", timeout_s=30.0, settle_s=0.5, expected_loggers=loggers)
    assert gated_name(gate.prefix, "/map/graph") == "/gate/map/graph"
    assert not gate.should_open(0.0, [])  # no map held yet
    for t in MAP_TOPICS:
        gate.hold(t, b"x")
    gate.hold("/clock", b"y")
    assert set(gate.held) == set(MAP_TOPICS)
    assert not gate.should_open(1.0, ["/clock"])
    gate.heard_from("world")
    assert gate.missing([]) == ["/rosout from tracker_0.tracker_mpc"]
    assert not gate.should_open(1.5, [])  # the tracker has not discovered us yet
    gate.heard_from("tracker_0.tracker_mpc")
    assert not gate.should_open(2.0, [])  # everything in now: settle first
    assert not gate.should_open(2.4, [])
    assert not gate.should_open(2.6, ["/clock"])  # lost it again: settle restarts
    assert not gate.should_open(2.7, [])
    assert gate.should_open(3.3, [])


def test_map_gate_gives_up_waiting_after_the_timeout() -> None:
    gate = MapGate("/gate", timeout_s=5.0)
    for t in MAP_TOPICS:
        gate.hold(t, b"x")
    assert not gate.should_open(10.0, ["/tracker_3/plan"])
    assert not gate.should_open(14.9, ["/tracker_3/plan"])
    assert gate.should_open(15.0, ["/tracker_3/plan"])


# ------------------------------------------------------------------ QoS records


@pytest.mark.parametrize("profile", [qos.LATCHED, qos.LOCKSTEP, qos.RELIABLE, QoSProfile(depth=10)])
def test_qos_round_trip(profile: QoSProfile) -> None:
    d = profile_to_dict(profile)
    assert parse_profiles(dump_profiles([d])) == [d]
    back = dict_to_profile(d)
    assert (back.history, back.depth, back.reliability, back.durability) == (
        profile.history, profile.depth, profile.reliability, profile.durability)


def test_discovery_only_profile_replays_keep_last() -> None:
    d = profile_to_dict(qos.LATCHED) | {"history": "unknown", "depth": 0}
    p = dict_to_profile(d)
    assert p.history == HistoryPolicy.KEEP_LAST and p.depth == 10
    assert p.durability == DurabilityPolicy.TRANSIENT_LOCAL


def test_replay_and_recording_profiles_match_every_publisher() -> None:
    latched, volatile = profile_to_dict(qos.LATCHED), profile_to_dict(qos.RELIABLE)
    assert replay_profile([latched, latched]).durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert replay_profile([latched, volatile]).durability == DurabilityPolicy.VOLATILE
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    rec = recording_profile([qos.LATCHED, best_effort], depth=100)
    assert rec.reliability == ReliabilityPolicy.BEST_EFFORT and rec.durability == DurabilityPolicy.VOLATILE
    rec = recording_profile([qos.LATCHED], depth=100)
    assert rec.reliability == ReliabilityPolicy.RELIABLE and rec.durability == DurabilityPolicy.TRANSIENT_LOCAL


def test_bad_qos_text_is_a_bag_error() -> None:
    with pytest.raises(BagError, match="offered_qos_profiles"):
        parse_profiles("- [unclosed")
    with pytest.raises(BagError, match="reliability"):
        dict_to_profile(profile_to_dict(qos.LATCHED) | {"reliability": "sometimes"})


# ------------------------------------------------------------------ writer, reader, recovery


def _write_small_bag(path: Path, ticks: int = 400, flush_every: int = 40) -> list[tuple[str, bytes]]:
    """A bag with a latched config, /clock and odometry; returns (topic, data) in write order."""
    w = BagWriter(path, chunk_bytes=1 << 30)  # chunks only at flushes: flush points are known
    w.add_topic("/run/config", "std_msgs/msg/String", [profile_to_dict(qos.LATCHED)])
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock", [profile_to_dict(QoSProfile(depth=10))])
    w.add_topic("/tracker_0/odom", "nav_msgs/msg/Odometry", [profile_to_dict(qos.LOCKSTEP)])
    written = [("/run/config", serialize_message(String(data="seed: 3")))]
    w.write("/run/config", 0, written[0][1])
    for k in range(ticks):
        for topic, msg in (("/clock", clock_of_tick(k)), ("/tracker_0/odom", encode_odom(0, k, [k, 0, 0, 1, 0]))):
            data = serialize_message(msg)
            w.write(topic, k * DT_NS, data)
            written.append((topic, data))
        if (k + 1) % flush_every == 0:
            w.flush()
    w.close()
    return written


def test_bag_layout_metadata_and_mcap(tmp_path: Path) -> None:
    bag_dir = tmp_path / "bag"
    written = _write_small_bag(bag_dir)
    assert sorted(p.name for p in bag_dir.iterdir()) == ["bag_0.mcap", "metadata.yaml"]
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["bag_0.mcap"] and info["message_count"] == len(written)
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    config = topics["/run/config"]["topic_metadata"]
    assert config["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert config["type_description_hash"] == type_hash("std_msgs/msg/String")
    with open(bag_dir / "bag_0.mcap", "rb") as f:
        records = list(StreamReader(f, emit_chunks=True, validate_crcs=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert len(chunks) >= 10 and all(c.uncompressed_crc != 0 for c in chunks)
    bag = open_bag(bag_dir)
    assert bag.profile == "ros2"
    assert bag.topics["/tracker_0/odom"].offered_qos_profiles[0]["depth"] == qos.LOCKSTEP.depth
    assert [(t, m.data) for t, m in bag.in_log_order()] == written


def test_rosbags_reads_the_bag_with_the_schemas_it_carries(tmp_path: Path) -> None:
    bag_dir = tmp_path / "bag"
    _write_small_bag(bag_dir, ticks=20)
    # An empty default store: every type must come from the ros2msg schemas inside the bag.
    with AnyReader([bag_dir], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {
            "/run/config": 1, "/clock": 20, "/tracker_0/odom": 20}
        latched = next(c for c in reader.connections if c.topic == "/run/config")
        assert latched.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        odoms = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                 if c.topic == "/tracker_0/odom"]
    assert [o.pose.pose.position.x for o in odoms] == [float(k) for k in range(20)]
    assert odoms[3].header.stamp.nanosec == 375_000_000 and odoms[3].child_frame_id == "tracker_0/base_link"


def test_writer_refuses_a_non_empty_directory(tmp_path: Path) -> None:
    (tmp_path / "x").write_text("keep me")
    with pytest.raises(BagError, match="not empty"):
        BagWriter(tmp_path)


@settings(max_examples=15, deadline=None)
@given(cut_fraction=st.floats(0.05, 0.999))
def test_recovery_keeps_every_flushed_chunk(tmp_path_factory: pytest.TempPathFactory, cut_fraction: float) -> None:
    src = tmp_path_factory.mktemp("src") / "bag"
    written = _write_small_bag(src, ticks=200, flush_every=20)
    data = (src / "bag_0.mcap").read_bytes()
    cut = int(len(data) * cut_fraction)
    killed = tmp_path_factory.mktemp("killed") / "bag"
    killed.mkdir()
    (killed / "bag_0.mcap").write_bytes(data[:cut])  # what a SIGKILL at byte `cut` leaves
    with pytest.raises(BagError, match="metadata.yaml: missing"):
        open_bag(killed)
    report = recover_bag(killed)
    bag = open_bag(killed)
    got = [(t, m.data) for t, m in bag.in_log_order()]
    assert report.messages == len(got)
    # Log order of the recovered part equals write order, so it is a prefix of what was written...
    assert got == written[: len(got)]
    # ...and nothing before the last complete chunk is lost (a chunk holds 20 ticks = 40 messages).
    assert len(got) >= len(written) * cut_fraction - 2 * 40 - 10 or len(got) == len(written)
    assert (killed / "bag_0.mcap.damaged").read_bytes() == data[:cut]


def test_recovery_drops_only_a_corrupt_chunk(tmp_path: Path) -> None:
    bag_dir = tmp_path / "bag"
    written = _write_small_bag(bag_dir, ticks=200, flush_every=20)
    path = bag_dir / "bag_0.mcap"
    with open(path, "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    data = bytearray(path.read_bytes())
    target = chunks[4].data[len(chunks[4].data) // 2: len(chunks[4].data) // 2 + 16]
    at = data.find(target)
    data[at: at + 16] = bytes(b ^ 0xFF for b in data[at: at + 16])
    path.write_bytes(bytes(data))
    with pytest.raises(BagError, match="corrupt MCAP"):
        open_bag(bag_dir)
    report = recover_bag(bag_dir)
    assert report.chunks_skipped == 1
    got = [m.data for _, m in open_bag(bag_dir).in_log_order()]
    assert 0 < len(written) - len(got) <= 40 + 1  # one flushed chunk: 20 ticks x 2 topics (+ schema chunk)
    assert set(got) <= {d for _, d in written}


# ------------------------------------------------------------------ the node as a process


class Publisher:
    """An in-test rclpy node (own Context) publishing contract and extra topics."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("test_publisher", context=self.context)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _wait_matched(*publishers: object, timeout_s: float = 20.0) -> None:
    """Block until each publisher sees a subscription (DDS discovery), instead of a fixed sleep."""
    deadline = time.monotonic() + timeout_s
    while any(p.get_subscription_count() == 0 for p in publishers):  # type: ignore[attr-defined]
        assert time.monotonic() < deadline, "the recorder's subscriptions were never discovered"
        time.sleep(0.02)
    time.sleep(0.5)  # the reader side matches the writers on its own schedule


def _start_recorder(env: dict[str, str], bag_dir: Path, *params: str) -> tuple[subprocess.Popen, list[str]]:
    extra = [arg for p in params for arg in ("-p", p)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "monitoring_bringup.record.recorder_node", "--ros-args", "-p", "num_trackers:=1",
         "-p", f"bag_path:={bag_dir}", "-p", "flush_period_s:=0.1", *extra],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        line = proc.stdout.readline()  # type: ignore[union-attr]
        if not line:
            break
        lines.append(line)
        if "ready" in line:
            return proc, lines
    proc.kill()
    raise AssertionError("recorder never ready:\n" + "".join(lines))


@pytest.mark.ros
def test_recorder_records_contract_discovered_and_latched_topics(ros_env: dict[str, str], tmp_path: Path) -> None:
    from rosgraph_msgs.msg import Clock

    pub = Publisher()
    try:
        # Latched before the recorder exists: must still be recorded (transient-local subscription).
        extra = pub.node.create_publisher(String, "/extra/latched", qos.LATCHED)
        extra.publish(String(data="published before the recorder started"))
        config = pub.node.create_publisher(String, "/run/config", qos.LATCHED)
        config.publish(String(data="seed: 1"))
        # The coordinator's latched per-tracker assignment (changes only, depth 1): the current one
        # reaches a late recorder, later changes in quick succession are all recorded.
        assignment = pub.node.create_publisher(Int32MultiArray, "/tracker_0/assignment", qos.LATCHED)
        assignment.publish(encode_assignment(0, [2]))
        bag_dir = tmp_path / "bag"
        status = tmp_path / "status.json"
        proc, _ = _start_recorder(ros_env, bag_dir, f"status_file:={status}", "expected_nodes:=['/recorder']")
        clock = pub.node.create_publisher(Clock, "/clock", 10)
        odom = pub.node.create_publisher(Odometry, "/tracker_0/odom", qos.LOCKSTEP)
        batched = pub.node.create_publisher(Int32MultiArray, "/coordinator/assignments", qos.LOCKSTEP)
        _wait_matched(clock, odom, batched, assignment)
        for k in range(30):
            clock.publish(clock_of_tick(k))
            odom.publish(encode_odom(0, k, [0.1 * k, 0, 0, 0, 0]))
            batched.publish(encode_assignments(k, [[2] if k < 5 else [k]]))
            if k >= 5:
                assignment.publish(encode_assignment(k, [k]))
            if k % 10:
                time.sleep(0.01)
        time.sleep(1.5)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
        assert proc.returncode == 0, out
    finally:
        pub.close()
    bag = open_bag(bag_dir)
    counts = {t: v.message_count for t, v in bag.topics.items()}
    assert counts["/clock"] == 30 and counts["/tracker_0/odom"] == 30
    assert counts["/extra/latched"] == 1 and counts["/run/config"] == 1
    assert counts["/coordinator/assignments"] == 30
    assert [m.log_time_ns // DT_NS for m in bag.messages("/tracker_0/assignment")] == [0, *range(5, 30)]
    assert bag.topics["/tracker_0/assignment"].offered_qos_profiles[0]["depth"] == 1  # latched, from the contract
    assert {s.name for s in contract_topics(1)} <= set(counts)  # unpublished ones listed with 0
    assert counts["/tracker_0/plan"] == 0
    assert bag.topics["/extra/latched"].offered_qos_profiles[0]["durability"] == "transient_local"
    assert bag.topics["/tracker_0/odom"].offered_qos_profiles[0]["depth"] == qos.LOCKSTEP.depth  # from the contract
    assert [m.log_time_ns for m in bag.messages("/tracker_0/odom")] == [k * DT_NS for k in range(30)]
    assert "/rosout" not in counts
    final = read_status(status)
    assert final is not None and final.closed and final.messages == sum(counts.values())
    assert final.foreign_nodes == ["/test_publisher"]  # not in expected_nodes: another run's node


@pytest.mark.ros
def test_sigkill_mid_run_then_recover_bag_script(ros_env: dict[str, str], tmp_path: Path) -> None:
    from rosgraph_msgs.msg import Clock

    pub = Publisher()
    bag_dir = tmp_path / "bag"
    try:
        proc, _ = _start_recorder(ros_env, bag_dir)
        clock = pub.node.create_publisher(Clock, "/clock", 10)
        _wait_matched(clock)
        for k in range(150):
            clock.publish(clock_of_tick(k))
            time.sleep(0.01)
        time.sleep(0.8)  # several flush periods: everything so far is on disk
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        pub.close()
    res = subprocess.run([sys.executable, str(RECOVER), str(bag_dir)], env=ros_env, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "recovered" in res.stdout
    bag = open_bag(bag_dir)
    ticks = [m.log_time_ns // DT_NS for m in bag.messages("/clock")]
    assert ticks == list(range(150))


def test_recover_script_errors_are_one_line(tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, str(RECOVER), str(tmp_path / "nope")], capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.strip().count("\n") == 0 and "no such file" in res.stderr
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk_0.mcap").write_bytes(b"not an mcap at all")
    res = subprocess.run([sys.executable, str(RECOVER), str(tmp_path / "junk")], capture_output=True, text=True)
    assert res.returncode == 2 and "Traceback" not in res.stderr and "junk_0.mcap" in res.stderr


def test_stamp_of_tick_matches_log_time_of_clock() -> None:
    # The recorder files /clock k at stamp_of_tick(k): ties every message to its tick.
    stamp = stamp_of_tick(1234)
    assert leading_stamp_ns(serialize_message(clock_of_tick(1234))) == stamp.sec * 10**9 + stamp.nanosec


def test_open_bag_rejects_missing_and_foreign_paths(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such file"):
        open_bag(tmp_path / "missing")
    with pytest.raises(BagError, match="no .mcap"):
        open_bag(tmp_path)
    shutil.copy(__file__, tmp_path / "x.txt")
    with pytest.raises(BagError, match="not a bag"):
        open_bag(tmp_path / "x.txt")
