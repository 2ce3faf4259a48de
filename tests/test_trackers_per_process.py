"""Several tracker nodes per process (`--trackers-per-process K`, tracker_mpc.host), whole system.

Default: 4 trackers in two processes of 2 (and the map, coordinator and world in the launcher's shared
process), a short run, the bag checked like test_system's (every contract topic, every tick answered by
every tracker).  Slow: the same seed with K = 1 and K = 4 gives
the same bag except the MPC's solve times (wall clock).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from test_system import _run_data

from monitoring_bringup.bag.reader import open_bag
from monitoring_common.codec.sim_time import DT_NS
from monitoring_common.contract import contract_topics

pytestmark = [pytest.mark.ros, pytest.mark.timeout(600)]

REPO = Path(__file__).resolve().parents[1]
RUN = REPO / "scripts" / "run_mission.py"
TRACKERS, TARGETS, DURATION_S, SEED = 4, 6, 8.0, 5
TICKS = int(round(DURATION_S / 0.125))


def run(out: Path, env: dict[str, str], per_process: int) -> str:
    cmd = [sys.executable, str(RUN), "--map", "jagged", "--trackers", str(TRACKERS), "--targets", str(TARGETS),
           "--duration", str(DURATION_S), "--seed", str(SEED), "--out", str(out), "--no-score",
           "--trackers-per-process", str(per_process)]
    done = subprocess.run(cmd, env={**env, "PYTHONUNBUFFERED": "1"}, capture_output=True, text=True, timeout=500)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stderr


def test_two_trackers_per_process_keep_the_bag_and_the_contract(ros_env: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / "k2"
    text = run(out, os.environ.copy(), 2)
    assert "4 trackers (2 processes of up to 2)" in text and "[run] ready 7/7" in text, text  # the world too
    logs = sorted(p.name for p in (out / "logs").iterdir())
    # the default layout: map node, coordinator and world in one process, each its own node (test_node_host.py)
    assert logs == ["map_coordinator_world.log", "recorder.log", "trackers_0-1.log", "trackers_2-3.log"]
    assert "world started in map_coordinator_world" in text, text
    shared_log = (out / "logs" / "map_coordinator_world.log").read_text()
    for node in ("map_node", "coordinator", "world"):
        assert re.search(rf"\[{node}\]: {node} ready", shared_log), (node, shared_log)
    host_log = (out / "logs" / "trackers_2-3.log").read_text()
    assert re.search(r"\[tracker_2\.tracker_mpc\]: tracker_2 ready", host_log)
    assert re.search(r"\[tracker_3\.tracker_mpc\]: tracker_3 ready", host_log)
    bag = open_bag(out / "bag")
    for spec in contract_topics(TRACKERS):
        assert bag.topics[spec.name].message_count > 0, spec.name
    for i in range(TRACKERS):
        for topic in ("odom", "cmd_accel", "mpc_stats"):
            ticks = [m.log_time_ns // DT_NS for m in bag.messages(f"/tracker_{i}/{topic}")]
            assert ticks == list(range(TICKS + 1)), (i, topic)
    assert [m.log_time_ns // DT_NS for m in bag.messages("/coordinator/assignments")] == list(range(TICKS + 1))
    # The same tree's controller, fed the recorded inputs, reproduces every tick (scripts/mpc_bag_stats.py).
    replay = subprocess.run([sys.executable, str(REPO / "scripts" / "mpc_bag_stats.py"), str(out), "--replay",
                             "--trackers", "1"], capture_output=True, text=True, timeout=300)
    assert replay.returncode == 0, replay.stderr
    assert f"replayed tracker_1 ({TICKS + 1} ticks, {TICKS + 1} identical to the recording)" in replay.stdout, replay.stdout


@pytest.mark.slow
def test_the_same_seed_gives_the_same_bag_for_any_trackers_per_process(ros_env: dict[str, str],
                                                                        tmp_path: Path) -> None:
    """Lockstep makes what a tracker computes independent of which process it runs in and in which
    order the executor serves it: only the solve times (wall clock, in mpc_stats) differ."""
    env = os.environ.copy()
    run(tmp_path / "k1", env, 1)
    run(tmp_path / "k4", env, 4)
    a, b = _run_data(open_bag(tmp_path / "k1" / "bag")), _run_data(open_bag(tmp_path / "k4" / "bag"))
    assert set(a) == set(b)
    for topic in sorted(a):
        assert a[topic] == b[topic], topic
