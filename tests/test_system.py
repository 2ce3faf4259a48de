"""The whole system through the launcher: 4 trackers, 15 targets, jagged, 30 s of simulated time.

One module-scoped run (scored: JSON, table, figures, animation) is shared by the assertions; a
second run with the same seed (not scored) checks determinism; a third is interrupted with SIGINT.
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from monitoring_bringup.bag.reader import Bag, open_bag
from monitoring_common.codec import coordinator_msgs
from monitoring_common.codec.sim_time import DT_NS
from monitoring_common.contract import contract_topics

# The first test also runs the module's two launches (fixture `runs`).
pytestmark = [pytest.mark.ros, pytest.mark.timeout(900)]

REPO = Path(__file__).resolve().parents[1]
RUN = REPO / "scripts" / "run_mission.py"
TRACKERS, TARGETS, DURATION_S, SEED = 4, 15, 30.0, 7
TICKS = int(round(DURATION_S / 0.125))


def launch(out: Path, env: dict[str, str], *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, str(RUN), "--map", "jagged", "--method", "dynamic-ellipsoid",
           "--trackers", str(TRACKERS), "--targets", str(TARGETS), "--duration", str(DURATION_S),
           "--seed", str(SEED), "--out", str(out), *extra]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def run_to_end(out: Path, env: dict[str, str], *extra: str) -> str:
    proc = launch(out, env, *extra)
    text, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, text
    return text


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    import os

    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    root = tmp_path_factory.mktemp("system")
    t0 = time.monotonic()
    first_out = run_to_end(root / "first", env)
    t1 = time.monotonic()
    run_to_end(root / "second", env, "--no-score")
    return {"first": root / "first", "second": root / "second", "first_output": first_out,
            "wall_s": (t1 - t0)}


@pytest.fixture(scope="module")
def bag(runs: dict[str, object]) -> Bag:
    return open_bag(runs["first"])  # type: ignore[arg-type]


def ticks_of(bag: Bag, topic: str) -> list[int]:
    return [m.log_time_ns // DT_NS for m in bag.messages(topic)]


def test_every_contract_topic_is_in_the_bag(bag: Bag) -> None:
    for spec in contract_topics(TRACKERS):
        assert spec.name in bag.topics, spec.name
        assert bag.topics[spec.name].type_name == spec.type_name
        assert bag.topics[spec.name].message_count > 0, spec.name
    for spec in contract_topics(TRACKERS):
        if spec.qos_kind == "latched":
            assert bag.topics[spec.name].offered_qos_profiles[0]["durability"] == "transient_local"


def test_ticks_are_contiguous(bag: Bag) -> None:
    expected = list(range(TICKS + 1))
    assert ticks_of(bag, "/clock") == expected
    assert ticks_of(bag, "/targets/poses") == expected
    assert ticks_of(bag, "/targets/viewpoints") == expected
    for i in range(TRACKERS):
        assert ticks_of(bag, f"/tracker_{i}/odom") == expected
        # Every tracker answered every tick (the last one too: the launcher waits for quiet).
        assert ticks_of(bag, f"/tracker_{i}/cmd_accel") == expected
        assert ticks_of(bag, f"/tracker_{i}/mpc_stats") == expected
    # Every tick's assignments in one message; /tracker_<i>/assignment: the first tick and each change.
    assert ticks_of(bag, "/coordinator/assignments") == expected
    rows = [coordinator_msgs.decode_assignments(m) for _, m in bag.decoded("/coordinator/assignments")]
    for i in range(TRACKERS):
        changes = [(k, r[i]) for j, (k, r) in enumerate(rows) if j == 0 or r[i] != rows[j - 1][1][i]]
        assert [coordinator_msgs.decode_assignment(m) for _, m in bag.decoded(f"/tracker_{i}/assignment")] == changes


def test_at_least_one_visit_and_safe(bag: Bag, runs: dict[str, object]) -> None:
    visits = [v for _, m in bag.decoded("/coordinator/visits") for v in coordinator_msgs.decode_visits(m)]
    assert len(visits) >= 1
    score = json.loads((Path(runs["first"]) / "score" / "score.json").read_text())  # type: ignore[arg-type]
    assert score["safety"]["samples_inside_obstacles"] == 0
    assert score["safety"]["min_clearance_m"] > 0


def test_score_is_consistent_with_the_bag(bag: Bag, runs: dict[str, object]) -> None:
    out = Path(runs["first"]) / "score"  # type: ignore[arg-type]
    score = json.loads((out / "score.json").read_text())
    visits = [v for _, m in bag.decoded("/coordinator/visits") for v in coordinator_msgs.decode_visits(m)]
    events = {(v.tick, v.tracker, v.target) for v in visits}
    assert score["visits"]["topic_events"] == len(events)
    assert (score["first_tick"], score["last_tick"]) == (0, TICKS)
    assert score["sim_duration_s"] == pytest.approx(DURATION_S)
    assert (score["num_trackers"], score["num_targets"], score["method"], score["seed"]) == (
        TRACKERS, TARGETS, "dynamic-ellipsoid", SEED)
    assert score["safety"]["tracker_samples"] == sum(
        bag.topics[f"/tracker_{i}/odom"].message_count for i in range(TRACKERS))
    visited = {v.target for v in visits}
    per_target = score["monitoring"]["per_target"]
    assert {t["target"] for t in per_target if t["visited_ticks"] > 0} == visited
    assert score["monitoring"]["targets_never_visited"] == TARGETS - len(visited)
    for t in per_target:
        ticks = sorted({v.tick for v in visits if v.target == t["target"]})
        assert t["visited_ticks"] == len(ticks)
        if ticks:
            assert t["first_visit_s"] == pytest.approx(ticks[0] * 0.125)
    # The online visit test and the offline recomputation from the recorded poses agree.
    assert score["visits"]["matching"] >= 0.9 * score["visits"]["topic_events"]
    mpc = score["mpc"][-1]
    assert mpc["solves"] == sum(bag.topics[f"/tracker_{i}/mpc_stats"].message_count for i in range(TRACKERS))
    for name in ("score.txt", "trajectories.png", "ages.png", "boxplots.png", "animation.gif"):
        assert (out / name).stat().st_size > 0, name
    text = str(runs["first_output"])
    assert re.search(r"bag: +\S+/first/bag", text) and "animation.gif" in text


def test_rosbags_reads_the_recorded_bag(runs: dict[str, object]) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag_dir = Path(runs["first"]) / "bag"  # type: ignore[arg-type]
    with AnyReader([bag_dir], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        odom = next(c for c in reader.connections if c.topic == "/tracker_2/odom")
        first = next(reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=[odom]))
    assert counts["/tracker_2/odom"] == TICKS + 1
    assert first.child_frame_id == "tracker_2/base_link" and first.header.stamp.sec == 0


FOXGLOVE_CHECK = REPO / "scripts" / "check_bag_foxglove.sh"


@pytest.mark.skipif(not (shutil.which("node") and shutil.which("npm")), reason="needs node and npm (Debian: nodejs, npm)")
def test_foxglove_libraries_read_every_message(bag: Bag, runs: dict[str, object], tmp_path: Path) -> None:
    """The MCAP and ROS 2 message libraries Foxglove opens bags with read the whole bag (CRCs,
    ros2msg schemas, CDR decoding), and reject a damaged copy with one line."""
    mcap = next((Path(runs["first"]) / "bag").glob("*.mcap"))  # type: ignore[arg-type]
    done = subprocess.run(["bash", str(FOXGLOVE_CHECK), str(mcap.parent)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["profile"] == "ros2"
    assert summary["channels"] == {t: len(bag.messages(t)) for t in bag.topics if bag.messages(t)}

    damaged = tmp_path / "damaged.mcap"
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 2] = bytes(b ^ 0xFF for b in data[middle : middle + 2])
    damaged.write_bytes(bytes(data))
    bad = subprocess.run(["bash", str(FOXGLOVE_CHECK), str(damaged)], capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2
    assert bad.stderr.startswith("error: ") and "damaged.mcap" in bad.stderr and bad.stderr.count("\n") == 1


def _run_data(bag: Bag) -> dict[str, list[tuple[int, bytes]]]:
    """(log time, data) per topic; MPC statistics without their solve times (wall and CPU); latched
    topics without log time (filed under the newest /clock, which depends on arrival order)."""
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    from monitoring_common.codec.tracker_msgs import decode_mpc_stats

    latched = {s.name for s in contract_topics(TRACKERS) if s.qos_kind == "latched"}
    out: dict[str, list[tuple[int, bytes]]] = {}
    for topic in bag.topics:
        msgs = bag.messages(topic)
        if topic.endswith("/mpc_stats"):
            rows = []
            for m in msgs:
                stats = decode_mpc_stats(deserialize_message(m.data, Float64MultiArray))
                rows.append((m.log_time_ns, repr({**vars(stats), "solve_time_s": None, "solve_cpu_s": None}).encode()))
            out[topic] = rows
        else:
            out[topic] = [(0 if topic in latched else m.log_time_ns, m.data) for m in msgs]
    return out


def test_same_seed_gives_identical_bags(bag: Bag, runs: dict[str, object]) -> None:
    other = open_bag(runs["second"])  # type: ignore[arg-type]
    assert set(other.topics) == set(bag.topics)
    a, b = _run_data(bag), _run_data(other)
    for topic in sorted(a):
        assert len(a[topic]) == len(b[topic]), topic
        first_diff = next((k for k, (x, y) in enumerate(zip(a[topic], b[topic])) if x != y), None)
        assert first_diff is None, f"{topic} differs first at message {first_diff}"


def test_sigint_mid_run_leaves_a_valid_bag_and_no_process(tmp_path: Path) -> None:
    import os

    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    out = tmp_path / "interrupted"
    proc = launch(out, env)
    lines: list[str] = []
    deadline = time.monotonic() + 600
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.append(line)
        if "world started" in line or time.monotonic() > deadline:
            break
    # mid-run: the world has logged its progress line at 10 s of simulated time (of 30 s); the
    # start gate can hold the first tick back for a few seconds, so a fixed sleep is not enough
    world_log = out / "logs" / "map_coordinator_world.log"  # the world's process (the default layout)
    while time.monotonic() < deadline:
        if world_log.exists() and "sim time 10.000" in world_log.read_text():
            break
        assert proc.poll() is None, "the run ended before it could be interrupted"
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=120)
    text = "".join(lines) + rest
    assert proc.returncode == 130, text
    bag = open_bag(out)
    assert bag.topics["/clock"].message_count > 0
    ps = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
    assert str(out) not in ps, ps
