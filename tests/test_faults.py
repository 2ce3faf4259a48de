"""The standing fault suite (docs/reliability.md): each fault with real processes and a bounded time.

Fast ones (default suite) use stand-in children or one node; the whole-system ones are `slow`
(`bash scripts/test.sh -m slow tests/test_faults.py`, under `flock /tmp/heavy.lock`).
Every test checks that no process of its run is left.
"""

from __future__ import annotations

import errno
import io
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from ellipsoid_map.errors import BagError, ConfigError
from helpers.processes import processes_of
from helpers.shm import participant_segments, remove_stale
from monitoring_bringup.bag import writer as bag_writer
from monitoring_bringup.bag.qos_yaml import profile_to_dict
from monitoring_bringup.bag.reader import open_bag
from monitoring_bringup.bag.recovery import recover_bag
from monitoring_bringup.launch.launcher import DomainLock
from monitoring_common.codec import qos, world_msgs
from monitoring_common.codec.sim_time import DT_NS
from monitoring_common.contract import LIVE_TRACKERS

REPO = Path(__file__).resolve().parents[1]
RUN = REPO / "scripts" / "run_mission.py"
START_S = 300.0  # wall bound for a whole-system start-up (solver builds, discovery) on the shared 2-core box
GONE_S = 30.0  # every process of a run is gone this long after its launcher died (ORPHAN_STOP_S + margin)


# ------------------------------------------------------------------ helpers


def wait_for(cond: Callable[[], object], timeout_s: float, what: str, detail: Callable[[], str] = lambda: "") -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}\n{detail()}")
        time.sleep(0.1)


def pid_of(marker: Path, needle: str) -> int:
    found = [pid for pid, args in processes_of(marker) if needle in args]
    assert len(found) == 1, (needle, processes_of(marker))
    return found[0]


def kill_all(marker: Path) -> None:
    """Last resort so that a failing test never leaves processes behind."""
    for pid, _ in processes_of(marker):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def domain_is_free(domain: int) -> bool:
    try:
        DomainLock(domain).release()
        return True
    except ConfigError:
        return False


