"""The map node, the coordinator and the world in one process (monitoring_bringup.node_host, the
launcher's default layout): argument checks, node names, the launcher's commands, and (slow) the
same bag as with each node in its own process (`--separate-world-coordinator`).

The default suite runs the shared layout end to end in tests/test_trackers_per_process.py (every
contract topic in the bag, the three nodes' lines in the shared log)."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ellipsoid_map.errors import ConfigError
from monitoring_bringup.launch.launcher import SHARED_PROCESS, WORLD, MissionConfig, node_specs
from monitoring_bringup.launch.run_params import RunSettings
from monitoring_bringup.node_host import NODES, parse_nodes

REPO = Path(__file__).resolve().parents[1]
RUN = REPO / "scripts" / "run_mission.py"


def test_parse_nodes() -> None:
    assert parse_nodes(["--nodes", "map_node,coordinator,world", "--held", "world", "--ros-args", "--nodes", "x"]) == (
        ["map_node", "coordinator", "world"], ["world"])
    assert parse_nodes(["--nodes", "world"]) == (["world"], [])
    for argv, message in (
        (["--ros-args", "-r", "a:=b"], "node_host: the following arguments are required: --nodes"),
        (["--nodes", "coordinator,tracker"], "unknown node 'tracker': expected some of map_node, coordinator, world"),
        (["--nodes", "world", "--held", "map"], "unknown node 'map'"),
        (["--nodes", ""], "--nodes: at least one node is made at once"),
        (["--nodes", "world,world"], "each node at most once"),
        (["--nodes", "coordinator", "--held", "world"], "--held 'world': not in --nodes 'coordinator'"),
        (["--nodes", "coordinator", "--held", "coordinator"], "--held 'coordinator': only world can be held"),
        (["--nodes", "world", "--extra"], "unrecognized arguments: --extra"),
    ):
        with pytest.raises(ConfigError, match=message):
            parse_nodes(argv)


def test_a_bad_node_list_is_one_line_and_exit_2() -> None:
    res = subprocess.run([sys.executable, "-m", "monitoring_bringup.node_host", "--nodes", "world,nope"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "unknown node 'nope'" in res.stderr, res.stderr


def test_host_names_are_the_nodes_own() -> None:
    """NODES keys are the node modules' NODE_NAMEs (the names params sections and remap prefixes use)."""
    for name, (module, cls) in NODES.items():
        mod = importlib.import_module(module)
        assert name == mod.NODE_NAME and hasattr(mod, cls)
    assert WORLD == importlib.import_module("target_sim.node").NODE_NAME


def _subscribed(node: object, name: str) -> set[str]:
    try:
        return {t for t, _ in node.get_subscriber_names_and_types_by_node(name, "/")}  # type: ignore[attr-defined]
    except Exception:  # noqa: BLE001 (not discovered yet)
        return set()


def _published(node: object, name: str) -> set[str]:
    try:
        return {t for t, _ in node.get_publisher_names_and_types_by_node(name, "/")}  # type: ignore[attr-defined]
    except Exception:  # noqa: BLE001 (not discovered yet)
        return set()


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_the_host_starts_its_held_world_on_the_start_signal(ros_env: dict[str, str]) -> None:
    """node_host with the map node, the coordinator and a held world: the world is made at once, takes the
    map and says it is ready, but sends tick 0 (its target poses) only on START_LATER_SIGNAL; a remap scoped
    to the world (`world:from:=to`) moves the world's input and not the coordinator's; SIGINT then stops all
    cleanly (exit 0)."""
    import signal
    import threading
    import time

    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from coordinator import DEFAULT_PARAMS_FILE
    from monitoring_common import contract
    from monitoring_common.codec import qos
    from monitoring_common.supervision import START_LATER_SIGNAL

    cmd = [sys.executable, "-m", "monitoring_bringup.node_host", "--nodes", "map_node,coordinator,world", "--held",
           "world", "--ros-args", "--params-file", str(DEFAULT_PARAMS_FILE), "-p", "map_node:map_file:=jagged",
           "-r", f"world:{contract.LIVE_TRACKERS}:=/moved_live"]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)  # type: ignore[arg-type]
    reader.start()
    context = Context()
    rclpy.init(context=context)
    observer = Node("observer", context=context)
    from geometry_msgs.msg import PoseArray
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=context)
    executor.add_node(observer)

    poses: list[object] = []
    observer.create_subscription(PoseArray, contract.TARGET_POSES, poses.append, qos.LOCKSTEP)

    def wait(cond, what: str, timeout_s: float = 60.0) -> None:  # noqa: ANN001
        deadline = time.monotonic() + timeout_s
        while not cond():
            assert time.monotonic() < deadline and proc.poll() is None, f"{what}\n{''.join(lines)}"
            time.sleep(0.1)

    try:
        wait(lambda: any("[world]: world ready" in ln for ln in lines), "the held world's ready line")
        wait(lambda: contract.TARGET_POSES in _published(observer, "world"), "the world's publishers")
        assert "(tick 0 on the start signal)" in "".join(lines)
        assert "/moved_live" in _published(observer, "world")
        assert contract.LIVE_TRACKERS not in _published(observer, "world")
        assert contract.LIVE_TRACKERS in _subscribed(observer, "coordinator")
        deadline = time.monotonic() + 1.5
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert not poses, "a held world sent tick 0 before the start signal"
        proc.send_signal(START_LATER_SIGNAL)
        deadline = time.monotonic() + 30
        while not poses and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert poses, "".join(lines)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0, "".join(lines)
    finally:
        proc.kill()
        observer.destroy_node()
        rclpy.shutdown(context=context)
    reader.join(timeout=5)
    text = "".join(lines)
    assert "Traceback" not in text, text


