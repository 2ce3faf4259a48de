"""scripts/compare_bags.py and bag.compare: same-seed identity of two bags."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray

from monitoring_bringup.bag.compare import compare_bags
from monitoring_bringup.bag.qos_yaml import profile_to_dict
from monitoring_bringup.bag.reader import open_bag
from monitoring_bringup.bag.writer import BagWriter
from monitoring_common.codec import qos, world_msgs
from monitoring_common.codec.sim_time import DT_NS, clock_of_tick
from monitoring_common.contract_qos import CLOCK_QOS

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "compare_bags.py"


def _bag(bag_dir: Path, *, odom_y: float = 0.0, config_tick: int = 0, solve_s: float = 0.001) -> Path:
    w = BagWriter(bag_dir)

    def put(topic: str, type_name: str, profile: object, log_ns: int, msg: object) -> None:
        if not w.has_topic(topic):
            w.add_topic(topic, type_name, [profile_to_dict(profile)])  # type: ignore[arg-type]
        w.write(topic, log_ns, serialize_message(msg))

    put("/run/config", "std_msgs/msg/String", qos.LATCHED, config_tick * DT_NS, world_msgs.encode_run_config({"seed": 1}))
    for k in range(5):
        put("/clock", "rosgraph_msgs/msg/Clock", CLOCK_QOS, k * DT_NS, clock_of_tick(k))
        y = odom_y if k == 3 else 0.0
        put("/tracker_0/odom", "nav_msgs/msg/Odometry", qos.LOCKSTEP, k * DT_NS,
            world_msgs.encode_odom(0, k, [1.0, y, 0.0, 0.0, 0.0]))
        put("/tracker_0/mpc_stats", "std_msgs/msg/Float64MultiArray", qos.RELIABLE, k * DT_NS,
            Float64MultiArray(data=[float(k), solve_s]))
    w.close()
    return bag_dir


def _run(a: Path, b: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), str(a), str(b)], capture_output=True, text=True, timeout=60)


def test_same_run_is_identical_whatever_the_solve_times_and_latched_log_times(tmp_path: Path) -> None:
    a = _bag(tmp_path / "a")
    b = _bag(tmp_path / "b", config_tick=2, solve_s=0.5)
    only, diffs = compare_bags(open_bag(a), open_bag(b))
    assert only == [] and all(d.same for d in diffs)
    config = next(d for d in diffs if d.topic == "/run/config")
    assert not config.times_equal and config.latched
    out = _run(a, b)
    assert out.returncode == 0 and out.stdout.startswith("IDENTICAL"), out.stdout + out.stderr


def test_one_changed_message_is_named(tmp_path: Path) -> None:
    out = _run(_bag(tmp_path / "a"), _bag(tmp_path / "b", odom_y=1e-9))
    assert out.returncode == 1
    assert "/tracker_0/odom: 5 vs 5 messages, first differing message 3" in out.stdout
    assert out.stdout.strip().endswith("1 topics differ (mpc_stats by count)")


def test_a_missing_bag_is_one_line_and_exit_2(tmp_path: Path) -> None:
    out = _run(tmp_path / "nope", _bag(tmp_path / "b"))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.strip().count("\n") == 0 and "nope" in out.stderr
