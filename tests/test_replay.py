"""Replay: rates and schedule (pure), and scripts/replay_bag.py republishing a bag into a subscriber."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseArray
from hypothesis import given
from hypothesis import strategies as st
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int32MultiArray, String

from ellipsoid_map.errors import ConfigError
from helpers.node_process import local_node
from monitoring_bringup.bag.qos_yaml import profile_to_dict
from monitoring_bringup.bag.reader import open_bag
from monitoring_bringup.bag.schemas import message_class
from monitoring_bringup.bag.writer import BagWriter
from monitoring_bringup.record.replay import due_times, parse_rate, plan_replay
from monitoring_common.codec import qos
from monitoring_common.codec.coordinator_msgs import encode_visits
from monitoring_common.codec.sim_time import DT_NS, DT_S, clock_of_tick
from monitoring_common.codec.world_msgs import encode_target_poses

REPO = Path(__file__).resolve().parents[1]
REPLAY = REPO / "scripts" / "replay_bag.py"
TICKS = 40


def test_parse_rate() -> None:
    assert parse_rate("1") == 1.0 and parse_rate("2.5") == 2.5 and parse_rate("max") is None
    for bad in ("0", "-2", "fast-ish", "nan", "inf5"):
        with pytest.raises(ConfigError, match="replay rate"):
            parse_rate(bad)


@given(st.lists(st.integers(0, 10**12), min_size=1, max_size=50), st.floats(0.1, 100))
def test_due_times_scale_log_time_by_rate(times: list[int], rate: float) -> None:
    times = sorted(times)
    due = due_times(times, rate)
    assert due[0] == 0.0 and all(a <= b for a, b in zip(due, due[1:]))
    assert due[-1] == pytest.approx((times[-1] - times[0]) * 1e-9 / rate)
    assert due_times(times, None) == [0.0] * len(times)


def _write_bag(bag_dir: Path) -> None:
    w = BagWriter(bag_dir)
    w.add_topic("/run/config", "std_msgs/msg/String", [profile_to_dict(qos.LATCHED)])
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock", [profile_to_dict(QoSProfile(depth=10))])
    w.add_topic("/targets/poses", "geometry_msgs/msg/PoseArray", [profile_to_dict(qos.LOCKSTEP)])
    w.add_topic("/coordinator/visits", "std_msgs/msg/Int32MultiArray", [profile_to_dict(qos.RELIABLE)])
    w.write("/run/config", 0, serialize_message(String(data="method: test")))
    rng = np.random.default_rng(0)
    for k in range(TICKS):
        w.write("/clock", k * DT_NS, serialize_message(clock_of_tick(k)))
        poses = encode_target_poses(k, rng.uniform(-5, 5, (3, 2)), rng.uniform(-3, 3, 3))
        w.write("/targets/poses", k * DT_NS, serialize_message(poses))
        if k % 7 == 3:
            w.write("/coordinator/visits", k * DT_NS, serialize_message(encode_visits(k, [(0, k % 3)])))
    w.close()


def test_plan_orders_by_log_time_and_filters(tmp_path: Path) -> None:
    _write_bag(tmp_path / "bag")
    bag = open_bag(tmp_path / "bag")
    plan = plan_replay(bag, 2.0)
    assert len(plan.items) == bag.message_count
    assert plan.items[0].topic == "/run/config"
    assert plan.duration_s == pytest.approx((TICKS - 1) * DT_S / 2.0)
    only = plan_replay(bag, None, ["/clock"])
    assert {i.topic for i in only.items} == {"/clock"} and [t.name for t in only.topics] == ["/clock"]
    with pytest.raises(ConfigError, match="/nope"):
        plan_replay(bag, 1.0, ["/nope"])


@contextlib.contextmanager
def _replay(args: list[str], env: dict[str, str]) -> Iterator[subprocess.Popen[str]]:
    """scripts/replay_bag.py ARGS, killed if still running at the end."""
    proc = subprocess.Popen([sys.executable, str(REPLAY), *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.ros
def test_replay_bag_into_a_subscriber(ros_env: dict[str, str], tmp_path: Path) -> None:
    bag_dir = tmp_path / "bag"
    _write_bag(bag_dir)
    bag = open_bag(bag_dir)
    rate = 10.0
    got: dict[str, list[bytes]] = {t: [] for t in bag.topics}
    arrival: list[float] = []
    late: list[bytes] = []
    with local_node("replay_listener") as (node, executor):

        def listen(topic: str, cls: type, profile: QoSProfile) -> None:
            def on(data: bytes) -> None:
                got[topic].append(data)
                if topic == "/clock":
                    arrival.append(time.monotonic())
            node.create_subscription(cls, topic, on, profile, raw=True)

        deep = QoSProfile(depth=1000)
        listen("/clock", Clock, deep)
        listen("/targets/poses", PoseArray, QoSProfile(depth=1000, durability=qos.LOCKSTEP.durability))
        listen("/coordinator/visits", Int32MultiArray, deep)
        listen("/run/config", String, qos.LATCHED)
        with _replay([str(bag_dir), "--rate", str(rate), "--delay", "4", "--linger", "3"], ros_env) as proc:
            deadline = time.monotonic() + 60
            while len(got["/clock"]) < TICKS and time.monotonic() < deadline and proc.poll() is None:
                executor.spin_once(timeout_sec=0.05)
            for _ in range(20):
                executor.spin_once(timeout_sec=0.02)
            # A subscriber that joins after the replay published: the latched topic still reaches it.
            node.create_subscription(String, "/run/config", lambda d: late.append(d), qos.LATCHED, raw=True)
            deadline = time.monotonic() + 10
            while not late and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    # Compare messages, not bytes: DDS pads serialized payloads to 4 bytes.
    for topic in bag.topics:
        cls = message_class(bag.topics[topic].type_name)
        assert [deserialize_message(d, cls) for d in got[topic]] == [m for _, m in bag.decoded(topic)], topic
    assert [deserialize_message(d, String) for d in late] == [String(data="method: test")]
    # Paced, not dumped: the clock messages span (TICKS-1) ticks / rate of wall time (a lower bound).
    assert arrival[-1] - arrival[0] >= 0.8 * (TICKS - 1) * DT_S / rate


def test_replay_cli_errors_are_one_line(tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, str(REPLAY), str(tmp_path / "none")], capture_output=True, text=True)
    assert res.returncode == 2 and "no such file" in res.stderr and "Traceback" not in res.stderr
    _write_bag(tmp_path / "bag")
    res = subprocess.run([sys.executable, str(REPLAY), str(tmp_path / "bag"), "--rate", "-3"],
                         capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.strip() == "error: replay rate '-3': expected a positive number or 'max'"


def _replay_and_listen(ros_env: dict[str, str], bag_dir: Path, topics: list[str]) -> tuple[dict[str, list], str]:
    """Run replay_bag.py --topics ... at full speed; what a subscriber to every bag topic received."""
    bag = open_bag(bag_dir)
    got: dict[str, list] = {t: [] for t in bag.topics}
    with local_node("topics_listener") as (node, executor):
        for name, topic in bag.topics.items():
            profile = qos.LATCHED if name == "/run/config" else QoSProfile(depth=1000)  # volatile: any writer
            node.create_subscription(message_class(topic.type_name), name, lambda m, n=name: got[n].append(m),
                                     profile)
        args = [str(bag_dir), "--rate", "max", "--delay", "4", "--linger", "1", "--topics", *topics]
        with _replay(args, ros_env) as proc:
            deadline = time.monotonic() + 60
            while proc.poll() is None and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            for _ in range(20):
                executor.spin_once(timeout_sec=0.02)
            out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    return got, out


@pytest.mark.ros
def test_replay_only_the_chosen_topics(ros_env: dict[str, str], tmp_path: Path) -> None:
    bag_dir = tmp_path / "bag"
    _write_bag(bag_dir)
    bag = open_bag(bag_dir)
    for chosen in (["/coordinator/visits"], ["/clock", "/run/config"]):
        got, out = _replay_and_listen(ros_env, bag_dir, chosen)
        assert f"on {len(chosen)} topics" in out, out
        for topic in bag.topics:
            expected = [m for _, m in bag.decoded(topic)] if topic in chosen else []
            assert got[topic] == expected, (chosen, topic)


def test_replay_of_a_topic_not_in_the_bag_is_one_line(tmp_path: Path) -> None:
    _write_bag(tmp_path / "bag")
    res = subprocess.run([sys.executable, str(REPLAY), str(tmp_path / "bag"), "--topics", "/nope"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "no topic /nope in the bag" in res.stderr
