"""The `world` node with real processes: map node, stub controllers, an observer; lockstep, kill, rejoin."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml

from helpers.node_process import spin_until
from helpers.stub_controller import read_record, stub_command
from monitoring_common.codec import qos, sim_time, world_msgs
from target_sim.plants import braking_command, step_plant

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
STUB = REPO / "tests" / "helpers" / "stub_controller.py"
DT = sim_time.DT_S
SUBSTEPS = 4


class Processes:
    """Child processes of one test, each logging to its own file; stopped by pid at teardown."""

    def __init__(self, env: dict[str, str], log_dir: Path) -> None:
        self.env = env
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "w")
        proc = subprocess.Popen(argv, env=self.env, stdout=log, stderr=subprocess.STDOUT, cwd=REPO)
        self.procs[name] = proc
        return proc

    def log(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text()

    def stop_all(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self.procs.values():
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@pytest.fixture
def procs(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Processes]:
    p = Processes(ros_env, tmp_path)
    try:
        yield p
    finally:
        p.stop_all()


class Observer:
    """In-test rclpy node (own Context): /clock, odometry and /run/config as it sees them.

    A passive subscriber is not in the lockstep, so when it stalls the world's depth-10 writer
    history may overwrite samples it has not fetched: exact per-tick checks use the stub
    controllers' records instead (they cannot fall behind).
    """

    def __init__(self, num_trackers: int) -> None:
        import rclpy
        from nav_msgs.msg import Odometry
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("world_test_observer", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clock: list[int] = []
        self.odom: list[dict[int, np.ndarray]] = [{} for _ in range(num_trackers)]
        self.run_config: dict | None = None
        n = self.node
        n.create_subscription(Clock, "/clock", self._clock, 1000)
        for i in range(num_trackers):
            n.create_subscription(
                Odometry, f"/tracker_{i}/odom", lambda m, i=i: self._odom(i, m), qos.LOCKSTEP
            )
        n.create_subscription(String, "/run/config", self._config, qos.LATCHED)

    def _clock(self, msg) -> None:  # noqa: ANN001
        self.clock.append(sim_time.tick_of_stamp(msg.clock))

    def _odom(self, i: int, msg) -> None:  # noqa: ANN001
        tick, state = world_msgs.decode_odom(msg)
        self.odom[i][tick] = state

    def _config(self, msg) -> None:  # noqa: ANN001
        self.run_config = world_msgs.decode_run_config(msg)

    def spin_until(self, done: Callable[[], bool], timeout_s: float, what: str) -> None:
        spin_until(self.executor, done, timeout_s, what)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


@pytest.fixture
def observer_factory(ros_env: dict[str, str]) -> Iterator[Callable[[int], Observer]]:
    made: list[Observer] = []

    def make(num_trackers: int) -> Observer:
        made.append(Observer(num_trackers))
        return made[-1]

    try:
        yield make
    finally:
        for o in made:
            o.close()


def write_map(tmp_path: Path) -> Path:
    path = tmp_path / "wall.yaml"
    path.write_text(
        "name: wall\nbounds: [[-6, 6], [-3, 3]]\n"
        "obstacles:\n  - [[-0.5, -3], [0.5, -3], [0.5, 1], [-0.5, 1]]\n"
    )
    return path


def write_params(tmp_path: Path, shared: dict, world: dict) -> Path:
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": shared}, "world": {"ros__parameters": world}}))
    return path


def map_argv(map_file: Path) -> list[str]:
    return [sys.executable, "-m", "map_publisher.node", "--ros-args", "-p", f"map_file:={map_file}"]


def world_argv(params: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "target_sim.node", "--ros-args", "--params-file", str(params), *extra]


def wait_for_log(procs: Processes, name: str, text: str, observer: Observer, timeout_s: float) -> None:
    observer.spin_until(lambda: text in procs.log(name), timeout_s, f"'{text}' in the {name} log")


def contiguous(ticks: list[int]) -> bool:
    return ticks == list(range(ticks[0], ticks[0] + len(ticks)))


def _matches(state: np.ndarray, expected: np.ndarray) -> bool:
    d = state - expected
    d[2] = math.remainder(d[2], 2 * math.pi)
    return bool(np.max(np.abs(d)) < 1e-9)


def transition_kind(before: np.ndarray, after: np.ndarray, tick: int, index: int) -> str:
    """Which command took the plant from odom k to odom k+1: 'stub', 'brake', or 'other'."""
    for kind, u in (("stub", stub_command(tick, index)), ("brake", braking_command(before, DT))):
        if _matches(after, step_plant(before, u, DT, SUBSTEPS)):
            return kind
    return "other"


def runs(ticks: list[int]) -> list[list[int]]:
    out: list[list[int]] = [[ticks[0]]]
    for t in ticks[1:]:
        if t == out[-1][-1] + 1:
            out[-1].append(t)
        else:
            out.append([t])
    return out


def odom_of(record: dict) -> dict[int, np.ndarray]:
    return {k: np.array(v) for k, v in record["odom"].items()}


def run_kill_scenario(
    procs: Processes, obs: Observer, tmp_path: Path, duration_s: float, stub0_delay_s: float, rejoin: bool
) -> None:
    """2 stub controllers; SIGKILL tracker 1's at tick >= 24; optionally restart it once it is lost."""
    seed, lost_after = 11, 2
    total = int(duration_s / DT)
    map_file = write_map(tmp_path)
    params = write_params(
        tmp_path,
        # use_sim_time as the launcher sets it for every node: the world must still time out on wall time.
        {"map_file": str(map_file), "num_trackers": 2, "num_targets": 3, "seed": seed, "method": "dynamic",
         "duration_s": duration_s, "use_sim_time": True},
        {"cmd_timeout_s": 1.0, "startup_timeout_s": 60.0, "lost_after": lost_after, "progress_period_s": 5.0,
         "plant_substeps": SUBSTEPS},
    )
    rec = {name: tmp_path / f"{name}.jsonl" for name in ("stub0", "stub1", "stub1_again")}
    procs.start("map", map_argv(map_file))
    # Tracker 0 answers after a delay: paces the run so the kill (and a restart) land mid-run.
    delay = ["--delay-s", str(stub0_delay_s)]
    procs.start("stub0", [sys.executable, str(STUB), "0", *delay, "--record", str(rec["stub0"])])
    stub1 = procs.start("stub1", [sys.executable, str(STUB), "1", "--record", str(rec["stub1"])])
    world = procs.start("world", world_argv(params))

    # Progress as tracker 0's controller sees it (in the lockstep, so never behind by more than a tick).
    def tick0() -> int:
        return max(read_record(str(rec["stub0"]))["odom"], default=-1)

    obs.spin_until(lambda: tick0() >= 24, 90, "odometry tick 24 at tracker 0's controller")
    stub1.send_signal(signal.SIGKILL)
    stub1.wait(timeout=10)
    killed_at = tick0()  # odom k was out: every command before k had arrived
    wait_for_log(procs, "world", "tracker_1 lost", obs, 30)
    if rejoin:
        lost_tick = tick0()
        obs.spin_until(lambda: tick0() >= lost_tick + 8, 30, "the run to go on without tracker_1")
        procs.start("stub1_again", [sys.executable, str(STUB), "1", "--record", str(rec["stub1_again"])])
        wait_for_log(procs, "world", "tracker_1 rejoined", obs, 60)
    obs.spin_until(lambda: world.poll() is not None, 120, "the world to finish")
    obs.spin_for(0.5)  # drain
    procs.stop_all()  # stubs flush and exit

    log = procs.log("world")
    assert world.returncode == 0, log
    assert f"finished: tick {total}" in log
    assert "world ready" in log and "tick 40, sim time 5.000 s" in log
    assert "tracker_0 missed" not in log and "tracker_0 lost" not in log

    # Tracker 0's controller saw every tick of /clock, poses, viewpoints and its odometry, to the end,
    # and each step applied exactly its command.
    r0 = read_record(str(rec["stub0"]))
    clock = sorted(r0["clock"])
    assert contiguous(clock) and clock[0] <= 1 and clock[-1] == total
    assert sorted(r0["poses"]) == list(range(total + 1)) == sorted(r0["viewpoints"])
    odom0 = odom_of(r0)
    assert sorted(odom0) == list(range(total + 1))
    assert [transition_kind(odom0[k], odom0[k + 1], k, 0) for k in range(total)] == ["stub"] * total

    # Tracker 1 until the kill: every tick, its commands applied.
    odom1 = odom_of(read_record(str(rec["stub1"])))
    t1 = sorted(odom1)
    assert t1 == list(range(len(t1))) and t1[-1] >= killed_at - 1
    assert [transition_kind(odom1[k], odom1[k + 1], k, 1) for k in t1[:-1]] == ["stub"] * (len(t1) - 1)
    # Then lost_after timeouts: braking steps, the lost warning at the last published odometry L.
    # (The observer may join late, but the last 10 odometry samples before the loss stay in the
    # world's transient-local history, since nothing else is published on that topic while lost.)
    seen1 = obs.odom[1]
    last = max(k for k in seen1 if not rejoin or k <= t1[-1] + lost_after)
    assert killed_at <= last < total - 8
    assert log.count("tracker_1 missed its cmd_accel") >= lost_after
    assert f"tracker_1 lost after {lost_after} missed ticks (tick {last})" in log
    for k in range(last - lost_after + 1, last):
        assert transition_kind(seen1[k], seen1[k + 1], k, 1) == "brake", k
    if rejoin:
        # While lost no odometry; after the rejoin every tick again, with its commands applied.
        odom1b = odom_of(read_record(str(rec["stub1_again"])))
        resumed = sorted(k for k in odom1b if k > last)
        assert resumed and contiguous(resumed) and resumed[-1] == total and resumed[0] > last + 1
        assert not any(last < k < resumed[0] for k in seen1)
        kinds = [transition_kind(odom1b[k], odom1b[k + 1], k, 1) for k in resumed[:-1]]
        assert kinds == ["stub"] * (len(resumed) - 1)
    else:
        assert max(seen1) == last  # never published again

    cfg = obs.run_config
    assert cfg is not None
    assert cfg["map"] == "wall" and cfg["seed"] == seed
    assert cfg["num_trackers"] == 2 and cfg["num_targets"] == 3
    assert cfg["method"] == "dynamic" and cfg["dt_s"] == DT and cfg["cmd_timeout_s"] == 1.0
    assert cfg["total_ticks"] == total and len(cfg["initial_tracker_poses"]) == 2
    initial = np.array(cfg["initial_tracker_poses"])
    np.testing.assert_array_equal(initial[:, :2], [odom0[0][:2], odom1[0][:2]])