class Launcher:
    """scripts/run_mission.py in its own session, output to OUT.log."""

    def __init__(self, out: Path, env: dict[str, str], *args: str, trackers: int = 1, targets: int = 2,
                 duration: float = 30.0) -> None:
        self.out = out
        self.log = out.with_suffix(".log")
        cmd = [sys.executable, str(RUN), "--map", "jagged", "--trackers", str(trackers), "--targets", str(targets),
               "--duration", str(duration), "--seed", "2", "--out", str(out), "--no-animation", *args]
        with open(self.log, "w") as f:
            self.proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                                         start_new_session=True)

    def text(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def domain(self) -> int:
        wait_for(lambda: re.search(r"ROS domain (\d+)", self.text()), 60, "the launcher's first line", self.text)
        return int(re.search(r"ROS domain (\d+)", self.text()).group(1))  # type: ignore[union-attr]

    def sim_time(self) -> float:
        return _recorded_sim_time(self.out)

    def wait_sim(self, sim_s: float) -> None:
        wait_for(lambda: self.sim_time() >= sim_s or self.proc.poll() is not None, START_S,
                 f"sim time {sim_s} s", self.text)
        assert self.proc.poll() is None, self.text()

    def finish(self, timeout_s: float = START_S) -> int:
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise AssertionError(f"launcher still running after {timeout_s:g} s\n{self.text()}") from None


@pytest.fixture
def cleanup(tmp_path: Path):  # noqa: ANN201
    """tmp_path; afterwards no process of the test and no shared-memory segment of a node it killed is left."""
    before = participant_segments()
    yield tmp_path
    kill_all(tmp_path)
    time.sleep(0.5)
    remove_stale(before)


def _recorded_sim_time(out: Path) -> float:
    """Sim time the recorder reports having recorded (-1 before its status file is readable)."""
    try:
        return float(json.loads((out / "recorder_status.json").read_text())["sim_time_s"])
    except (OSError, ValueError, KeyError):
        return -1.0


def world_log(out: Path) -> str:
    """The world node's log lines: its own log, or its lines in the shared process's (the default layout)."""
    own = out / "logs" / "world.log"
    if own.exists():
        return own.read_text()
    shared = (out / "logs" / "map_coordinator_world.log").read_text()
    return "".join(line for line in shared.splitlines(keepends=True) if "[world]: " in line)


def assert_no_process_left(marker: Path) -> None:
    wait_for(lambda: not processes_of(marker), GONE_S, "every process of the run to end",
             lambda: "\n".join(a for _, a in processes_of(marker)))


def assert_closed_bag(out: Path) -> int:
    """The recorder closed the bag itself (metadata.yaml, no recovery needed); returns its message count."""
    assert (out / "bag" / "metadata.yaml").exists(), sorted(p.name for p in (out / "bag").iterdir())
    assert not list((out / "bag").glob("*.damaged"))
    bag = open_bag(out / "bag")
    assert bag.message_count > 0
    return bag.message_count


# ------------------------------------------------------------------ kill the launcher: stand-in children (fast)

STANDIN = textwrap.dedent(
    """
    import signal, sys, time
    behaviour = sys.argv[1]
    if "ignore-term" in behaviour:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if "watchdog" in behaviour:
        from monitoring_common.supervision import watch_supervisor
        assert watch_supervisor(stop_s=1.0, poll_s=0.1) is not None
    print("ready", flush=True)
    time.sleep(120)
    """
)

DRIVER = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from monitoring_bringup.launch.launcher import DomainLock
    from monitoring_bringup.launch.processes import ChildSpec, start_child
    tmp, behaviours = Path(sys.argv[1]), sys.argv[2:]
    lock = DomainLock()
    children = [start_child(ChildSpec(f"c{k}", [sys.executable, str(tmp / "standin.py"), b, str(tmp)]),
                            tmp / "logs", dict(__import__("os").environ), [lock.fileno()])
                for k, b in enumerate(behaviours)]
    while not all(c.is_ready() for c in children):
        time.sleep(0.05)
    print(lock.domain_id, flush=True)
    time.sleep(120)
    """
)


def _driver(tmp_path: Path, *behaviours: str) -> tuple[subprocess.Popen, int]:
    (tmp_path / "standin.py").write_text(STANDIN)
    proc = subprocess.Popen([sys.executable, "-c", DRIVER, str(tmp_path), *behaviours], stdout=subprocess.PIPE,
                            text=True, start_new_session=True)
    line = proc.stdout.readline()  # type: ignore[union-attr]
    assert line.strip().isdigit(), line
    return proc, int(line)


def test_children_die_with_a_killed_launcher_and_then_free_the_domain(cleanup: Path) -> None:
    driver, domain = _driver(cleanup, "plain", "plain")
    assert len(processes_of(cleanup)) == 3 and not domain_is_free(domain)
    os.kill(driver.pid, signal.SIGKILL)
    driver.wait(timeout=10)
    assert_no_process_left(cleanup)  # parent-death signal (SIGTERM)
    wait_for(lambda: domain_is_free(domain), 5, "the domain lock")


def test_the_domain_stays_locked_until_the_last_child_is_gone(cleanup: Path) -> None:
    driver, domain = _driver(cleanup, "plain", "ignore-term")
    os.kill(driver.pid, signal.SIGKILL)
    driver.wait(timeout=10)
    wait_for(lambda: len(processes_of(cleanup)) == 1, 10, "the obedient child to end")
    assert not domain_is_free(domain)  # the child that ignores SIGTERM still holds it
    kill_all(cleanup)
    wait_for(lambda: domain_is_free(domain), 10, "the domain lock after the last child")


def test_the_watchdog_kills_a_node_that_ignores_the_stop_signal(cleanup: Path) -> None:
    driver, _ = _driver(cleanup, "ignore-term watchdog")
    os.kill(driver.pid, signal.SIGKILL)
    driver.wait(timeout=10)
    assert_no_process_left(cleanup)  # SIGTERM ignored; the watchdog's SIGKILL 1 s later
    assert "still running 1 s after the launcher died: killed" in (cleanup / "logs" / "c0.log").read_text()


def _default_hangup() -> None:
    """In the child before exec: SIGHUP at its default, as from a terminal (a suite run under nohup ignores
    it, and an ignored signal stays ignored across exec, as nohup intends)."""
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def _hang_up(argv: list[str], env: dict[str, str], started: str) -> str:
    """Start a node, SIGHUP it once its output has `started`; assert it exits 0; returns its output."""
    proc = subprocess.Popen([sys.executable, "-m", *argv], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, preexec_fn=_default_hangup)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)  # type: ignore[arg-type]
    reader.start()
    try:
        wait_for(lambda: any(started in ln for ln in lines), 60, started, lambda: "".join(lines))
        proc.send_signal(signal.SIGHUP)
        assert proc.wait(timeout=20) == 0, "".join(lines)
    finally:
        proc.kill()
    reader.join(timeout=5)
    return "".join(lines)


@pytest.mark.ros
def test_sighup_closes_the_recorders_bag(ros_env: dict[str, str], tmp_path: Path) -> None:
    """A node's terminal hangs up: it stops like Ctrl-C (the recorder closes its bag)."""
    bag = tmp_path / "bag"
    out = _hang_up(["monitoring_bringup.record.recorder_node", "--ros-args", "-p", "num_trackers:=1", "-p",
                    f"bag_path:={bag}"], ros_env, "recorder ready")
    assert "closed bag" in out, out
    assert (bag / "metadata.yaml").exists() and LIVE_TRACKERS in open_bag(bag).topics


@pytest.mark.ros
def test_sighup_stops_a_node_like_ctrl_c(ros_env: dict[str, str]) -> None:
    """Every node (run_node) treats SIGHUP as SIGINT: a clean stop, exit 0, not death by the signal."""
    from coordinator import DEFAULT_PARAMS_FILE

    _hang_up(["coordinator.node", "--ros-args", "--params-file", str(DEFAULT_PARAMS_FILE)], ros_env,
             "waiting for the map")


@pytest.mark.ros
def test_sighup_stops_a_tracker_host_like_ctrl_c(ros_env: dict[str, str]) -> None:
    """A tracker host (run_nodes, two tracker nodes) stops cleanly on SIGHUP too, both nodes destroyed."""
    from tracker_mpc import DEFAULT_PARAMS_FILE

    out = _hang_up(["tracker_mpc.host", "--trackers", "0,1", "--ros-args", "--params-file", str(DEFAULT_PARAMS_FILE)],
                   ros_env, "tracker_1 waiting for the map")
    assert "tracker_0 waiting for the map" in out and "Traceback" not in out, out


# ------------------------------------------------------------------ kill the launcher: the whole system (slow)


@pytest.mark.slow
@pytest.mark.ros
def test_sigkill_to_the_launcher(ros_env: dict[str, str], cleanup: Path) -> None:
    """No node outlives the launcher, the recorder closes the bag, and the domain is free for the next run."""
    run = Launcher(cleanup / "run", ros_env)
    domain = run.domain()
    run.wait_sim(2.0)
    os.kill(run.proc.pid, signal.SIGKILL)
    run.finish(10)
    assert_no_process_left(cleanup / "run")
    assert_closed_bag(cleanup / "run")
    again = Launcher(cleanup / "again", ros_env, "--domain-id", str(domain), "--no-score", duration=2.0)
    assert again.finish() == 0, again.text()
    assert f"ROS domain {domain}" in again.text()
    assert_no_process_left(cleanup / "again")


@pytest.mark.slow
@pytest.mark.ros
def test_sighup_to_the_launcher_with_its_terminal_gone(ros_env: dict[str, str], cleanup: Path) -> None:
    """The terminal closes (writes fail with EIO, then SIGHUP): a clean stop like Ctrl-C."""
    master, slave = os.openpty()
    out = cleanup / "run"
    cmd = [sys.executable, str(RUN), "--map", "jagged", "--trackers", "1", "--targets", "2", "--duration", "30",
           "--seed", "2", "--out", str(out), "--no-animation"]
    proc = subprocess.Popen(cmd, env=ros_env, stdin=slave, stdout=slave, stderr=slave, start_new_session=True,
                            preexec_fn=_default_hangup)
    os.close(slave)
    seen: list[bytes] = []

    def read() -> None:
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:
                return
            if not chunk:
                return
            seen.append(chunk)

    threading.Thread(target=read, daemon=True).start()
    text = lambda: b"".join(seen).decode(errors="replace")  # noqa: E731
    try:
        wait_for(lambda: (out / "recorder_status.json").exists() and "world started" in text(), START_S,
                 "the world to start", text)
        domain = int(re.search(r"ROS domain (\d+)", text()).group(1))  # type: ignore[union-attr]
        # mid-run: the bag already holds ticks (a fixed sleep after "world started" was too short under load)
        wait_for(lambda: _recorded_sim_time(out) > 1.0, START_S, "the recorder to hold 1 s of the run", text)
        os.close(master)  # the terminal is gone: the launcher's next write fails
        proc.send_signal(signal.SIGHUP)
        assert proc.wait(timeout=120) == 130
    finally:
        proc.kill()
    assert_no_process_left(out)
    assert_closed_bag(out)
    assert "closed bag" in (out / "logs" / "recorder.log").read_text()
    assert domain_is_free(domain)


# ------------------------------------------------------------------ one tracker fails (slow)


def _live_sets(out: Path) -> dict[int, list[int]]:
    bag = open_bag(out / "bag")
    return {tick: ids for _, (tick, ids) in ((t, world_msgs.decode_live_trackers(m))
                                             for t, m in bag.decoded(LIVE_TRACKERS))}


def _cmd_ticks(out: Path, tracker: int) -> list[int]:
    bag = open_bag(out / "bag")
    return sorted(m.log_time_ns // DT_NS for m in bag.messages(f"/tracker_{tracker}/cmd_accel"))


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.parametrize("how", ["SIGKILL", "SIGSTOP"])
def test_one_failed_tracker_never_disturbs_the_others(ros_env: dict[str, str], cleanup: Path, how: str) -> None:
    """Tracker 1 of 3 is killed or hung: it alone is lost (within lost_after = 3 ticks of its last answer),
    trackers 0 and 2 answer every tick and are never missed; summary and score name tracker 1; the exit
    code is 1, or 0 with --tolerate-lost (used for the hung case)."""
    out = cleanup / "run"
    extra = ["--tolerate-lost"] if how == "SIGSTOP" else []
    # One process per tracker (the default shares a process per core): isolation is what is tested.
    run = Launcher(out, ros_env, *extra, "--trackers-per-process", "1", trackers=3, targets=4, duration=16.0)
    run.wait_sim(3.0)
    victim = pid_of(out, "tracker_index:=1")
    os.kill(victim, getattr(signal, how))
    code = run.finish()
    text = run.text()
    assert code == (0 if extra else 1), text
    state = "crashed (exit code -9)" if how == "SIGKILL" else "still running: hung"
    line = next(ln for ln in text.splitlines() if ln.startswith("lost:"))
    assert "tracker_1 lost at tick" in line and state in line and "did not rejoin" in line, text
    world = world_log(out)
    assert "tracker_1 lost after 3 missed ticks" in world
    assert not re.search(r"tracker_[02] (missed|lost)", world), world

    live = _live_sets(out)
    ticks = sorted(live)
    assert ticks == list(range(ticks[0], ticks[-1] + 1))  # contiguous
    assert all(0 in live[k] and 2 in live[k] for k in ticks)  # the others never lost
    lost_at = min(k for k in ticks if 1 not in live[k])
    assert all(1 not in live[k] for k in ticks if k >= lost_at)
    last_answer = max(t for t in _cmd_ticks(out, 1) if t < lost_at)
    assert lost_at - last_answer <= 4  # missed last_answer+1 .. +3, out from the next tick
    for i in (0, 2):
        assert set(range(ticks[0], ticks[-1])) <= set(_cmd_ticks(out, i)), i  # answered every tick

    score = json.loads((out / "score" / "score.json").read_text())
    assert [(o["tracker"], o["lost_tick"], o["rejoined_tick"]) for o in score["trackers_lost"]] == [(1, lost_at, None)]
    assert f"tracker_1 lost at tick {lost_at}" in (out / "score" / "score.txt").read_text()
    assert_no_process_left(out)


@pytest.mark.slow
@pytest.mark.ros
def test_a_killed_tracker_host_loses_each_of_its_trackers(ros_env: dict[str, str], cleanup: Path) -> None:
    """4 trackers, 2 per process: the process of trackers 2 and 3 SIGKILLed; the world loses both (and
    only them), the launcher names each with its process, tracker 0 and 1 answer every tick, exit 1."""
    out = cleanup / "run"
    run = Launcher(out, ros_env, "--trackers-per-process", "2", trackers=4, targets=4, duration=16.0)
    run.wait_sim(3.0)
    os.kill(pid_of(out, "--trackers 2,3"), signal.SIGKILL)
    code = run.finish()
    text = run.text()
    assert code == 1, text
    assert "trackers_2-3 (hosting tracker_2, tracker_3) crashed (exit code -9)" in text, text
    lost = [ln for ln in text.splitlines() if ln.startswith("lost:")]
    assert len(lost) == 2, text
    for i in (2, 3):  # in the order they were lost: one line each, naming the process
        (line,) = [ln for ln in lost if f"tracker_{i} lost at tick" in ln]
        assert "its process trackers_2-3 crashed (exit code -9)" in line, line
    assert "crashed:  tracker_2, tracker_3" in text, text
    live = _live_sets(out)
    ticks = sorted(live)
    assert all(0 in live[k] and 1 in live[k] for k in ticks)
    lost_at = min(k for k in ticks if 2 not in live[k] or 3 not in live[k])
    assert all(2 not in live[k] and 3 not in live[k] for k in ticks if k > lost_at)
    for i in (0, 1):
        assert set(range(ticks[0], ticks[-1])) <= set(_cmd_ticks(out, i)), i
    assert not re.search(r"tracker_[01] (missed|lost)", world_log(out))
    assert_no_process_left(out)


# ------------------------------------------------------------------ an essential node dies (slow)


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.parametrize("node", ["coordinator", "world", "map_coordinator_world", "recorder"])
def test_an_essential_node_killed_stops_the_run(ros_env: dict[str, str], cleanup: Path, node: str) -> None:
    """Coordinator or world (each its own process: --separate-world-coordinator), the shared process of
    map, coordinator and world (the default), or the recorder SIGKILLed: the run stops with exit 1 naming
    it (the shared one with its three nodes), what was recorded is kept (the recorder's bag recovered from
    its flushed chunks), no process is left, the domain is free."""
    out = cleanup / "run"
    separate = node in ("coordinator", "world")
    run = Launcher(out, ros_env, *(["--separate-world-coordinator"] if separate else []))
    domain = run.domain()
    run.wait_sim(2.0)
    needle = {"coordinator": "coordinator.node", "world": "target_sim.node",
              "map_coordinator_world": "monitoring_bringup.node_host",
              "recorder": "monitoring_bringup.record.recorder_node"}[node]
    os.kill(pid_of(out, needle), signal.SIGKILL)
    code = run.finish()
    text = run.text()
    assert code == 1, text
    hosting = " (hosting map_node, coordinator, world)" if node == "map_coordinator_world" else ""
    assert f"{node}{hosting} crashed (exit code -9)" in text and f"stopping ({node} crashed)" in text, text
    if node == "recorder":
        assert "recorder did not close the bag: recovered" in text
        assert open_bag(out / "bag").message_count > 0
    else:
        assert "recovered" not in text
        assert_closed_bag(out)
    assert_no_process_left(out)
    assert domain_is_free(domain)


# ------------------------------------------------------------------ two concurrent runs (slow)


@pytest.mark.slow
@pytest.mark.ros
def test_a_second_run_on_the_same_domain_is_refused(ros_env: dict[str, str], cleanup: Path) -> None:
    first = Launcher(cleanup / "first", ros_env, "--no-score", duration=4.0)
    domain = first.domain()
    second = Launcher(cleanup / "second", ros_env, "--domain-id", str(domain), "--no-score", duration=4.0)
    assert second.finish(60) == 2, second.text()
    assert second.text().strip() == f"error: ROS domain {domain} is in use by another run"
    assert not (cleanup / "second" / "bag").exists()
    assert first.finish() == 0, first.text()
    assert_closed_bag(cleanup / "first")
    assert_no_process_left(cleanup)


@pytest.mark.slow
@pytest.mark.ros
def test_two_runs_on_different_domains_both_complete(ros_env: dict[str, str], cleanup: Path) -> None:
    runs = [Launcher(cleanup / name, ros_env, "--no-score", duration=4.0) for name in ("a", "b")]
    assert runs[0].domain() != runs[1].domain()
    for run in runs:
        assert run.finish() == 0, run.text()
        assert_closed_bag(run.out)
        assert "nodes of another run" not in run.text()
    assert_no_process_left(cleanup)


# ------------------------------------------------------------------ full disk
# A full disk while recording (docs/reliability.md#data-is-never-destroyed): the recorder stops the run with one line naming the file
# system, what was flushed stays a valid bag, recovery never destroys an original or leaves 0 bytes.
# Real 2 MB tmpfs mounts where permitted (root), else skipped; plus a fake ENOSPC in the writer.


@pytest.fixture
def small_disk(tmpfs):  # noqa: ANN001, ANN201
    """A 2 MB disk (tests/conftest.py tmpfs)."""
    return tmpfs("2m")


def _noise(n: int, k: int) -> bytes:
    """An incompressible String message (zstd cannot shrink random text much)."""
    import base64

    return serialize_message(String(data=base64.b64encode(os.urandom(n)).decode() + str(k)))


def _disk_full(fd: int, data: bytes) -> int:
    """os.write on a full disk."""
    raise OSError(errno.ENOSPC, "No space left on device")


def _writer(bag_dir: Path) -> bag_writer.BagWriter:
    w = bag_writer.BagWriter(bag_dir, chunk_bytes=64 * 1024)
    w.add_topic("/noise", "std_msgs/msg/String", [profile_to_dict(qos.RELIABLE)])
    return w


def _flushed(bag_dir: Path, count: int, size: int) -> bag_writer.BagWriter:
    """A writer with `count` messages of /noise (log times 0, 1, ...) flushed to disk."""
    w = _writer(bag_dir)
    for k in range(count):
        w.write("/noise", k, _noise(size, k))
    w.flush()
    return w


def test_fake_enospc_keeps_every_flushed_message(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = tmp_path / "bag"
    w = _flushed(bag, 20, 3000)
    monkeypatch.setattr(bag_writer.os, "write", _disk_full)
    with pytest.raises(bag_writer.BagWriteError, match=r"cannot write .*bag_0.mcap \(No space left on device; "
                                                         r"file system at /.*, \d+ bytes free\).*keeps the 20"):
        for k in range(20, 200):
            w.write("/noise", k, _noise(3000, k))
        w.flush()
    monkeypatch.undo()
    with pytest.raises(bag_writer.BagWriteError):
        w.write("/noise", 500, _noise(10, 0))  # stays stopped
    w.close()  # what the recorder's shutdown does: harmless
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap", "metadata.yaml"]  # reserve freed
    opened = open_bag(bag)
    assert opened.message_count == 20 and [m.log_time_ns for m in opened.messages("/noise")] == list(range(20))
    assert recover_bag(bag).already_valid


def test_fake_enospc_while_closing_keeps_the_last_flush(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = tmp_path / "bag"
    w = _flushed(bag, 7, 100)
    w.write("/noise", 7, _noise(100, 7))  # in memory only: lost with the failed close
    monkeypatch.setattr(bag_writer.os, "write", _disk_full)
    with pytest.raises(bag_writer.BagWriteError, match="keeps the 7 messages"):
        w.close()
    monkeypatch.undo()
    assert open_bag(bag).message_count == 7


def test_a_real_full_disk_leaves_a_valid_bag(small_disk: Path) -> None:
    bag = small_disk / "bag"
    w = _writer(bag)
    k = 0
    with pytest.raises(bag_writer.BagWriteError, match="No space left on device"):
        while k < 10_000:
            w.write("/noise", k, _noise(20_000, k))
            k += 1
            if k % 5 == 0:
                w.flush()
    w.close()
    opened = open_bag(bag)
    assert 0 < opened.message_count <= k and (bag / "bag_0.mcap").stat().st_size > 1_000_000
    assert [m.log_time_ns for m in opened.messages("/noise")] == list(range(opened.message_count))
    assert recover_bag(bag).already_valid


def _unclosed_bag(bag: Path, messages: int, size: int) -> None:
    """What a recorder killed mid-run leaves: flushed chunks, no footer, no metadata.yaml."""
    w = _writer(bag)
    for k in range(messages):
        w.write("/noise", k, _noise(size, k))
        if k % 5 == 4:
            w.flush()
    w.flush()
    os.close(w._stream.fd)  # noqa: SLF001 (a kill: nothing more reaches the file)


def test_recovery_twice_keeps_both_originals(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _unclosed_bag(bag, 12, 500)
    first = recover_bag(bag)
    assert first.messages == 12 and first.damaged_copy.name == "bag_0.mcap.damaged"
    original = first.damaged_copy.read_bytes()
    assert recover_bag(bag).already_valid  # a second recovery of a valid bag does nothing
    assert first.damaged_copy.read_bytes() == original
    # The recovered bag damaged again (truncated, metadata lost): the first original stays.
    data = (bag / "bag_0.mcap").read_bytes()
    (bag / "bag_0.mcap").write_bytes(data[: len(data) - 40])
    (bag / "metadata.yaml").unlink()
    second = recover_bag(bag)
    assert second.damaged_copy.name == "bag_0.mcap.damaged.1"
    assert first.damaged_copy.read_bytes() == original
    assert open_bag(bag).message_count == 12


def test_an_empty_bag_file_is_not_sent_to_recovery(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes(b"")
    for action in (open_bag, recover_bag):
        with pytest.raises(BagError, match="bag_0.mcap: empty file .*nothing to read or recover"):
            action(bag)
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap"]


def test_recovery_without_space_changes_nothing(small_disk: Path) -> None:
    bag = small_disk / "bag"
    _unclosed_bag(bag, 70, 20_000)  # ~1.4 MB of the 2 MB: no room for a recovered copy
    before = (bag / "bag_0.mcap").read_bytes()
    with pytest.raises(BagError, match=r"cannot write the recovered bag \(No space left on device.*"
                                         r"bag_0.mcap is unchanged"):
        recover_bag(bag)
    assert (bag / "bag_0.mcap").read_bytes() == before
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap"]


_FILLER = textwrap.dedent(
    """
    import base64, os, sys, time
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    name = sys.argv[1]
    if name != "world":
        print(f"[INFO] {name} ready", flush=True)
        try:
            while True:
                time.sleep(0.05)
        except KeyboardInterrupt:
            sys.exit(0)
    rclpy.init()
    node = Node("world")
    pub = node.create_publisher(String, "/filler", 10)
    print("[INFO] world ready", flush=True)
    try:
        while True:
            pub.publish(String(data=base64.b64encode(os.urandom(60000)).decode()))
            time.sleep(0.05)
    except KeyboardInterrupt:
        pass
    """
)


@pytest.mark.ros
def test_disk_full_during_a_run_stops_it_cleanly(ros_env: dict, small_disk: Path, tmp_path: Path) -> None:
    """The real recorder records into a 2 MB tmpfs until it is full; stand-ins for the other nodes,
    the world floods /filler."""
    from monitoring_bringup.launch.launcher import Mission, MissionConfig, node_specs
    from monitoring_bringup.launch.processes import ChildSpec, StopTimeouts
    from monitoring_bringup.launch.run_params import RunSettings

    script = tmp_path / "filler.py"
    script.write_text(_FILLER)

    def specs(cfg, params_path, bag_dir, status_path):  # noqa: ANN001, ANN202
        real = node_specs(cfg, params_path, bag_dir, status_path)
        return [real[0]] + [ChildSpec(s.name, [sys.executable, str(script), s.name], s.essential) for s in real[1:]]

    settings = RunSettings(map_file="spiral", method="dynamic-ellipsoid", num_trackers=1, num_targets=2,
                           duration_s=600.0, seed=1)
    stream = io.StringIO()
    cfg = MissionConfig(settings=settings, out_dir=small_disk / "run", score=True, animation=False,
                        stop_timeouts=StopTimeouts(sigint_s=3.0, sigterm_s=2.0), spec_factory=specs,
                        ready_timeout_s=60.0, separate_world_coordinator=True)  # stand-ins by node process
    result = Mission(cfg, stream).run()
    log = stream.getvalue()
    stop = [line for line in log.splitlines() if line.startswith("[run] stopping")]
    assert len(stop) == 1 and "No space left on device" in stop[0] and "bag_0.mcap" in stop[0], log
    assert f"file system at {small_disk}, " in stop[0] and result.exit_code == 1 and not result.recovered, log
    assert "Traceback" not in log
    bag = open_bag(result.bag_dir)  # closed by the recorder itself, no recovery needed
    assert bag.message_count > 0 and "/filler" in bag.topics
    assert sorted(p.name for p in result.bag_dir.iterdir()) == ["bag_0.mcap", "metadata.yaml"]
    assert recover_bag(result.bag_dir).already_valid
    assert "score skipped" in log, log  # the stand-ins publish no targets: one line, no traceback


def test_the_recovery_advice_works(tmp_path: Path) -> None:
    """What score_run.py advises for an unclosed bag is a command that recovers it."""
    import shlex
    import subprocess

    bag = tmp_path / "run" / "bag"
    _unclosed_bag(bag, 10, 200)
    scripts = Path(__file__).resolve().parents[1] / "scripts"
    res = subprocess.run([sys.executable, str(scripts / "score_run.py"), str(bag.parent), "--no-figures"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "recover it with: python scripts/recover_bag.py" in res.stderr, res.stderr
    advice = shlex.split(res.stderr.split("recover it with: ", 1)[1].strip())
    assert advice[:2] == ["python", "scripts/recover_bag.py"]
    res = subprocess.run([sys.executable, str(scripts / "recover_bag.py"), *advice[2:]], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0 and "recovered 10 messages" in res.stdout, res.stderr
    assert open_bag(bag).message_count == 10