def _specs(tmp_path: Path, separate: bool) -> list:  # noqa: ANN401
    settings = RunSettings(map_file="jagged", method="dynamic-ellipsoid", num_trackers=2, num_targets=3,
                           duration_s=5.0, seed=1)
    cfg = MissionConfig(settings=settings, out_dir=tmp_path, separate_world_coordinator=separate)
    return node_specs(cfg, tmp_path / "params.yaml", tmp_path / "bag", tmp_path / "s.json")


def test_the_default_layout_shares_one_process(tmp_path: Path) -> None:
    specs = _specs(tmp_path, separate=False)
    assert [s.name for s in specs] == ["recorder", SHARED_PROCESS, "tracker_0", "tracker_1"]
    shared = specs[1]
    assert shared.essential and shared.members == ("map_node", "coordinator", "world") and shared.later == ("world",)
    assert shared.nodes == ("map_node", "coordinator", "world") == shared.ready_nodes
    argv = shared.argv
    assert argv[argv.index("-m") + 1:argv.index("--ros-args")] == [
        "monitoring_bringup.node_host", "--nodes", "map_node,coordinator,world", "--held", "world"]
    assert str(tmp_path / "params.yaml") in argv
    # the world's remaps name the world: the map node and the coordinator in the same process keep /map/*
    remaps = [argv[k + 1] for k, a in enumerate(argv) if a == "-r"]
    assert remaps == [f"world:/map/{t}:=/recorder_gate/map/{t}" for t in ("obstacles", "ellipsoids", "graph")]


def test_the_separate_layout_has_the_same_node_arguments(tmp_path: Path) -> None:
    shared = _specs(tmp_path, separate=False)[1].argv
    specs = {s.name: s.argv for s in _specs(tmp_path, separate=True)}
    assert list(specs) == ["recorder", "map", "coordinator", "tracker_0", "tracker_1", "world"]
    ros = shared[shared.index("--ros-args"):]
    assert specs["world"][specs["world"].index("--ros-args"):] == ros
    assert specs["coordinator"][specs["coordinator"].index("--ros-args"):] == ros[:3]
    assert specs["map"][specs["map"].index("--ros-args"):] == ros[:3]


def _run(out: Path, *extra: str) -> str:
    cmd = [sys.executable, str(RUN), "--map", "jagged", "--method", "dynamic-ellipsoid", "--trackers", "4",
           "--targets", "15", "--duration", "20", "--seed", "1", "--out", str(out), "--no-score", *extra]
    done = subprocess.run(cmd, env={**os.environ, "PYTHONUNBUFFERED": "1"}, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stderr


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(1300)
def test_the_shared_process_records_the_same_bag_as_separate_ones(ros_env: dict[str, str], tmp_path: Path) -> None:
    """Same seed, both layouts: byte-identical bags (scripts/compare_bags.py: every message, MPC
    statistics by count since their solve times are wall clock)."""
    shared = _run(tmp_path / "shared")
    separate = _run(tmp_path / "separate", "--separate-world-coordinator")
    assert f"world started in {SHARED_PROCESS}" in shared and "world started\n" in separate
    assert sorted(p.name for p in (tmp_path / "separate" / "logs").iterdir()) == [
        "coordinator.log", "map.log", "recorder.log", "trackers_0-1.log", "trackers_2-3.log", "world.log"]
    res = subprocess.run([sys.executable, str(REPO / "scripts" / "compare_bags.py"), str(tmp_path / "shared" / "bag"),
                          str(tmp_path / "separate" / "bag")], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0 and res.stdout.startswith("IDENTICAL"), res.stdout + res.stderr