def test_lockstep_with_stub_controllers_survives_a_killed_controller(
    procs: Processes, observer_factory: Callable[[int], Observer], tmp_path: Path
) -> None:
    run_kill_scenario(procs, observer_factory(2), tmp_path, duration_s=12.0, stub0_delay_s=0.01, rejoin=False)


def test_lockstep_ends_once_the_last_tick_is_answered_not_after_the_linger(
    procs: Processes, observer_factory: Callable[[int], Observer], tmp_path: Path
) -> None:
    """After `finished` the world waits for every live tracker's command of the last tick and the
    acknowledgements of what it published, then exits 0: long before a 20 s `finish_linger_s`."""
    obs = observer_factory(2)
    total = 16
    map_file = write_map(tmp_path)
    params = write_params(
        tmp_path,
        {"map_file": str(map_file), "num_trackers": 2, "num_targets": 3, "seed": 3, "method": "dynamic",
         "duration_s": total * DT},
        {"cmd_timeout_s": 5.0, "startup_timeout_s": 60.0, "finish_linger_s": 20.0, "plant_substeps": SUBSTEPS},
    )
    rec = tmp_path / "stub0.jsonl"
    procs.start("map", map_argv(map_file))
    procs.start("stub0", [sys.executable, str(STUB), "0", "--record", str(rec)])
    procs.start("stub1", [sys.executable, str(STUB), "1", "--delay-s", "0.2"])  # the last to answer
    world = procs.start("world", world_argv(params))
    wait_for_log(procs, "world", f"finished: tick {total}", obs, 90)
    finished = time.monotonic()
    obs.spin_until(lambda: world.poll() is not None, 15, "the world to exit before its 20 s linger")
    assert world.returncode == 0 and time.monotonic() - finished < 10.0, procs.log("world")
    assert sorted(read_record(str(rec))["odom"]) == list(range(total + 1))
    assert "not acknowledged" not in procs.log("world")


