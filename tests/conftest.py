"""Shared fixtures: an isolated ROS 2 environment per test (unique domain, localhost discovery)."""

from __future__ import annotations

import faulthandler
import fcntl
import os
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import settings

REPO = Path(__file__).resolve().parents[1]

# CI (CI=true) replays the same examples every run, so a red build is reproducible;
# locally hypothesis explores new examples each time.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
_LOCK_DIR = Path("/tmp/ellipsoid_graphs_domains")

# pytest-timeout bound for `slow` tests (the default one is `timeout` in pyproject.toml).
SLOW_TIMEOUT_S = 1800
# pytest-timeout's signal only interrupts Python code; a test still running this long after its
# timeout is blocked in C (e.g. rclpy's own executor waiting with no timeout): stop the run.
HARD_STOP_GRACE_S = 60


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Give `slow` tests the longer per-test timeout unless they set their own."""
    for item in items:
        if item.get_closest_marker("slow") is not None and item.get_closest_marker("timeout") is None:
            item.add_marker(pytest.mark.timeout(SLOW_TIMEOUT_S))


def _timeout_of(item: pytest.Item) -> float:
    marker = item.get_closest_marker("timeout")
    if marker is not None and (marker.args or "timeout" in marker.kwargs):
        return float(marker.args[0] if marker.args else marker.kwargs["timeout"])
    value = item.config.getoption("timeout", None)
    return float(value if value is not None else item.config.getini("timeout") or 0)


def _hard_stop(item: pytest.Item, after_s: float) -> None:
    """Print every thread's stack and end the whole run (exit 1)."""
    capman = item.config.pluginmanager.getplugin("capturemanager")
    if capman is not None:
        capman.suspend_global_capture(in_=True)
    sys.stderr.write(f"\n+++ {item.nodeid} still running {after_s:.0f} s after it started: "
                     "blocked outside Python, the timeout could not interrupt it; stopping the run +++\n")
    faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
    sys.stderr.flush()
    os._exit(1)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    """Backstop for pytest-timeout: a test that outlives its timeout by HARD_STOP_GRACE_S ends the run."""
    limit = _timeout_of(item)
    timer = None
    if limit > 0:
        timer = threading.Timer(limit + HARD_STOP_GRACE_S, _hard_stop, (item, limit + HARD_STOP_GRACE_S))
        timer.daemon = True
        timer.start()
    try:
        yield
    finally:
        if timer is not None:
            timer.cancel()


def _claim_domain_id() -> tuple[int, object]:
    """Lock a free ROS_DOMAIN_ID (1..100) machine-wide so parallel suites never share one."""
    _LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % 100
    for k in range(100):
        dom = 1 + (start + k) % 100
        fh = open(_LOCK_DIR / f"{dom}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return dom, fh
        except OSError:
            fh.close()
    raise RuntimeError("no free ROS_DOMAIN_ID in 1..100")


@pytest.fixture
def ros_env(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, str]]:
    """Environment for a test that starts ROS processes or an in-process rclpy Context.

    Sets a unique ROS_DOMAIN_ID and LOCALHOST discovery in os.environ (for
    in-process rclpy) and returns a copy to pass to subprocesses.  Afterwards it removes the Fast
    DDS shared-memory segments the test's killed participants left in /dev/shm (helpers.shm).
    """
    from helpers.shm import participant_segments, remove_stale

    segments_before = participant_segments()
    dom, fh = _claim_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(dom))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    monkeypatch.setenv("PYTHONUNBUFFERED", "1")
    try:
        yield dict(os.environ)
    finally:
        remove_stale(segments_before)
        fcntl.flock(fh, fcntl.LOCK_UN)  # type: ignore[arg-type]
        fh.close()  # type: ignore[attr-defined]


@pytest.fixture
def tmpfs(tmp_path: Path) -> Iterator[object]:
    """`tmpfs(size="2m", readonly=False)` mounts a fresh tmpfs (a small or read-only disk) and returns
    its directory; unmounted at the end.  Skips the test where mounting is not permitted (not root)."""
    import subprocess

    mounted: list[Path] = []

    def mount(size: str = "2m", readonly: bool = False) -> Path:
        mnt = tmp_path / f"tmpfs{len(mounted)}"
        mnt.mkdir()
        options = f"size={size}" + (",ro" if readonly else "")
        res = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mnt)], capture_output=True)
        if res.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode().strip()}")
        mounted.append(mnt)
        return mnt

    try:
        yield mount
    finally:
        for mnt in mounted:
            subprocess.run(["umount", "-l", str(mnt)], check=False)
