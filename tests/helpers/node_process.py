"""A node started as a real process, with its output collected line by line (tests only)."""

from __future__ import annotations

import contextlib
import signal
import subprocess
import threading
import time
from collections.abc import Iterator, Sequence
from typing import Any


class NodeProcess:
    """`argv --ros-args <ros_args> -p <param>...`; stop() sends SIGINT, then kills after 10 s."""

    def __init__(self, argv: Sequence[str], env: dict[str, str], params: Sequence[str]) -> None:
        cmd = list(argv)
        for p in params:
            cmd += ["-p", p]
        self.proc = subprocess.Popen(
            cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def has(self, text: str) -> bool:
        return any(text in line for line in self.lines)

    def output(self) -> str:
        return "\n".join(self.lines)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)  # run_node shuts down cleanly
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(timeout=5)
        return int(self.proc.returncode)


def spin_until(executor, done, timeout_s: float, what: str, detail=None) -> None:  # type: ignore[no-untyped-def]
    """Spin ``executor`` until ``done()``; AssertionError naming ``what`` (plus ``detail()``) on timeout."""
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            extra = detail() if detail is not None else ""
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}{extra}")
        executor.spin_once(timeout_sec=0.02)


@contextlib.contextmanager
def local_node(name: str) -> Iterator[tuple[Any, Any]]:
    """(node, executor): a node of this test process in its own context, shut down afterwards."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