@pytest.mark.slow
def test_killed_controller_restarted_rejoins(
    procs: Processes, observer_factory: Callable[[int], Observer], tmp_path: Path
) -> None:
    run_kill_scenario(procs, observer_factory(2), tmp_path, duration_s=30.0, stub0_delay_s=0.03, rejoin=True)


def test_bad_parameter_is_one_line_error_exit_2(ros_env: dict[str, str]) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "target_sim.node", "--ros-args", "-p", "num_targets:=-2"],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "error: world parameter 'num_targets' = -2: must be >= 0" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_realtime_mode_advances_at_wall_rate_with_the_newest_commands(
    procs: Processes, observer_factory: Callable[[int], Observer], tmp_path: Path
) -> None:
    # The start-up timeout leaves tracker 0's stub time for DDS discovery on a loaded machine (3 s was
    # once too short); tracker 1, without a controller, is lost after it plus two command timeouts.
    duration_s, rate = 16.0, 2.0
    total = int(duration_s / DT)
    map_file = write_map(tmp_path)
    params = write_params(
        tmp_path,
        {"map_file": str(map_file), "num_trackers": 2, "num_targets": 2, "seed": 3, "duration_s": duration_s},
        {"realtime": True, "realtime_rate": rate, "cmd_timeout_s": 0.5, "startup_timeout_s": 6.0,
         "lost_after": 2},
    )
    obs = observer_factory(2)
    procs.start("map", map_argv(map_file))
    procs.start("stub0", [sys.executable, str(STUB), "0"])  # no controller for tracker 1
    wait_for_log(procs, "stub0", "ready", obs, 60)
    world = procs.start("world", world_argv(params))
    wait_for_log(procs, "world", "world ready", obs, 60)
    started = time.monotonic()
    obs.spin_until(lambda: world.poll() is not None, 60, "the world to finish")
    wall = time.monotonic() - started
    obs.spin_for(0.3)
    log = procs.log("world")
    assert world.returncode == 0 and "finished" in log
    assert wall >= 0.9 * duration_s / rate  # paced by the wall clock, not by the controllers
    assert "tracker_1 lost" in log and "tracker_0 lost" not in log
    assert obs.clock[-1] == total
    # Zero-order hold: each step of tracker 0 used one of its stub's commands (or braked before the first).
    seen0 = obs.odom[0]
    pairs = [k for k in sorted(seen0) if k + 1 in seen0]  # the observer may miss samples (see Observer)
    assert len(pairs) >= total // 2
    for k in pairs:
        before, after = seen0[k], seen0[k + 1]
        candidates = [braking_command(before, DT)] + [stub_command(j, 0) for j in range(k + 1)]
        assert any(_matches(after, step_plant(before, u, DT, SUBSTEPS)) for u in candidates), k
    assert "tracker_0 missed" not in log
