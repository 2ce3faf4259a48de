"""Child processes of a run: start in their own process group with a log file, watch for
"ready", report crashes with the tail of the log, stop with SIGINT -> SIGTERM -> SIGKILL.

No child outlives its launcher: each is started with the Linux parent-death signal
(`prctl(PR_SET_PDEATHSIG, SIGTERM)`, set in the child before exec), so a launcher killed with
SIGKILL still stops its nodes the way SIGTERM does (the recorder closes its bag).  The signal is
tied to the *thread* that started the child: start children from the thread that supervises them.
`SUPERVISOR_PID_ENV` tells a node its launcher's pid, for its own watchdog (monitoring_common.supervision).

No ROS here: a child is any command line.
"""

from __future__ import annotations

import ctypes
import os
import re
import signal
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from monitoring_common.supervision import START_LATER_SIGNAL, SUPERVISOR_PID_ENV

READY = re.compile(r"\bready\b")
MEMBER_READY = re.compile(r"\b(\w+) ready\b")  # a hosted node's ready line names it (`tracker_3 ready: ...`)
PARENT_DEATH_SIGNAL = signal.SIGTERM  # what a child gets when its launcher dies (handled like SIGINT)
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
_LIBC = ctypes.CDLL(None, use_errno=True)  # loaded before any fork: the child only calls prctl


@dataclass(frozen=True)
class ChildSpec:
    """How to start one node. `essential`: the run cannot go on without it. `members`: the nodes
    a process hosting several holds (tracker names): it is ready once each logged `<member> ready`.
    `later`: nodes that start only once told to (`start_later`: the held world of monitoring_bringup.node_host;
    made, and ready, with the others)."""

    name: str
    argv: list[str]
    essential: bool = True
    env: Mapping[str, str] | None = None
    members: tuple[str, ...] = ()
    later: tuple[str, ...] = ()

    @property
    def nodes(self) -> tuple[str, ...]:
        """The names of the nodes this process runs (itself, or its members and later nodes)."""
        return tuple(dict.fromkeys((*self.members, *self.later))) or (self.name,)

    @property
    def ready_nodes(self) -> tuple[str, ...]:
        """The nodes whose ready lines make this process ready (its members)."""
        return self.members or (self.name,)


@dataclass(frozen=True)
class StopTimeouts:
    """Wall seconds to wait after SIGINT, then after SIGTERM, before SIGKILL."""

    sigint_s: float = 5.0
    sigterm_s: float = 5.0


@dataclass
class Child:
    spec: ChildSpec
    proc: subprocess.Popen
    log_path: Path
    started_at: float
    _scanned: int = 0
    _ready: bool = False
    _ready_members: set[str] = field(default_factory=set)
    signals_sent: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def pid(self) -> int:
        return self.proc.pid

    def poll(self) -> int | None:
        return self.proc.poll()

    @property
    def running(self) -> bool:
        return self.proc.poll() is None

    def is_ready(self) -> bool:
        """True once the log has a line with the word `ready`, or for a host a `<member> ready` line of
        every member (scans only what is new)."""
        return self.ready_count() == len(self.spec.ready_nodes)

    def ready_count(self) -> int:
        """How many of this process's nodes are ready."""
        if self._ready:
            return len(self.spec.ready_nodes)
        try:
            with open(self.log_path, "rb") as f:
                f.seek(self._scanned)
                chunk = f.read()
        except OSError:
            return len(self._ready_members)
        # Only complete lines: a line being written may not have its end yet.
        end = chunk.rfind(b"\n") + 1
        self._scanned += end
        lines = chunk[:end].decode(errors="replace").splitlines()
        if not self.spec.members:
            self._ready = any(READY.search(line) for line in lines)
            return int(self._ready)
        for line in lines:
            found = MEMBER_READY.search(line)
            if found and found.group(1) in self.spec.members:
                self._ready_members.add(found.group(1))
        self._ready = len(self._ready_members) == len(self.spec.members)
        return len(self._ready_members)

    def log_tail(self, lines: int = 15) -> str:
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return "(no log)"
        return "\n".join(text.rstrip("\n").splitlines()[-lines:])


def _die_with_parent(parent_pid: int) -> None:
    """In the child, between fork and exec: get PARENT_DEATH_SIGNAL when the parent dies."""
    _LIBC.prctl(_PR_SET_PDEATHSIG, int(PARENT_DEATH_SIGNAL), 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os.kill(os.getpid(), PARENT_DEATH_SIGNAL)


def start_child(
    spec: ChildSpec, log_dir: Path, base_env: Mapping[str, str], keep_fds: Sequence[int] = ()
) -> Child:
    """Start `spec` in a new session (own process group), stdout+stderr into log_dir/<name>.log.

    `keep_fds` stay open in the child (the launcher passes its domain lock, so the lock is held
    until the last child is gone)."""
    log_dir.mkdir(parents=True, exist_ok=True)
    log_path = log_dir / f"{spec.name}.log"
    parent = os.getpid()
    env = {**base_env, SUPERVISOR_PID_ENV: str(parent), **(spec.env or {})}
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            spec.argv, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, env=env,
            start_new_session=True,  # Ctrl-C in the terminal reaches only the launcher, which stops children in order
            pass_fds=tuple(keep_fds),
            preexec_fn=lambda: _die_with_parent(parent),  # noqa: PLW1509 (only prctl; libc loaded before the fork)
        )
    return Child(spec, proc, log_path, time.monotonic())


def start_later(child: Child) -> None:
    """Tell a process to make its `later` nodes (START_LATER_SIGNAL to the process alone; a process
    already gone is reported by its exit code, not here)."""
    try:
        os.kill(child.pid, START_LATER_SIGNAL)
    except ProcessLookupError:
        pass


def _signal_group(child: Child, signum: int) -> None:
    child.signals_sent.append(signal.Signals(signum).name)
    try:
        os.killpg(child.pid, signum)
    except ProcessLookupError:
        pass


def _wait(children: Sequence[Child], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(c.poll() is not None for c in children):
            return True
        time.sleep(0.05)
    return all(c.poll() is not None for c in children)


def stop_children(children: Sequence[Child], timeouts: StopTimeouts = StopTimeouts()) -> None:
    """Stop these children together: SIGINT, then SIGTERM, then SIGKILL, each to the whole group."""
    alive = [c for c in children if c.poll() is None]
    for signum, wait_s in ((signal.SIGINT, timeouts.sigint_s), (signal.SIGTERM, timeouts.sigterm_s)):
        if not alive:
            break
        for c in alive:
            _signal_group(c, signum)
        _wait(alive, wait_s)
        alive = [c for c in alive if c.poll() is None]
    for c in alive:
        _signal_group(c, signal.SIGKILL)
    for c in children:
        try:
            c.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass
        # Grandchildren left in the group (if any) go too; the group is ours alone.
        try:
            os.killpg(c.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def group_alive(pgid: int) -> bool:
    """True if any process of process group `pgid` still exists."""
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
