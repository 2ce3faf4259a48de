"""Lost trackers without DDS: the world's live set on the wire, which odometry the coordinator waits
for, the outages the score and the launcher report, and the launcher's exit code."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import serialize_message

from coordinator.liveness import NEVER, awaited_odometry
from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.errors import EllipsoidGraphsError
from ellipsoid_map.obstacle_map import ObstacleMap
from monitoring_bringup.analysis.run_data import load_run
from monitoring_bringup.analysis.score_outputs import score_paths
from monitoring_bringup.analysis.scoring import TrackerOutage, score_run, tracker_outages
from monitoring_bringup.bag.qos_yaml import profile_to_dict
from monitoring_bringup.bag.writer import BagWriter
from monitoring_bringup.launch.launcher import MissionResult
from monitoring_common.codec import map_msgs, qos, world_msgs
from monitoring_common.codec.sim_time import DT_NS, DT_S, clock_of_tick
from monitoring_common.contract import LIVE_TRACKERS, contract_topics
from monitoring_common.contract_qos import CLOCK_QOS


def test_live_trackers_round_trip_and_bad_labels() -> None:
    assert world_msgs.decode_live_trackers(world_msgs.encode_live_trackers(7, [2, 0])) == (7, [0, 2])
    assert world_msgs.decode_live_trackers(world_msgs.encode_live_trackers(0, [])) == (0, [])
    msg = world_msgs.encode_live_trackers(3, [1])
    msg.layout.dim[1].label = "targets"
    with pytest.raises(EllipsoidGraphsError, match="live trackers message: layout labels"):
        world_msgs.decode_live_trackers(msg)
    msg.data = []
    msg.layout.dim[1].label = "live_trackers"
    with pytest.raises(EllipsoidGraphsError, match="live trackers message: empty data"):
        world_msgs.decode_live_trackers(msg)
    assert LIVE_TRACKERS in {t.name for t in contract_topics(1)}


# ------------------------------------------------------------------ coordinator: whose odometry to wait for


def test_the_world_live_set_decides_whose_odometry_is_awaited() -> None:
    newest = np.array([9, 9, 9])  # every tracker had odometry at tick 9 (its own rule would wait for all)
    live = {10: [0, 2]}  # the world lost tracker 1 at tick 9
    got = awaited_odometry(3, 10, live, True, lambda: newest, 4, first_tick=False)
    assert got == [0, 2]
    assert awaited_odometry(3, 11, live, True, lambda: newest, 4, first_tick=False) is None  # wait for the live set
    assert awaited_odometry(3, 10, {10: [0, 5]}, True, lambda: newest, 4, first_tick=False) == [0]


def test_with_the_world_live_set_no_tracker_is_scanned() -> None:
    """The assembly asks on every odometry message: with the world's live set, its O(N) scan is not run."""
    def scan() -> np.ndarray:
        raise AssertionError("newest odometry scanned although the world's live set decides")
    assert awaited_odometry(3, 10, {10: [1]}, True, scan, 4, first_tick=False) == [1]
    assert awaited_odometry(3, 10, {}, False, lambda: np.array([9, 9, 9]), 4, first_tick=False) == [0, 1, 2]


def test_without_the_live_topic_the_coordinator_keeps_its_own_rule() -> None:
    newest = np.array([9, 4, NEVER])
    assert awaited_odometry(3, 10, {}, False, lambda: newest, 4, first_tick=True) == [0, 1, 2]
    assert awaited_odometry(3, 10, {}, False, lambda: newest, 4, first_tick=False) == [0]


# ------------------------------------------------------------------ outages


def test_outages_name_loss_last_command_and_rejoin() -> None:
    live = {0: [0, 1, 2], 1: [0, 1, 2], 2: [0, 2], 3: [0, 2], 4: [0, 1, 2], 5: [0]}
    cmds = [[0, 1, 2, 3, 4, 5], [0], [0, 1, 2, 3, 4]]
    out = tracker_outages(live, 3, cmds, DT_S)
    assert out == [
        TrackerOutage(1, 2, 2 * DT_S, 0, 4, 4 * DT_S),
        TrackerOutage(1, 5, 5 * DT_S, 0, None, None),
        TrackerOutage(2, 5, 5 * DT_S, 4, None, None),
    ]
    assert out[0].describe() == ("tracker_1 lost at tick 2 (0.250 s sim time), last command for tick 0, "
                                 "rejoined at tick 4 (0.500 s)")
    assert "tracker_2 lost at tick 5" in out[2].describe() and "did not rejoin" in out[2].describe()
    assert tracker_outages({0: [0, 1]}, 2, [[], []], DT_S) == []
    never = tracker_outages({0: [1]}, 2, [[], []], DT_S)
    assert never[0].last_command_tick is None and "never answered" in never[0].describe()


@given(st.lists(st.sets(st.integers(0, 3)), min_size=1, max_size=30))
def test_outages_reproduce_the_live_sets(sets: list[set[int]]) -> None:
    """Property: replaying the outages gives back who was live at every tick."""
    live = {k: sorted(s) for k, s in enumerate(sets)}
    out = tracker_outages(live, 4, [[] for _ in range(4)], DT_S)
    for k, s in enumerate(sets):
        down = {o.tracker for o in out if o.lost_tick <= k and (o.rejoined_tick is None or k < o.rejoined_tick)}
        assert set(range(4)) - down == s
    for o in out:
        assert o.rejoined_tick is None or o.rejoined_tick > o.lost_tick


