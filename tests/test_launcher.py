"""Launcher: run parameters, command-line errors, stopping children (SIGINT -> SIGTERM -> SIGKILL),
and whole missions with stand-in nodes around the real recorder (tracker crash goes on, map crash
stops, Ctrl-C leaves a closed bag and no stray process)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml

from ellipsoid_map.errors import ConfigError
from helpers.processes import processes_of
from helpers.shm import participant_segments, remove_stale
from monitoring_bringup.bag.reader import open_bag
from monitoring_bringup.launch.launcher import DomainLock, MissionConfig, child_env, node_specs, run_mission
from monitoring_bringup.launch.processes import (
    ChildSpec,
    StopTimeouts,
    group_alive,
    start_child,
    stop_children,
)
from monitoring_bringup.launch.run_params import (
    LOCKSTEP_GRACE_S,
    RunSettings,
    base_params,
    merge_params,
    read_user_params,
)

REPO = Path(__file__).resolve().parents[1]
RUN = REPO / "scripts" / "run_mission.py"

STANDIN = textwrap.dedent(
    """
    import signal, sys, time
    name, behaviour = sys.argv[1], sys.argv[2]
    if "ignore-int" in behaviour:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    if "ignore-term" in behaviour:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if "crash-early" in behaviour:
        print(f"{name}: cannot start", flush=True)
        sys.exit(4)
    print(f"[INFO] {name} ready", flush=True)
    if "grandchild" in behaviour:
        import subprocess
        subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", sys.argv[3]])
    if "crash" in behaviour:
        time.sleep(0.5)
        print(f"{name}: something broke", flush=True)
        sys.exit(3)
    if "finish" in behaviour:
        time.sleep(1.5)
        print(f"{name}: finished", flush=True)
        sys.exit(0)
    try:
        while True:
            time.sleep(0.05)
    except KeyboardInterrupt:
        sys.exit(0)
    """
)


def settings(**over: object) -> RunSettings:
    base = dict(map_file="jagged", method="dynamic-ellipsoid", num_trackers=2, num_targets=3,
                duration_s=5.0, seed=1)
    return RunSettings(**{**base, **over})  # type: ignore[arg-type]


# ------------------------------------------------------------------ parameters


def test_params_yaml_shared_and_world_sections() -> None:
    p = base_params(settings(realtime=True))
    shared = p["/**"]["ros__parameters"]
    assert shared == {"map_file": "jagged", "lattice_spacing": 0.0, "num_trackers": 2, "num_targets": 3,
                      "seed": 1, "method": "dynamic-ellipsoid", "duration_s": 5.0,
                      "r_max_m": 2.0, "view_half_angle_deg": 30.0, "visit_rule": "any"}
    assert p["world"]["ros__parameters"]["realtime"] is True
    assert p["world"]["ros__parameters"]["use_sim_time"] is True  # the world alone: nobody else reads /clock
    assert p["map_node"]["ros__parameters"]["strict"] is False
    assert base_params(settings(strict=True))["map_node"]["ros__parameters"]["strict"] is True
    assert "tracker_start_seed" not in p["world"]["ros__parameters"]
    fixed = base_params(settings(visit_rule="current", fixed_tracker_starts=True))
    assert fixed["/**"]["ros__parameters"]["visit_rule"] == "current"
    assert fixed["world"]["ros__parameters"]["tracker_start_seed"] == 0
    with pytest.raises(ConfigError, match="--visit-rule 'first': expected one of current, assigned, any"):
        settings(visit_rule="first").validate()
    assert "coordinator" not in p  # realtime: the nodes' own (short) graces
    lockstep = base_params(settings())
    assert lockstep["coordinator"]["ros__parameters"]["odom_grace_s"] == LOCKSTEP_GRACE_S
    assert lockstep["/**/tracker_mpc"]["ros__parameters"]["assignment_grace_s"] == LOCKSTEP_GRACE_S


def test_user_params_merge_and_checks(tmp_path: Path) -> None:
    f = tmp_path / "p.yaml"
    f.write_text("coordinator:\n  ros__parameters:\n    w_staleness_mps: 4.0\n/**:\n  ros__parameters:\n"
                 "    lattice_spacing: 0.8\n")
    merged = merge_params(base_params(settings()), read_user_params(f))
    assert merged["coordinator"]["ros__parameters"] == {"odom_grace_s": LOCKSTEP_GRACE_S, "w_staleness_mps": 4.0}
    assert merged["/**"]["ros__parameters"]["lattice_spacing"] == 0.8
    f.write_text("/**:\n  ros__parameters:\n    num_trackers: 9\n")
    with pytest.raises(ConfigError, match="num_trackers is set by the launcher; use --trackers"):
        merge_params(base_params(settings()), read_user_params(f))
    f.write_text("world:\n  realtime: true\n")
    with pytest.raises(ConfigError, match="exactly 'ros__parameters'"):
        read_user_params(f)
    f.write_text("world: [unclosed")
    with pytest.raises(ConfigError, match="not valid YAML"):
        read_user_params(f)


def test_node_commands(tmp_path: Path) -> None:
    """Each node its own process (--separate-world-coordinator; the shared default: tests/test_node_host.py)."""
    cfg = MissionConfig(settings=settings(), out_dir=tmp_path, separate_world_coordinator=True)
    specs = node_specs(cfg, tmp_path / "params.yaml", tmp_path / "bag", tmp_path / "s.json")
    assert [s.name for s in specs] == ["recorder", "map", "coordinator", "tracker_0", "tracker_1", "world"]
    assert [s.essential for s in specs] == [True, True, True, False, False, True]
    modules = [s.argv[s.argv.index("-m") + 1] for s in specs]
    assert modules == ["monitoring_bringup.record.recorder_node", "map_publisher.node", "coordinator.node",
                       "tracker_mpc.node", "tracker_mpc.node", "target_sim.node"]
    assert all(str(tmp_path / "params.yaml") in s.argv for s in specs)
    assert "__ns:=/tracker_1" in specs[4].argv and "tracker_index:=1" in specs[4].argv


def test_node_commands_with_several_trackers_per_process(tmp_path: Path) -> None:
    """K = 2 of 5 trackers: hosts of consecutive trackers (the last smaller), the same params file and
    node names; K = 1 keeps one tracker_mpc.node process per tracker (test_node_commands)."""
    cfg = MissionConfig(settings=settings(num_trackers=5), out_dir=tmp_path, trackers_per_process=2,
                        separate_world_coordinator=True)
    specs = node_specs(cfg, tmp_path / "params.yaml", tmp_path / "bag", tmp_path / "s.json")
    assert [s.name for s in specs] == ["recorder", "map", "coordinator", "trackers_0-1", "trackers_2-3",
                                       "trackers_4-4", "world"]
    hosts = specs[3:6]
    assert [h.members for h in hosts] == [("tracker_0", "tracker_1"), ("tracker_2", "tracker_3"), ("tracker_4",)]
    assert all(not h.essential and h.argv[h.argv.index("-m") + 1] == "tracker_mpc.host" for h in hosts)
    assert [h.argv[h.argv.index("--trackers") + 1] for h in hosts] == ["0,1", "2,3", "4"]
    assert all(str(tmp_path / "params.yaml") in h.argv and not any("__ns" in a for a in h.argv) for h in hosts)
    recorder = specs[0].argv
    assert "'/tracker_4/tracker_mpc'" in next(a for a in recorder if a.startswith("expected_nodes"))


def test_node_processes_run_one_blas_thread_unless_told(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    env = child_env(17)
    assert env["OPENBLAS_NUM_THREADS"] == "1" and env["OMP_NUM_THREADS"] == "3"
    assert env["ROS_DOMAIN_ID"] == "17"


def test_trackers_per_process_choice() -> None:
    from monitoring_bringup.launch.run_params import tracker_groups, trackers_per_process

    cores = os.cpu_count() or 1
    assert trackers_per_process(1, None) == 1 and trackers_per_process(cores, None) == 1
    assert trackers_per_process(2 * cores, None) == 2  # the 4-tracker run on 2 cores: two hosts of 2
    for n in (3, 4, 9, 16, 64, 100, 1000):
        k = trackers_per_process(n, None)
        groups = tracker_groups(n, k)
        assert len(groups) >= min(n, os.cpu_count() or 1) and k <= 25, (n, k)
        assert [i for g in groups for i in g] == list(range(n))
    assert trackers_per_process(4, 4) == 4
    for bad, message in ((0, "need at least 1"), (-3, "need at least 1"), (5, "more than the run's 4 trackers")):
        with pytest.raises(ConfigError, match=rf"--trackers-per-process {bad}: {message}"):
            trackers_per_process(4, bad)


def test_a_host_is_ready_once_each_of_its_trackers_is(tmp_path: Path) -> None:
    from monitoring_bringup.launch.processes import Child

    log = tmp_path / "trackers_0-1.log"
    log.write_text("[INFO] [1.0] [tracker_0.tracker_mpc]: tracker_0 waiting for the map\n")
    child = Child(ChildSpec("trackers_0-1", ["x"], members=("tracker_0", "tracker_1")), None, log, 0.0)  # type: ignore[arg-type]
    assert child.ready_count() == 0 and not child.is_ready()
    with open(log, "a") as f:
        f.write("[INFO] [2.0] [tracker_1.tracker_mpc]: tracker_1 ready: fatrop (compiled)\n"
                "[INFO] [2.1] [tracker_0.tracker_mpc]: tracker_7 ready: not a member\n[INFO] tracker_0 rea")
    assert child.ready_count() == 1 and not child.is_ready()  # the unfinished line is not read yet
    with open(log, "a") as f:
        f.write("dy: fatrop\n")
    assert child.ready_count() == 2 and child.is_ready()


def test_the_tracker_host_refuses_bad_indices() -> None:
    from tracker_mpc.host import parse_indices

    assert parse_indices(["--trackers", "3,1", "--ros-args", "--trackers", "x"]) == [3, 1]
    for argv, message in ((["--ros-args"], "--trackers I,J,... is required"), (["--trackers", "1,a"], "integers"),
                          (["--trackers", "1,1"], "distinct"), (["--trackers", "-1"], "distinct and >= 0")):
        with pytest.raises(ConfigError, match=message):
            parse_indices(argv)
    res = subprocess.run([sys.executable, "-m", "tracker_mpc.host", "--trackers", "0,0"], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "distinct" in res.stderr, res.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--map", "jagged", "--duration", "-1"], "error: --duration -1.0: must be > 0 s"),
        (["--map", "/no/such/map.yaml"], "/no/such/map.yaml"),
        (["--map", "jagged", "--trackers", "0"], "error: --trackers 0: need at least 1"),
        (["--map", "jagged", "--trackers-per-process", "0"], "error: --trackers-per-process 0: need at least 1"),
        (["--map", "jagged", "--trackers-per-process", "-2"], "error: --trackers-per-process -2: need at least 1"),
        (["--map", "jagged", "--trackers", "3", "--trackers-per-process", "4"],
         "error: --trackers-per-process 4: more than the run's 3 trackers"),
    ],
)
def test_cli_errors_are_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    res = subprocess.run([sys.executable, str(RUN), *args, "--out", str(tmp_path / "run")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stderr
    assert message in res.stderr and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr


def test_an_existing_run_is_kept_unless_overwrite(tmp_path: Path) -> None:
    from monitoring_bringup.launch.launcher import Mission

    out = tmp_path / "run"
    (out / "bag").mkdir(parents=True)
    (out / "bag" / "bag_0.mcap").write_bytes(b"old")
    (out / "logs").mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="already holds a run"):
        Mission(MissionConfig(settings=settings(), out_dir=out)).prepare()
    Mission(MissionConfig(settings=settings(), out_dir=out, overwrite=True)).prepare()
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "params.yaml"]  # only run outputs removed


def test_domain_lock_is_exclusive() -> None:
    first = DomainLock()
    try:
        with pytest.raises(ConfigError, match=f"domain {first.domain_id} is in use"):
            DomainLock(first.domain_id)
        second = DomainLock()
        assert second.domain_id != first.domain_id
        second.release()
    finally:
        first.release()


# ------------------------------------------------------------------ stopping children


def _standin(tmp_path: Path, name: str, behaviour: str, essential: bool = True) -> ChildSpec:
    script = tmp_path / "standin.py"
    if not script.exists():
        script.write_text(STANDIN)
    return ChildSpec(name, [sys.executable, str(script), name, behaviour, str(tmp_path)], essential)


def _wait_ready(child: object, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not child.is_ready():  # type: ignore[attr-defined]
        assert time.monotonic() < deadline, child.log_tail()  # type: ignore[attr-defined]
        time.sleep(0.05)


def test_stop_escalates_per_child(tmp_path: Path) -> None:
    env = dict(os.environ)
    polite = start_child(_standin(tmp_path, "polite", "wait"), tmp_path / "logs", env)
    stubborn = start_child(_standin(tmp_path, "stubborn", "ignore-int"), tmp_path / "logs", env)
    deaf = start_child(_standin(tmp_path, "deaf", "ignore-int ignore-term grandchild"), tmp_path / "logs", env)
    for c in (polite, stubborn, deaf):
        _wait_ready(c)
    stop_children([polite, stubborn, deaf], StopTimeouts(sigint_s=1.0, sigterm_s=1.0))
    assert polite.signals_sent == ["SIGINT"] and polite.poll() == 0
    assert stubborn.signals_sent == ["SIGINT", "SIGTERM"] and stubborn.poll() == -signal.SIGTERM
    assert deaf.signals_sent == ["SIGINT", "SIGTERM", "SIGKILL"] and deaf.poll() == -signal.SIGKILL
    deadline = time.monotonic() + 5.0  # the orphaned grandchild is reaped by init shortly after SIGKILL
    while any(group_alive(c.pid) for c in (polite, stubborn, deaf)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(group_alive(c.pid) for c in (polite, stubborn, deaf))  # grandchild went with its group


# ------------------------------------------------------------------ missions with stand-in nodes


def _factory(behaviours: dict[str, str]):  # noqa: ANN202
    def specs(cfg: MissionConfig, params_path: Path, bag_dir: Path, status_path: Path) -> list[ChildSpec]:
        real = node_specs(cfg, params_path, bag_dir, status_path)
        out = [real[0]]  # the real recorder
        for spec in real[1:]:
            out.append(_standin(cfg.out_dir.parent, spec.name, behaviours.get(spec.name, "wait"), spec.essential))
        return out

    return specs


def _mission(tmp_path: Path, behaviours: dict[str, str]) -> MissionConfig:
    """Stand-ins by node process name: each node its own process (the shared process: _shared_mission)."""
    return MissionConfig(settings=settings(), out_dir=tmp_path / "run", score=False,
                         stop_timeouts=StopTimeouts(sigint_s=3.0, sigterm_s=2.0), spec_factory=_factory(behaviours),
                         separate_world_coordinator=True)


# A stand-in for the shared process of map, coordinator and world (node_host): its two members log
# ready, the world starts on the launcher's START_LATER_SIGNAL, then finishes (exit 0) or crashes.
SHARED_STANDIN = textwrap.dedent(
    """
    import signal, sys, time
    from monitoring_common.supervision import START_LATER_SIGNAL
    behaviour = sys.argv[1]
    signal.pthread_sigmask(signal.SIG_BLOCK, {START_LATER_SIGNAL})
    print("[INFO] [map_node]: map_node ready", flush=True)
    print("[INFO] [coordinator]: coordinator ready", flush=True)
    print("[INFO] [world]: world ready: (tick 0 on the start signal)", flush=True)
    signal.sigwait({START_LATER_SIGNAL})
    print("[INFO] [world]: tick 0", flush=True)
    time.sleep(1.0)
    if behaviour == "crash":
        print("coordinator: something broke", flush=True)
        sys.exit(5)
    print("[INFO] [world]: finished", flush=True)
    sys.exit(0)
    """
)


def _shared_mission(tmp_path: Path, behaviour: str) -> MissionConfig:
    script = tmp_path / "shared_standin.py"
    script.write_text(SHARED_STANDIN)

    def specs(cfg: MissionConfig, params_path: Path, bag_dir: Path, status_path: Path) -> list[ChildSpec]:
        real = node_specs(cfg, params_path, bag_dir, status_path)
        out = [real[0]]  # the real recorder
        for spec in real[1:]:
            if spec.later:
                out.append(ChildSpec(spec.name, [sys.executable, str(script), behaviour], spec.essential,
                                     members=spec.members, later=spec.later))
            else:
                out.append(_standin(tmp_path, spec.name, "wait", spec.essential))
        return out

    return MissionConfig(settings=settings(), out_dir=tmp_path / "run", score=False,
                         stop_timeouts=StopTimeouts(sigint_s=3.0, sigterm_s=2.0), spec_factory=specs)


@pytest.mark.ros
def test_the_shared_process_starts_its_world_when_the_others_are_ready(ros_env: dict[str, str],
                                                                       tmp_path: Path) -> None:
    import io

    stream = io.StringIO()
    result = run_mission(_shared_mission(tmp_path, "finish"), stream)
    log = stream.getvalue()
    assert result.completed and result.exit_code == 0 and result.crashed == [], log
    assert "waiting for map_coordinator_world, tracker_0, tracker_1 to be ready" in log
    assert "[run] ready 5/5" in log  # map_node, coordinator, the held world, tracker_0, tracker_1
    assert "all nodes ready; world started in map_coordinator_world" in log and "world finished" in log, log
    assert "2 trackers, 3 targets" in log  # no "processes of up to": the shared process is no tracker host
    shared_log = (tmp_path / "run" / "logs" / "map_coordinator_world.log").read_text()
    assert "world ready" in shared_log and "tick 0" in shared_log  # tick 0 only after the start signal
    assert sorted(p.name for p in (tmp_path / "run" / "logs").iterdir()) == [
        "map_coordinator_world.log", "recorder.log", "tracker_0.log", "tracker_1.log"]
    assert _stray(tmp_path) == []


@pytest.mark.ros
def test_a_crash_of_the_shared_process_names_its_three_nodes(ros_env: dict[str, str], tmp_path: Path) -> None:
    import io

    stream = io.StringIO()
    result = run_mission(_shared_mission(tmp_path, "crash"), stream)
    log = stream.getvalue()
    assert not result.completed and result.exit_code == 1, log
    assert result.crashed == ["map_node", "coordinator", "world"], log
    assert ("map_coordinator_world (hosting map_node, coordinator, world) crashed (exit code 5)" in log
            and "coordinator: something broke" in log and "stopping (map_coordinator_world crashed)" in log), log
    assert _stray(tmp_path) == []


def _stray(marker: Path) -> list[str]:
    return [args for _, args in processes_of(marker)]


@pytest.mark.ros
def test_tracker_crash_is_reported_and_the_run_goes_on(ros_env: dict[str, str], tmp_path: Path) -> None:
    import io

    stream = io.StringIO()
    cfg = _mission(tmp_path, {"tracker_1": "crash", "coordinator": "ignore-int", "world": "finish"})
    result = run_mission(cfg, stream)
    log = stream.getvalue()
    assert result.completed and not result.interrupted and result.crashed == ["tracker_1"], log
    assert result.exit_code == 1
    assert "tracker_1 crashed (exit code 3)" in log and "tracker_1: something broke" in log
    assert "world finished" in log and "world started" in log
    assert "[run] ready 4/4" in log  # start-up progress: map, coordinator, tracker_0, tracker_1
    params = yaml.safe_load((tmp_path / "run" / "params.yaml").read_text())
    assert params["/**"]["ros__parameters"]["num_trackers"] == 2
    assert sorted(p.name for p in (tmp_path / "run" / "logs").iterdir()) == [
        "coordinator.log", "map.log", "recorder.log", "tracker_0.log", "tracker_1.log", "world.log"]
    bag = open_bag(result.bag_dir)  # closed and valid (no messages: stand-ins publish nothing)
    assert "/clock" in bag.topics and bag.message_count == 0
    assert _stray(tmp_path) == []


@pytest.mark.ros
def test_map_crash_stops_the_run_before_the_world(ros_env: dict[str, str], tmp_path: Path) -> None:
    import io

    stream = io.StringIO()
    result = run_mission(_mission(tmp_path, {"map": "crash-early"}), stream)
    log = stream.getvalue()
    assert not result.completed and result.crashed == ["map"] and result.exit_code == 1
    assert "map crashed (exit code 4)" in log and "map: cannot start" in log
    assert "world started" not in log and not (tmp_path / "run" / "logs" / "world.log").exists()
    open_bag(result.bag_dir)
    assert _stray(tmp_path) == []


@pytest.mark.ros
def test_recorder_crash_stops_the_run_and_the_bag_is_recovered(ros_env: dict[str, str], tmp_path: Path) -> None:
    import io
    import threading

    from monitoring_bringup.launch.launcher import Mission

    stream = io.StringIO()
    mission = Mission(_mission(tmp_path, {"world": "wait"}), stream)

    def kill_recorder_mid_run() -> None:
        deadline = time.monotonic() + 60
        while "world" not in mission.children and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        os.kill(mission.children["recorder"].pid, signal.SIGKILL)

    killer = threading.Thread(target=kill_recorder_mid_run, daemon=True)
    killer.start()
    before = participant_segments()
    result = mission.run()
    killer.join()
    remove_stale(before)  # the killed recorder's shared-memory segment
    log = stream.getvalue()
    assert result.crashed == ["recorder"] and result.stop_reason == "recorder crashed" and result.recovered, log
    assert "recorder crashed (exit code -9)" in log and "recovered" in log
    open_bag(result.bag_dir)  # valid again
    assert _stray(tmp_path) == []


DRIVER = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    sys.path.insert(0, {tests!r})
    import test_launcher as t
    from monitoring_bringup.launch.launcher import run_mission
    cfg = t._mission(Path({tmp!r}), {{"world": "wait", "tracker_0": "ignore-int"}})
    sys.exit(run_mission(cfg).exit_code)
    """
)


@pytest.mark.ros
def test_sigint_to_the_launcher_leaves_a_closed_bag_and_no_process(ros_env: dict[str, str], tmp_path: Path) -> None:
    driver = DRIVER.format(tests=str(Path(__file__).parent), tmp=str(tmp_path))
    proc = subprocess.Popen([sys.executable, "-c", driver, str(tmp_path)], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 60
    while not (tmp_path / "run" / "logs" / "world.log").exists():
        assert time.monotonic() < deadline and proc.poll() is None, proc.communicate()[0]
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, out
    assert "stopping (interrupted by SIGINT)" in out
    open_bag(tmp_path / "run" / "bag")
    assert _stray(tmp_path) == []
