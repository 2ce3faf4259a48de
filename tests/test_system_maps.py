"""The whole system through the launcher on generated maps nobody hand-tuned.

A SLAM-like map (a ~5 m room with pillars inside a 19.2 m image of unknown
space, saved as map_saver does): the run completes, every target is visited at
least once in 60 s of simulated time, no tracker sample lies in an obstacle.
A maze (slow): the run completes and is safe.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ellipsoid_map.synthetic_maps import maze, slam_arena

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
RUN = REPO / "scripts" / "run_mission.py"


def run(map_file: Path, out: Path, env: dict[str, str], trackers: int, targets: int, duration_s: float) -> dict:
    cmd = [sys.executable, str(RUN), "--map", str(map_file), "--trackers", str(trackers), "--targets", str(targets),
           "--duration", str(duration_s), "--seed", "3", "--out", str(out), "--no-animation"]
    proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-4000:]
    logs = "".join(p.read_text(errors="replace") for p in (out / "logs").glob("*.log"))
    assert "1 graph component(s) for 1 free region(s)" in logs  # the map node's summary line
    return json.loads((out / "score" / "score.json").read_text())


def test_slam_arena_every_target_visited_and_safe(tmp_path: Path, ros_env: dict[str, str]) -> None:
    map_file = slam_arena(tmp_path / "arena.yaml", seed=5)
    score = run(map_file, tmp_path / "run", ros_env, trackers=2, targets=4, duration_s=60.0)
    assert score["safety"]["samples_inside_obstacles"] == 0
    assert score["safety"]["tracker_samples"] > 0
    assert score["monitoring"]["targets_never_visited"] == 0, score["monitoring"]["per_target"]


@pytest.mark.slow
def test_maze_run_completes_and_is_safe(tmp_path: Path, ros_env: dict[str, str]) -> None:
    map_file = maze(tmp_path / "maze.yaml", seed=4, cells=5)
    score = run(map_file, tmp_path / "run", ros_env, trackers=2, targets=4, duration_s=40.0)
    assert score["safety"]["samples_inside_obstacles"] == 0
    assert score["safety"]["tracker_samples"] > 0
