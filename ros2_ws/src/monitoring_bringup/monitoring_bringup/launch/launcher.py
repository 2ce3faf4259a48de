"""Run a whole mission: the map node, the coordinator and the world share one process
(`monitoring_bringup.node_host`; each its own process with `separate_world_coordinator`), trackers K to
a process (`trackers_per_process`: a `tracker_mpc.host` each), the recorder alone; recorded, stopped
cleanly, scored.

Order: recorder (ready = subscribed to every contract topic), then map, coordinator
and trackers together (ready = map received and solver built), then the world (its own
process, or made in the shared one on START_LATER_SIGNAL), which starts the lockstep.  One ROS domain per run (claimed machine-wide with a lock file),
LOCALHOST discovery, one log file per node in OUT/logs.  A tracker that crashes is
reported and the run goes on; if the map, coordinator, world or recorder dies the run
stops (a crash of the shared process is all three, reported as such).  At the end (world finished), on Ctrl-C/SIGTERM/SIGHUP, or after a crash every child
gets SIGINT, then SIGTERM, then SIGKILL (whole process groups), the recorder last, so
the bag is closed; a recorder that died is recovered from its flushed chunks.  Should the
launcher itself be killed, its children get SIGTERM from the kernel (processes.py) and the
domain lock, which they inherit, is free once the last of them is gone.  The summary names
every tracker the world lost (from the bag) and whether its process crashed or hung; a lost
tracker makes the exit code 1 unless `tolerate_lost`.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from ellipsoid_map.errors import BagError, ConfigError, EllipsoidGraphsError
from monitoring_common.codec.sim_time import DT_S
from tracker_mpc.host import tracker_args

from ..record.map_gate import MAP_TOPICS, gated_name
from ..record.recording import read_status
from .processes import Child, ChildSpec, StopTimeouts, start_child, start_later, stop_children
from .run_params import (
    RunSettings,
    base_params,
    merge_params,
    read_user_params,
    tracker_groups,
    trackers_per_process,
    write_params,
)

DOMAIN_LOCK_DIR = Path("/tmp/ellipsoid_graphs_domains")  # shared with tests/conftest.py
QUIET_S = 1.0  # after the world finished: the bag is complete once nothing new arrived for this long
QUIET_MAX_S = 15.0
READY_EVERY_S = 2.0  # start-up progress ("ready 37/100"): at most one line per this many seconds
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)  # handled like Ctrl-C (SIGINT)
MAP_GATE_PREFIX = "/recorder_gate"
RUN_DIRS = ("bag", "logs", "score")  # what a run writes into its directory (--overwrite removes these only)
RUN_FILES = ("params.yaml", "recorder_status.json", "recorder_status.json.tmp")
SHARED_PROCESS = "map_coordinator_world"  # the process (and log) of the map, coordinator and world nodes
NODE_LOG = re.compile(rf"(recorder|map|coordinator|world|{SHARED_PROCESS}|tracker_\d+|trackers_\d+-\d+)\.log")  # logs/ files a run writes
WORLD = "world"  # the world node's name (target_sim.node.NODE_NAME): the run is over when it finishes


@dataclass
class MissionConfig:
    settings: RunSettings
    out_dir: Path
    params_file: Path | None = None
    domain_id: int | None = None
    python: str = sys.executable
    ready_timeout_s: float = 600.0
    recorder_ready_timeout_s: float = 60.0
    score: bool = True
    animation: bool = True
    overwrite: bool = False  # replace a previous run in out_dir (only the files a run writes)
    allow_unknown_params: bool = False  # unknown --params keys are a warning instead of an error
    stop_timeouts: StopTimeouts = field(default_factory=StopTimeouts)
    tolerate_lost: bool = False  # a tracker lost (crashed or hung) does not make the exit code non-zero
    trackers_per_process: int | None = None  # K tracker nodes per process (None: run_params.trackers_per_process)
    separate_world_coordinator: bool = False  # map, coordinator and world each in its own process (not node_host)
    # (cfg, params_path, bag_dir, status_path) -> specs; tests swap in stand-in nodes
    spec_factory: Callable[..., list[ChildSpec]] | None = None


@dataclass
class MissionResult:
    out_dir: Path
    bag_dir: Path
    completed: bool
    interrupted: bool
    crashed: list[str]
    stop_reason: str
    score_outputs: Any = None
    score_error: str = ""
    recovered: bool = False
    lost: list[str] = field(default_factory=list)  # one line per tracker the world lost (see _report_lost)
    lost_trackers: list[str] = field(default_factory=list)  # their names, and those of crashed trackers
    tolerate_lost: bool = False

    @property
    def exit_code(self) -> int:
        if self.interrupted:
            return 130
        tolerated = set(self.lost_trackers) if self.tolerate_lost else set()
        if not self.completed or set(self.crashed) - tolerated:
            return 1
        return 0 if self.tolerate_lost or not self.lost_trackers else 1


class DomainLock:
    """A ROS_DOMAIN_ID (1..100) no other run or test on this machine uses while held."""

    def __init__(self, wanted: int | None = None) -> None:
        DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
        candidates = [wanted] if wanted is not None else [1 + (os.getpid() + k) % 100 for k in range(100)]
        for dom in candidates:
            fh = open(DOMAIN_LOCK_DIR / f"{dom}.lock", "w")  # noqa: SIM115 (held until release)
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                continue
            self.domain_id, self._fh = int(dom), fh
            return
        raise ConfigError(
            f"ROS domain {wanted} is in use by another run" if wanted is not None else "no free ROS_DOMAIN_ID in 1..100"
        )

    def fileno(self) -> int:
        """The locked file; children keep it open (pass_fds), so the lock outlives a killed launcher."""
        return self._fh.fileno()

    def release(self) -> None:
        # Close only: an explicit LOCK_UN would release the lock for every child still holding it.
        self._fh.close()


def node_specs(cfg: MissionConfig, params_path: Path, bag_dir: Path, status_path: Path) -> list[ChildSpec]:
    """Recorder, map, coordinator, trackers, world (start order; the world last, or made later in the
    shared process of map, coordinator and world, which comes first after the recorder)."""
    py, ros = cfg.python, ["--ros-args", "--params-file", str(params_path)]
    trackers = [f"/tracker_{i}/tracker_mpc" for i in range(cfg.settings.num_trackers)]
    expected = ["/recorder", "/map_node", "/coordinator", "/world", *trackers]
    specs = [
        ChildSpec("recorder", [py, "-m", "monitoring_bringup.record.recorder_node", *ros,
                               "-p", f"bag_path:={bag_dir}", "-p", f"status_file:={status_path}",
                               "-p", "use_sim_time:=false", "-p", f"map_gate_prefix:={MAP_GATE_PREFIX}",
                               "-p", "expected_nodes:=[" + ",".join(f"'{n}'" for n in expected) + "]"]),
    ]
    # The world reads the map from the recorder's gate: it starts ticking only once the recorder
    # has matched every publisher, so nothing of tick 0 is lost to discovery (see map_gate).  The
    # remaps name the world node (ROS's `node:from:=to`): in a shared process no other node takes them.
    remaps = [arg for t in MAP_TOPICS for arg in ("-r", f"{WORLD}:{t}:={gated_name(MAP_GATE_PREFIX, t)}")]
    if cfg.separate_world_coordinator:
        specs += [ChildSpec("map", [py, "-m", "map_publisher.node", *ros]),
                  ChildSpec("coordinator", [py, "-m", "coordinator.node", *ros])]
    else:
        specs.append(ChildSpec(SHARED_PROCESS, [py, "-m", "monitoring_bringup.node_host", "--nodes",
                                                f"map_node,coordinator,{WORLD}", "--held", WORLD, *ros, *remaps],
                               members=("map_node", "coordinator", WORLD), later=(WORLD,)))
    per_process = trackers_per_process(cfg.settings.num_trackers, cfg.trackers_per_process)
    for group in tracker_groups(cfg.settings.num_trackers, per_process):
        if per_process == 1:
            # Node `tracker_mpc` in namespace /tracker_<i>: its relative topics become /tracker_<i>/...
            i = group[0]
            specs.append(ChildSpec(f"tracker_{i}", [py, "-m", "tracker_mpc.node", *ros, *tracker_args(i)],
                                   essential=False))
        else:  # the same nodes, several in one process (tracker_mpc.host)
            specs.append(ChildSpec(host_name(group), [py, "-m", "tracker_mpc.host", "--trackers",
                                                      ",".join(map(str, group)), *ros],
                                   essential=False, members=tuple(f"tracker_{i}" for i in group)))
    if cfg.separate_world_coordinator:
        specs.append(ChildSpec(WORLD, [py, "-m", "target_sim.node", *ros, *remaps]))
    return specs


def host_name(group: list[int]) -> str:
    """The process (and log file) name of a tracker host: `trackers_<first>-<last>`."""
    return f"trackers_{group[0]}-{group[-1]}"


# BLAS/OpenMP threads per node process unless the caller sets them: a run is 8+ processes on a few cores,
# where extra BLAS threads only compete for them (docs/benchmarks.md §3; same bags either way).
NODE_THREAD_LIMITS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


def child_env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    for name, value in NODE_THREAD_LIMITS.items():
        env.setdefault(name, value)
    env.update(
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        RMW_IMPLEMENTATION=env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"),
        PYTHONUNBUFFERED="1",
        MPLBACKEND="Agg",
    )
    return env


class Progress:
    """One updating line on a terminal; a line every 10 s otherwise (log files, CI)."""

    def __init__(self, stream: IO[str], total_s: float) -> None:
        self.stream, self.total_s = stream, total_s
        self.tty = stream.isatty()
        self._last_print = 0.0
        self._width = 0

    def show(self, sim_s: float, wall_s: float, visits: int) -> None:
        rtf = sim_s / wall_s if wall_s > 0 else 0.0
        text = (f"[run] sim {sim_s:7.2f}/{self.total_s:.0f} s  {rtf:5.2f}x real time  "
                f"visits {visits}  wall {wall_s:6.1f} s")
        now = time.monotonic()
        if self.tty:
            _write(self.stream, "\r" + text.ljust(self._width))
            self._width = len(text)
        elif now - self._last_print >= 10.0:
            _write(self.stream, text + "\n")
            self._last_print = now

    def end_line(self) -> None:
        if self.tty and self._width:
            _write(self.stream, "\n")
            self._width = 0


class Mission:
    def __init__(self, cfg: MissionConfig, stream: IO[str] = sys.stderr) -> None:
        self.cfg = cfg
        self.out = Path(cfg.out_dir)
        self.stream = stream
        self.bag_dir = self.out / "bag"
        self.log_dir = self.out / "logs"
        self.status_path = self.out / "recorder_status.json"
        self.children: dict[str, Child] = {}
        self.crashed: list[str] = []  # nodes whose process crashed (every tracker of a crashed host)
        self._reported: set[str] = set()
        self._process_of: dict[str, str] = {}  # node name -> the name of the child process running it
        self.world: Child | None = None  # the process running the world, once the world was started

    # -- reporting ---------------------------------------------------------------------------
    def say(self, text: str) -> None:
        _write(self.stream, f"[run] {text}\n")

    def _report_crash(self, child: Child) -> None:
        if child.name in self._reported:
            return
        self._reported.add(child.name)
        self.crashed.extend(child.spec.nodes)
        tail = "\n".join("    " + line for line in child.log_tail().splitlines())
        hosted = f" (hosting {', '.join(child.spec.nodes)})" if child.spec.members else ""
        self.say(f"{child.name}{hosted} crashed (exit code {child.poll()}); last lines of {child.log_path}:\n{tail}")

    # -- set-up ------------------------------------------------------------------------------
    def check(self) -> dict[str, Any]:
        """Every check of preflight (nothing written yet); returns the run's params YAML."""
        from .preflight import check_run

        params = base_params(self.cfg.settings)
        source = "--params"
        if self.cfg.params_file is not None:
            source = str(self.cfg.params_file)
            params = merge_params(params, read_user_params(self.cfg.params_file), source)
        for note in check_run(self.cfg.settings, params, source, out_dir=self.out, overwrite=self.cfg.overwrite,
                              run_entries=(*RUN_DIRS, *RUN_FILES), domain_id=self.cfg.domain_id,
                              allow_unknown=self.cfg.allow_unknown_params,
                              trackers_per_process=self.cfg.trackers_per_process,
                              separate_world_coordinator=self.cfg.separate_world_coordinator):
            self.say(note)
        return params

    def write_run_files(self, params: dict[str, Any]) -> Path:
        """Replace a previous run (--overwrite, checked) and write params.yaml."""
        try:
            if self.bag_dir.exists() and any(self.bag_dir.iterdir()):
                self._remove_previous_run()
            return write_params(self.out / "params.yaml", params)
        except OSError as exc:
            raise ConfigError(f"--out {self.out}: cannot write ({exc.strerror})") from None

    def prepare(self) -> Path:
        return self.write_run_files(self.check())

    def _remove_previous_run(self) -> None:
        """Only what a run writes: user files anywhere in --out (logs/ included) stay."""
        import shutil

        for name in RUN_DIRS:
            if name == "logs":
                for log in (self.out / name).glob("*.log"):
                    if NODE_LOG.fullmatch(log.name):
                        log.unlink()
                with contextlib.suppress(OSError):
                    (self.out / name).rmdir()  # only if empty
            else:
                shutil.rmtree(self.out / name, ignore_errors=True)
        for name in RUN_FILES:
            (self.out / name).unlink(missing_ok=True)

    # -- the run -----------------------------------------------------------------------------
    def _check(self, names: list[str]) -> str:
        """Report new crashes among `names`; return a stop reason if an essential one died
        or the recorder saw nodes of another run in our ROS domain."""
        status = read_status(self.status_path)
        if status is not None and status.write_error:
            return status.write_error
        if status is not None and status.foreign_nodes:
            return f"ROS domain shared with nodes of another run ({', '.join(status.foreign_nodes)})"
        for name in names:
            child = self.children[name]
            if child.poll() is not None and name not in self._reported:
                if child is self.world and child.poll() == 0:  # the world finished (not: exited before it started)
                    continue
                self._report_crash(child)
                if child.spec.essential:
                    return f"{name} crashed"
        return ""

    def _wait_ready(self, names: list[str], timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        pending = list(names)
        shown, shown_at = -1, 0.0
        while pending:
            reason = self._check(list(self.children))
            if reason:
                return reason
            pending = [n for n in pending if self.children[n].running and not self.children[n].is_ready()]
            done = sum(self.children[n].ready_count() for n in names)
            total = sum(len(self.children[n].spec.ready_nodes) for n in names)
            if total > 1 and done != shown and (not pending or time.monotonic() - shown_at >= READY_EVERY_S):
                self.say(f"ready {done}/{total}")
                shown, shown_at = done, time.monotonic()
            if not pending:
                return ""
            if time.monotonic() > deadline:
                return f"not ready after {timeout_s:.0f} s: {', '.join(pending)}"
            time.sleep(0.1)
        return ""

    def _wait_quiet(self) -> None:
        """After the world finished: wait until the recorder got nothing new for QUIET_S."""
        last, since = -1, time.monotonic()
        deadline = since + QUIET_MAX_S
        while time.monotonic() < deadline:
            status = read_status(self.status_path)
            count = status.messages if status else -1
            if count != last:
                last, since = count, time.monotonic()
            elif time.monotonic() - since >= QUIET_S:
                return
            if not self.children["recorder"].running:
                return
            time.sleep(0.1)

    def run(self) -> MissionResult:
        from .preflight import check_domain_id

        check_domain_id(self.cfg.domain_id)
        lock = DomainLock(self.cfg.domain_id)  # first: a domain in use is the one line, and nothing is written
        try:
            params_path = self.write_run_files(self.check())
        except BaseException:
            lock.release()
            raise
        env = child_env(lock.domain_id)
        factory = self.cfg.spec_factory or node_specs
        specs = {s.name: s for s in factory(self.cfg, params_path, self.bag_dir, self.status_path)}
        self._process_of = {node: spec.name for spec in specs.values() for node in spec.nodes}
        s = self.cfg.settings
        hosts = [spec for spec in specs.values() if spec.members and spec.name != SHARED_PROCESS]
        per = f" ({len(hosts)} processes of up to {max(len(h.members) for h in hosts)})" if hosts else ""
        self.say(f"{s.method} on {s.map_file}: {s.num_trackers} trackers{per}, {s.num_targets} targets, "
                 f"{s.duration_s:g} s, seed {s.seed}, ROS domain {lock.domain_id}; logs in {self.log_dir}")
        progress = Progress(self.stream, s.duration_s)
        completed = interrupted = False
        reason = ""
        self._interrupt_signal = "SIGINT"
        previous = {signum: signal.signal(signum, self._on_stop_signal) for signum in STOP_SIGNALS}
        running_at_stop: set[str] = set()
        try:
            try:
                self.children["recorder"] = start_child(specs["recorder"], self.log_dir, env, [lock.fileno()])
                reason = self._wait_ready(["recorder"], self.cfg.recorder_ready_timeout_s)
                world_process = self._process_of[WORLD]
                middle = [n for n in specs if n not in ("recorder", WORLD)]
                if not reason:
                    for name in middle:
                        self.children[name] = start_child(specs[name], self.log_dir, env, [lock.fileno()])
                    self.say(f"waiting for {', '.join(middle)} to be ready")
                    reason = self._wait_ready(middle, self.cfg.ready_timeout_s)
                if not reason:
                    if world_process == WORLD:
                        self.children[WORLD] = start_child(specs[WORLD], self.log_dir, env, [lock.fileno()])
                    else:
                        start_later(self.children[world_process])
                    self.world = self.children[world_process]
                    self.say("all nodes ready; world started" + ("" if world_process == WORLD else f" in {world_process}"))
                    reason, completed = self._supervise(progress)
            except KeyboardInterrupt:
                interrupted = True
                reason = f"interrupted by {self._interrupt_signal}"
            progress.end_line()
            # A second Ctrl-C (or a SIGTERM, SIGHUP) must not cut the shutdown short and leave the bag open.
            for signum in (signal.SIGINT, *STOP_SIGNALS):
                signal.signal(signum, signal.SIG_IGN)
            running_at_stop = {n for n, c in self.children.items() if c.running}
            self.say(f"stopping ({reason or 'run finished'})")
            self._stop_all(completed)
        finally:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            for signum, handler in previous.items():
                signal.signal(signum, handler)
            lock.release()
        result = MissionResult(self.out, self.bag_dir, completed, interrupted, list(self.crashed),
                               reason or "finished", tolerate_lost=self.cfg.tolerate_lost)
        self._finish_bag(result)
        self._report_lost(result, running_at_stop)
        if self.cfg.score and not interrupted:
            self._score(result)
        return result

    def _supervise(self, progress: Progress) -> tuple[str, bool]:
        world = self.world
        assert world is not None
        started = time.monotonic()
        while True:
            reason = self._check(list(self.children))
            if reason:
                return reason, False
            status = read_status(self.status_path)
            if status is not None:
                progress.show(status.sim_time_s, time.monotonic() - started, status.visits)
            if world.poll() == 0:
                progress.end_line()
                self.say(f"world finished after {time.monotonic() - started:.1f} s wall")
                self._wait_quiet()
                return "", True
            time.sleep(0.2)

    def _stop_all(self, completed: bool) -> None:
        t = self.cfg.stop_timeouts
        others = [c for n, c in self.children.items() if n != "recorder"]
        stop_children(others, t)
        if "recorder" in self.children:
            stop_children([self.children["recorder"]], t)
        for c in self.children.values():
            if (c.signals_sent and c.poll() not in (0, None) and c.name not in self._reported
                    and ("SIGKILL" in c.signals_sent or "SIGTERM" in c.signals_sent)):
                self.say(f"{c.name} did not stop on SIGINT ({', '.join(c.signals_sent)} sent)")

    def _finish_bag(self, result: MissionResult) -> None:
        from ..bag.reader import open_bag
        from ..bag.recovery import recover_bag

        if not any(self.bag_dir.glob("*.mcap")):
            self.say("no bag was written")
            return
        if not (self.bag_dir / "metadata.yaml").exists():
            try:
                report = recover_bag(self.bag_dir)
            except BagError as exc:  # e.g. no space for the recovered copy: the original is untouched
                self.say(f"recorder did not close the bag and recovery failed: {exc}")
                return
            result.recovered = True
            self.say(f"recorder did not close the bag: recovered {report.messages} messages")
        status = read_status(self.status_path)
        if status is not None and status.write_error and status.write_error != result.stop_reason:
            self.say(status.write_error)  # the disk filled up while the recorder closed the bag
        try:
            bag = open_bag(self.bag_dir)
            self.say(f"bag {self.bag_dir}: {bag.message_count} messages on {len(bag.topics)} topics")
        except BagError as exc:
            self.say(f"bag problem: {exc}")

    def _on_stop_signal(self, signum: int, frame: object) -> None:
        self._interrupt_signal = signal.Signals(signum).name
        raise KeyboardInterrupt

    def _report_lost(self, result: MissionResult, running_at_stop: set[str]) -> None:
        """Name every tracker the world lost (from the bag) and what its process did; crashed trackers too."""
        from ..analysis.run_data import cmd_ticks_of, live_trackers_of
        from ..analysis.scoring import tracker_outages
        from ..bag.reader import open_bag

        outages = []
        try:
            bag = open_bag(self.bag_dir)
            live = live_trackers_of(bag)
            if live is not None:
                n = self.cfg.settings.num_trackers
                outages = tracker_outages(live, n, cmd_ticks_of(bag, n), DT_S)
        except EllipsoidGraphsError as exc:
            self.say(f"lost trackers unknown: {exc}")
        for o in outages:
            name = f"tracker_{o.tracker}"
            process = self._process_of.get(name, name)
            child = self.children.get(process)
            its = "its process" if process == name else f"its process {process}"
            if child is None:
                state = "not started"
            elif name in self.crashed:
                state = f"{its} crashed (exit code {child.poll()})"
            elif process in running_at_stop and o.rejoined_tick is None:
                state = f"{its} was still running: hung"
            else:
                state = f"{its} was running"
            result.lost.append(f"{o.describe()}; {state}")
        result.lost_trackers = sorted({f"tracker_{o.tracker}" for o in outages}
                                      | {n for n in self.crashed if n.startswith("tracker_")})
        for line in result.lost:
            self.say(line)
        if result.lost_trackers and self.cfg.tolerate_lost:
            self.say(f"lost trackers tolerated (--tolerate-lost): {', '.join(result.lost_trackers)}")

    def _score(self, result: MissionResult) -> None:
        from ..analysis.score_outputs import score_paths

        try:
            result.score_outputs = score_paths([self.out], self.out / "score", animation=self.cfg.animation)
        except EllipsoidGraphsError as exc:
            result.score_error = str(exc)
            self.say(f"score skipped: {exc}")


def _write(stream: IO[str], text: str) -> None:
    """Write and flush; a closed terminal (SIGHUP: EIO) must not stop the shutdown."""
    try:
        stream.write(text)
        stream.flush()
    except (OSError, ValueError):
        pass


def run_mission(cfg: MissionConfig, stream: IO[str] = sys.stderr) -> MissionResult:
    return Mission(cfg, stream).run()