# ------------------------------------------------------------------ the score of a bag with a lost tracker


def _bag_with_a_lost_tracker(bag_dir: Path, *, with_live_topic: bool = True) -> None:
    omap = ObstacleMap("box", [[-5, 5], [-5, 5]], [np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])])
    w = BagWriter(bag_dir)

    def put(topic: str, type_name: str, profile: object, tick: int, msg: object) -> None:
        if not w.has_topic(topic):
            w.add_topic(topic, type_name, [profile_to_dict(profile)])  # type: ignore[arg-type]
        w.write(topic, tick * DT_NS, serialize_message(msg))

    config = {"method": "dynamic-ellipsoid", "seed": 1, "map": "box", "num_trackers": 2, "num_targets": 1,
              "dt_s": DT_S}
    put("/run/config", "std_msgs/msg/String", qos.LATCHED, 0, world_msgs.encode_run_config(config))
    put("/map/obstacles", "visualization_msgs/msg/MarkerArray", qos.LATCHED, 0, map_msgs.encode_obstacles(omap))
    put("/map/ellipsoids", "visualization_msgs/msg/MarkerArray", qos.LATCHED, 0,
        map_msgs.encode_ellipsoids([Ellipsoid.from_axes([0.0, 0.0], [4.0, 4.0])]))
    for k in range(12):
        live = [0] if k >= 6 else [0, 1]  # tracker 1 answered up to tick 2, missed 3..5, lost from 6
        put("/clock", "rosgraph_msgs/msg/Clock", CLOCK_QOS, k, clock_of_tick(k))
        for i in live:
            put(f"/tracker_{i}/odom", "nav_msgs/msg/Odometry", qos.LOCKSTEP, k,
                world_msgs.encode_odom(i, k, [-3.0, -3.0 + i, 0.0, 0.0, 0.0]))
            if i == 0 or k <= 2:
                put(f"/tracker_{i}/cmd_accel", "geometry_msgs/msg/AccelStamped", qos.LOCKSTEP, k,
                    world_msgs.encode_cmd(k, [0.0, 0.0]))
        put("/targets/poses", "geometry_msgs/msg/PoseArray", qos.LOCKSTEP, k,
            world_msgs.encode_target_poses(k, np.array([[3.0, 3.0]]), np.array([0.0])))
        put("/targets/viewpoints", "geometry_msgs/msg/PoseArray", qos.LOCKSTEP, k,
            world_msgs.encode_viewpoints(k, np.array([[3.0, 3.0]]), np.array([0.0]), 1.0))
        if with_live_topic:
            put(LIVE_TRACKERS, "std_msgs/msg/Int32MultiArray", qos.LOCKSTEP, k, world_msgs.encode_live_trackers(k, live))
    w.close()


def test_the_score_lists_the_lost_tracker(tmp_path: Path) -> None:
    _bag_with_a_lost_tracker(tmp_path / "bag")
    score = score_run(load_run(tmp_path / "bag"))
    assert score.trackers_lost == [TrackerOutage(1, 6, 6 * DT_S, 2, None, None)]
    out = score_paths([tmp_path / "bag"], tmp_path / "score", figures=False)
    assert json.loads(out.json_path.read_text())["trackers_lost"] == [
        {"tracker": 1, "lost_tick": 6, "lost_s": 0.75, "last_command_tick": 2, "rejoined_tick": None,
         "rejoined_s": None}]
    assert "tracker_1 lost at tick 6 (0.750 s sim time), last command for tick 2, did not rejoin" in out.table


def test_a_bag_without_the_live_topic_says_so(tmp_path: Path) -> None:
    _bag_with_a_lost_tracker(tmp_path / "bag", with_live_topic=False)
    score = score_run(load_run(tmp_path / "bag"))
    assert score.trackers_lost is None
    out = score_paths([tmp_path / "bag"], tmp_path / "score", figures=False)
    assert "trackers lost: not recorded" in out.table


# ------------------------------------------------------------------ exit code


@pytest.mark.parametrize(
    ("completed", "crashed", "lost", "tolerate", "code"),
    [
        (True, [], [], False, 0),
        (True, [], ["tracker_1"], False, 1),  # hung: no crash, but lost
        (True, [], ["tracker_1"], True, 0),
        (True, ["tracker_1"], ["tracker_1"], False, 1),
        (True, ["tracker_1"], ["tracker_1"], True, 0),
        (True, ["coordinator"], [], True, 1),  # an essential node is never tolerated
        (False, [], [], True, 1),
    ],
)
def test_exit_code(completed: bool, crashed: list[str], lost: list[str], tolerate: bool, code: int) -> None:
    r = MissionResult(Path("."), Path("bag"), completed, False, crashed, "x", lost_trackers=lost,
                      tolerate_lost=tolerate)
    assert r.exit_code == code
    r.interrupted = True
    assert r.exit_code == 130
