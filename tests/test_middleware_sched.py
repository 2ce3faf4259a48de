"""Fast DDS's threads under SCHED_BATCH (monitoring_common.middleware_sched): the scan, the choice, a
refusal, and a real node process whose middleware threads end up batch and whose own thread does not."""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from ellipsoid_map.errors import ConfigError
from monitoring_common.middleware_sched import (
    MIDDLEWARE_SCHED_ENV,
    batch_new_threads,
    chosen_sched,
    set_batch,
    start_middleware_sched,
)

PR_SET_NAME = 15


def _fake_tasks(root: Path, names: dict[str, str]) -> Path:
    for tid, name in names.items():
        (root / tid).mkdir(parents=True)
        (root / tid / "comm").write_text(name + "\n")
    return root


class _Named:
    """A real thread of this process with the OS-level name ``name`` (as Fast DDS names its threads)."""

    def __init__(self, name: str) -> None:
        self._stop = threading.Event()
        self._ready = threading.Event()
        self.tid = 0
        self._name = name
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        assert self._ready.wait(5)

    def _run(self) -> None:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_NAME, self._name.encode(), 0, 0, 0)
        self.tid = threading.get_native_id()
        self._ready.set()
        self._stop.wait(30)

    def rename(self, name: str) -> None:
        Path(f"/proc/self/task/{self.tid}/comm").write_text(name)

    def policy(self) -> int:
        return os.sched_getscheduler(self.tid)

    def end(self) -> None:
        self._stop.set()
        self._thread.join(5)


def test_the_choice_defaults_to_batch_and_names_a_bad_value() -> None:
    assert chosen_sched({}) == "batch"
    assert chosen_sched({MIDDLEWARE_SCHED_ENV: "normal"}) == "normal"
    with pytest.raises(ConfigError, match=r"^MONITORING_MIDDLEWARE_SCHED='fifo': expected one of batch, normal$"):
        chosen_sched({MIDDLEWARE_SCHED_ENV: "fifo"})


def test_only_new_middleware_threads_are_changed(tmp_path: Path) -> None:
    tasks = _fake_tasks(tmp_path, {"10": "python", "11": "dds.ev.0", "12": "dds.shm.7001", "13": "worker"})
    (tasks / "not-a-tid").mkdir()
    seen: list[int] = []
    done: set[int] = set()
    assert sorted(batch_new_threads(done, tasks, setter=seen.append)) == [11, 12]
    assert done == {11, 12} and sorted(seen) == [11, 12]
    _fake_tasks(tmp_path, {"14": "dds.udp.7410"})
    assert batch_new_threads(done, tasks, setter=seen.append) == [14]  # a later thread, the others not again
    assert sorted(seen) == [11, 12, 14]


def test_a_thread_that_ends_during_the_scan_is_skipped(tmp_path: Path) -> None:
    tasks = _fake_tasks(tmp_path, {"21": "dds.ev.0", "22": "dds.ev.1"})

    def gone(tid: int) -> None:
        if tid == 21:
            raise ProcessLookupError(3, "No such process")

    done: set[int] = set()
    assert batch_new_threads(done, tasks, setter=gone) == [22]
    assert done == {22}


def test_a_real_thread_becomes_batch_and_others_stay() -> None:
    dds, other = _Named("dds.test.0"), _Named("solver")
    try:
        done: set[int] = set()
        changed = batch_new_threads(done, prefix="dds.test.")  # not the suite's own Fast DDS threads
        assert dds.tid in changed and other.tid not in changed
        assert dds.policy() == os.SCHED_BATCH
        assert other.policy() == os.SCHED_OTHER and os.sched_getscheduler(0) == os.SCHED_OTHER
    finally:
        dds.end()
        other.end()


def test_the_rescan_finds_threads_started_later_and_normal_starts_nothing() -> None:
    assert start_middleware_sched({MIDDLEWARE_SCHED_ENV: "normal"}) is None
    ours: list[int] = []

    def only_ours(tid: int) -> None:  # leave the suite's own Fast DDS threads alone
        if tid in ours:
            set_batch(tid)

    late = _Named("python")  # started before the scan, named like Fast DDS only afterwards: a thread it has not seen
    ours.append(late.tid)
    stop = start_middleware_sched({}, period_s=0.02, setter=only_ours)
    assert stop is not None
    time.sleep(0.1)
    assert late.policy() == os.SCHED_OTHER
    late.rename("dds.late.0")
    try:
        deadline = time.monotonic() + 5
        while late.policy() != os.SCHED_BATCH:
            assert time.monotonic() < deadline, "the rescan never changed a thread started after it"
            time.sleep(0.01)
    finally:
        stop.set()
        late.end()


def test_a_refused_change_is_one_warning_and_the_scan_stops(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    tasks = _fake_tasks(tmp_path, {"31": "dds.ev.0"})
    calls: list[int] = []

    def refuse(tid: int) -> None:
        calls.append(tid)
        raise PermissionError(1, "Operation not permitted")

    stop = start_middleware_sched({}, period_s=0.01, task_dir=tasks, setter=refuse)
    assert stop is not None
    time.sleep(0.2)
    stop.set()
    assert calls == [31]  # not retried
    err = capfd.readouterr().err
    assert err.count("warning: middleware threads stay at their scheduling policy") == 1


def test_a_node_process_runs_its_middleware_threads_batch(ros_env: dict[str, str], tmp_path: Path) -> None:
    log_path = tmp_path / "map_node.log"
    with open(log_path, "w") as log:
        proc = subprocess.Popen([sys.executable, "-m", "map_publisher.node", "--ros-args", "-p", "map_file:=jagged"],
                                env=ros_env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while "ready" not in log_path.read_text():
            assert proc.poll() is None, log_path.read_text()
            assert time.monotonic() < deadline
            time.sleep(0.2)
        time.sleep(1.5)  # one rescan after the node was made
        policies = {}
        for task in Path(f"/proc/{proc.pid}/task").iterdir():
            policies[(task / "comm").read_text().strip() + f"/{task.name}"] = os.sched_getscheduler(int(task.name))
        dds = {k: v for k, v in policies.items() if k.startswith("dds.")}
        assert dds and set(dds.values()) == {os.SCHED_BATCH}, policies
        assert policies[f"{Path(f'/proc/{proc.pid}/comm').read_text().strip()}/{proc.pid}"] == os.SCHED_OTHER
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    assert proc.returncode in (0, -15)

