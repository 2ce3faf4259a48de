"""Scorer: the age/gap metrics (properties + a worked example), visits from the topic vs
recomputed, safety, figures, and bad input (missing/truncated/corrupt bag, missing topic)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image
from rclpy.serialization import serialize_message

from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.errors import BagError, ConfigError
from ellipsoid_map.obstacle_map import ObstacleMap
from monitoring_bringup.analysis.run_data import load_run
from monitoring_bringup.analysis.score_outputs import score_paths
from monitoring_bringup.analysis.scoring import (
    age_series,
    method_summary,
    monitoring_score,
    revisit_gaps,
    score_run,
    visit_episodes,
)
from monitoring_bringup.bag.qos_yaml import profile_to_dict
from monitoring_bringup.bag.writer import BagWriter
from monitoring_common.codec import coordinator_msgs, map_msgs, qos, world_msgs
from monitoring_common.codec.sim_time import DT_NS, clock_of_tick
from monitoring_common.contract_qos import CLOCK_QOS

REPO = Path(__file__).resolve().parents[1]
SCORE = REPO / "scripts" / "score_run.py"
DT = 0.125


def _score_main() -> object:
    spec = importlib.util.spec_from_file_location("score_run_script", SCORE)
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module.main


# ------------------------------------------------------------------ metric core


def test_episodes_merge_consecutive_ticks() -> None:
    assert visit_episodes([3, 4, 5, 9, 11, 12, 4]) == [(3, 5), (9, 9), (11, 12)]
    assert visit_episodes([]) == []


def test_worked_example() -> None:
    # 24 ticks; target 0 visited at ticks 5..8, target 1 never.
    score = monitoring_score([[5, 6, 7, 8], []], 0, 23, DT)
    t0, t1 = score.per_target
    assert t0.age_mean_s == pytest.approx((0 + 1 + 2 + 3 + 4 + sum(range(1, 16))) / 24 * DT)
    assert (t0.age_max_s, t0.gap_mean_s, t0.gap_max_s) == pytest.approx((15 * DT, (5 + 15) / 2 * DT, 15 * DT))
    assert (t0.visit_episodes, t0.visited_ticks, t0.first_visit_s) == (1, 4, 5 * DT)
    assert (t1.age_mean_s, t1.age_max_s, t1.gap_mean_s, t1.gap_max_s) == pytest.approx(
        (11.5 * DT, 23 * DT, 23 * DT, 23 * DT))
    assert t1.first_visit_s is None
    assert score.age_mean_s == pytest.approx((130 + 276) / 48 * DT)
    assert score.gap_mean_s == pytest.approx((5 + 15 + 23) / 3 * DT)
    assert (score.age_max_s, score.gap_max_s, score.targets_never_visited) == (23 * DT, 23 * DT, 1)


@given(
    visits=st.lists(st.integers(0, 300), max_size=60),
    first=st.integers(0, 20),
    length=st.integers(1, 300),
)
def test_age_and_gap_properties(visits: list[int], first: int, length: int) -> None:
    last = first + length
    ages = age_series(visits, first, last, DT)
    gaps = revisit_gaps(visits, first, last, DT)
    inside = sorted({v for v in visits if first <= v <= last})
    assert ages.shape == (length + 1,) and ages[0] == 0.0 and np.all(ages >= 0)
    assert np.all(ages[np.array(inside, dtype=int) - first] == 0.0)
    steps = np.diff(ages)
    assert np.all((np.isclose(steps, DT)) | (ages[1:] == 0.0))  # grows one tick at a time or resets
    assert np.all(gaps > 0)
    if gaps.size:  # a gap ending in a visit is one tick longer than the age peak before it
        assert ages.max() - 1e-9 <= gaps.max() <= ages.max() + DT + 1e-9
    else:
        assert ages.max() == 0.0
    if not inside:
        assert gaps.tolist() == pytest.approx([length * DT])


# ------------------------------------------------------------------ a synthetic run bag


OBSTACLE = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])
ELLIPSOIDS = [Ellipsoid.from_axes([-2.5, 0.0], [2.6, 5.2]), Ellipsoid.from_axes([2.5, 0.0], [2.6, 5.2])]
TICKS = 24


def tracker_positions(k: int) -> list[tuple[float, float]]:
    t0 = (1.0, 0.0) if 5 <= k <= 9 else (-4.0, -4.0)  # in target 0's cone at ticks 5..9
    t1 = {10: (1.5, 1.5), 11: (1.5, 1.5), 12: (0.0, 4.9)}.get(k, (-4.0, 4.0))  # 2 in the obstacle, 1 outside
    return [t0, t1]


def write_run_bag(bag_dir: Path, *, method: str = "static-ellipsoid", seed: int = 1,
                  skip_topic: str | None = None, extra_targets_at: int | None = None, map_name: str = "box",
                  visit_rule: str | None = None, assignments: tuple[list[int], list[int]] = ([0], [1]),
                  assignment_of: Callable[[int], list[list[int]]] | None = None, old_layout: bool = False) -> None:
    """A 2-tracker run bag.  Assignments as the coordinator records them: /coordinator/assignments every
    tick and /tracker_<i>/assignment when tracker i's list changed; `old_layout`: as before the batching,
    every tick on /tracker_<i>/assignment only.  `assignment_of(k)`: both trackers' lists at tick k."""
    omap = ObstacleMap("box", [[-5, 5], [-5, 5]], [OBSTACLE])
    w = BagWriter(bag_dir)

    def put(topic: str, type_name: str, profile: object, tick: int, msg: object) -> None:
        if topic == skip_topic:
            return
        if not w.has_topic(topic):
            w.add_topic(topic, type_name, [profile_to_dict(profile)])  # type: ignore[arg-type]
        w.write(topic, tick * DT_NS, serialize_message(msg))

    config = {"method": method, "seed": seed, "map": map_name, "num_trackers": 2, "num_targets": 2, "dt_s": DT}
    if visit_rule is not None:
        config["visit_rule"] = visit_rule
    put("/run/config", "std_msgs/msg/String", qos.LATCHED, 0, world_msgs.encode_run_config(config))
    put("/map/obstacles", "visualization_msgs/msg/MarkerArray", qos.LATCHED, 0, map_msgs.encode_obstacles(omap))
    put("/map/ellipsoids", "visualization_msgs/msg/MarkerArray", qos.LATCHED, 0,
        map_msgs.encode_ellipsoids(ELLIPSOIDS))
    put("/coordinator/partition", "std_msgs/msg/Int32MultiArray", qos.LATCHED, 0,
        coordinator_msgs.encode_partition(np.array([0, 1])))
    targets = np.array([[0.0, 0.0], [3.0, 3.0]])
    headings = np.array([0.0, np.pi / 2])
    sent: list[list[int] | None] = [None, None]
    for k in range(TICKS):
        put("/clock", "rosgraph_msgs/msg/Clock", CLOCK_QOS, k, clock_of_tick(k))
        rows = assignment_of(k) if assignment_of is not None else [list(a) for a in assignments]
        if not old_layout:
            put("/coordinator/assignments", "std_msgs/msg/Int32MultiArray", qos.LOCKSTEP, k,
                coordinator_msgs.encode_assignments(k, rows))
        for i, (x, y) in enumerate(tracker_positions(k)):
            put(f"/tracker_{i}/odom", "nav_msgs/msg/Odometry", qos.LOCKSTEP, k,
                world_msgs.encode_odom(i, k, [x, y, 0.0, 0.0, 0.0]))
            if old_layout or rows[i] != sent[i]:
                put(f"/tracker_{i}/assignment", "std_msgs/msg/Int32MultiArray",
                    qos.LOCKSTEP if old_layout else qos.LATCHED, k, coordinator_msgs.encode_assignment(k, rows[i]))
                sent[i] = rows[i]
        if k == extra_targets_at:  # a message of another run (3 targets) in the same domain
            put("/targets/poses", "geometry_msgs/msg/PoseArray", qos.LOCKSTEP, k,
                world_msgs.encode_target_poses(k, np.zeros((3, 2)), np.zeros(3)))
            continue
        put("/targets/poses", "geometry_msgs/msg/PoseArray", qos.LOCKSTEP, k,
            world_msgs.encode_target_poses(k, targets, headings))
        put("/targets/viewpoints", "geometry_msgs/msg/PoseArray", qos.LOCKSTEP, k,
            world_msgs.encode_viewpoints(k, targets, headings, 1.0))
        if 5 <= k <= 8:  # the topic misses tick 9 on purpose: the comparison must see it
            put("/coordinator/visits", "std_msgs/msg/Int32MultiArray", qos.RELIABLE, k,
                coordinator_msgs.encode_visits(k, [(0, 0)]))
    w.close()


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("run") / "bag"
    write_run_bag(bag)
    return bag


def test_score_of_the_synthetic_run(run_bag: Path) -> None:
    score = score_run(load_run(run_bag))
    assert (score.method, score.seed, score.num_trackers, score.num_targets) == ("static-ellipsoid", 1, 2, 2)
    assert (score.first_tick, score.last_tick, score.missing_ticks) == (0, TICKS - 1, [])
    assert score.monitoring.per_target[0].visited_ticks == 4
    assert score.monitoring_recomputed.per_target[0].visited_ticks == 5
    assert score.monitoring.per_target[1].visited_ticks == 0
    assert score.visits.matching == 4 and score.visits.only_recomputed == [(9, 0, 0)]
    assert score.visits.only_in_topic == []
    assert score.monitoring.age_max_s == pytest.approx((TICKS - 1) * DT)
    s = score.safety
    assert s.tracker_samples == 2 * TICKS
    assert s.samples_inside_obstacles == 2 and s.samples_outside_ellipsoids == 1
    assert s.min_clearance_m == 0.0 and s.min_clearance_per_tracker_m[0] == pytest.approx(1.0)
    assert score.mpc[-1].solves == 0  # no /tracker_<i>/mpc_stats recorded in this bag


def test_outputs_json_table_and_pictures(run_bag: Path, tmp_path: Path) -> None:
    out = score_paths([run_bag], tmp_path / "score", max_frames=12)
    data = json.loads(out.json_path.read_text())
    assert data["monitoring"]["per_target"][0]["gap_max_s"] == pytest.approx(15 * DT)  # topic: last visit 8
    assert data["monitoring_recomputed"]["per_target"][0]["gap_max_s"] == pytest.approx(14 * DT)  # poses: 9
    assert data["safety"]["samples_inside_obstacles"] == 2
    text = out.table_path.read_text()
    assert "age mean" in text and "gap max" in text and "inside obstacles 2" in text
    names = sorted(p.name for p in out.figures)
    assert names == ["ages.png", "animation.gif", "boxplots.png", "trajectories.png"]
    with Image.open(out.out_dir / "animation.gif") as gif:
        assert gif.n_frames == 12 or gif.n_frames == 13
    with Image.open(out.out_dir / "trajectories.png") as png:
        assert png.size[0] > 500


def test_several_runs_give_a_per_map_and_method_summary(tmp_path: Path) -> None:
    bags = []
    for k, method in enumerate(["static-ellipsoid", "static-ellipsoid", "dynamic-voronoi", "static-ellipsoid"]):
        bags.append(tmp_path / f"r{k}" / "bag")
        write_run_bag(bags[-1], method=method, seed=k, map_name="box" if k < 3 else "other")
    out = score_paths(bags, tmp_path / "summary", figures=False)
    summary = json.loads(out.json_path.read_text())["by_map_method"]
    map_name = out.scores[0].map
    se, dv = summary[f"{map_name}/static-ellipsoid"], summary[f"{map_name}/dynamic-voronoi"]
    assert se["runs"] == 2 and dv["runs"] == 1 and se["map"] == map_name
    assert se["age_max_s"]["std"] == 0.0  # same trajectories, other seeds
    assert summary["other/static-ellipsoid"]["runs"] == 1  # maps are not pooled
    assert method_summary(out.scores) == summary
    assert sorted(p.name for p in (tmp_path / "summary").iterdir() if p.is_dir()) == [
        "000_static-ellipsoid_seed0", "001_static-ellipsoid_seed1", "002_dynamic-voronoi_seed2",
        "003_static-ellipsoid_seed3"]


# ------------------------------------------------------------------ bad input


def test_truncated_bag_is_one_line_exit_2(run_bag: Path, tmp_path: Path) -> None:
    bag = tmp_path / "cut"
    bag.mkdir()
    data = (run_bag / "bag_0.mcap").read_bytes()
    (bag / "bag_0.mcap").write_bytes(data[: len(data) // 2])
    (bag / "metadata.yaml").write_text((run_bag / "metadata.yaml").read_text().replace("bag_0", "bag_0"))
    res = subprocess.run([sys.executable, str(SCORE), str(bag), "--no-figures"], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert str(bag / "bag_0.mcap") in res.stderr and "truncated" in res.stderr


def test_flipped_bytes_are_reported(run_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "flip"
    bag.mkdir()
    data = bytearray((run_bag / "bag_0.mcap").read_bytes())
    mid = len(data) // 3
    data[mid: mid + 8] = bytes(b ^ 0x5A for b in data[mid: mid + 8])
    (bag / "bag_0.mcap").write_bytes(bytes(data))
    (bag / "metadata.yaml").write_text((run_bag / "metadata.yaml").read_text())
    assert _score_main()([str(bag), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "bag_0.mcap" in err and "corrupt" in err


def test_missing_dir_and_missing_topic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    main = _score_main()
    assert main([str(tmp_path / "absent")]) == 2
    assert "absent: no such file or directory" in capsys.readouterr().err
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    assert main([str(tmp_path / "loop")]) == 2
    assert "loop: broken symlink or symlink loop" in capsys.readouterr().err
    bag = tmp_path / "no_poses" / "bag"
    write_run_bag(bag, skip_topic="/targets/poses")
    assert main([str(bag.parent), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "required topic /targets/poses is not in the bag" in err and err.count("\n") == 1
    mixed = tmp_path / "mixed" / "bag"
    write_run_bag(mixed, extra_targets_at=5)
    with pytest.raises(BagError, match="/targets/poses has 3 targets at tick 5, 2 at tick 0: messages of two runs"):
        load_run(mixed)
    with pytest.raises(BagError, match="/map/ellipsoids"):
        other = tmp_path / "no_ell" / "bag"
        write_run_bag(other, skip_topic="/map/ellipsoids")
        load_run(other)


def _changing_assignments(k: int) -> list[list[int]]:
    """Both trackers' lists at tick k: tracker 0 swaps its order at 6 and drops target 1 at 15."""
    first = [0, 1] if k < 6 else [1, 0] if k < 15 else [0]
    return [first, [1] if k < 10 else [] if k < 12 else [1, 0]]


@pytest.mark.parametrize("rule", ["any", "current", "assigned"])
def test_old_and_batched_assignment_bags_score_the_same(tmp_path: Path, rule: str) -> None:
    """A bag written before the batching (every tick on /tracker_<i>/assignment) and one written now
    (/coordinator/assignments every tick, /tracker_<i>/assignment only the changes) of the same run give
    the same assignments and the same score.json."""
    old, new = tmp_path / "old" / "bag", tmp_path / "new" / "bag"
    write_run_bag(old, visit_rule=rule, assignment_of=_changing_assignments, old_layout=True)
    write_run_bag(new, visit_rule=rule, assignment_of=_changing_assignments)
    old_run, new_run = load_run(old), load_run(new)
    assert "/coordinator/assignments" not in old_run.bag.topics
    assert new_run.bag.topics["/tracker_0/assignment"].message_count == 3  # ticks 0, 6 and 15
    assert new_run.bag.topics["/tracker_1/assignment"].message_count == 3  # ticks 0, 10 and 12
    expected = [{k: _changing_assignments(k)[i] for k in range(TICKS)} for i in range(2)]
    assert old_run.assignment == new_run.assignment == expected
    a = score_paths([old], tmp_path / "score_old", figures=False, animation=False)
    b = score_paths([new], tmp_path / "score_new", figures=False, animation=False)
    score_a, score_b = json.loads(a.json_path.read_text()), json.loads(b.json_path.read_text())
    assert score_a.pop("bag").endswith("old/bag") and score_b.pop("bag").endswith("new/bag")
    assert score_a == score_b


def test_a_bad_batched_assignments_topic_is_one_line(tmp_path: Path) -> None:
    bag = tmp_path / "three" / "bag"
    write_run_bag(bag, assignment_of=lambda k: [[0], [1], []])
    with pytest.raises(BagError, match=r"topic /coordinator/assignments: 3 trackers at tick 0, the run has 2"):
        load_run(bag)


def test_same_bag_twice_counts_once(run_bag: Path, tmp_path: Path) -> None:
    out = score_paths([run_bag, run_bag.parent, tmp_path / ".." / tmp_path.name / ".." / run_bag.parent.name],
                      tmp_path / "s", figures=False, animation=False)
    assert len(out.scores) == 1 and len(out.notes) == 2 and "counted once" in out.notes[0]


def test_summary_keeps_decimals_and_max_frames_must_be_positive(run_bag: Path, tmp_path: Path) -> None:
    other = tmp_path / "other" / "bag"
    write_run_bag(other, seed=7)
    out = score_paths([run_bag, other], tmp_path / "s", figures=False)
    assert f"[{23 * DT:.2f}, {23 * DT:.2f}]" in out.table  # age max 2.875 s, not [3,3]
    with pytest.raises(ConfigError, match="--max-frames 0: must be at least 1"):
        score_paths([run_bag], tmp_path / "t", max_frames=0)
    assert not (tmp_path / "t").exists()


def test_a_failed_multi_run_score_leaves_nothing(run_bag: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad" / "bag"
    write_run_bag(bad, skip_topic="/targets/poses")
    with pytest.raises(BagError, match="required topic /targets/poses"):
        score_paths([run_bag, bad], tmp_path / "summary", figures=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad"]  # no summary/, no partial directory
    previous = tmp_path / "kept"
    previous.mkdir()
    (previous / "summary.txt").write_text("earlier result")
    with pytest.raises(BagError):
        score_paths([run_bag, bad], previous, figures=False)
    assert [p.name for p in previous.iterdir()] == ["summary.txt"]
    assert (previous / "summary.txt").read_text() == "earlier result"


def test_unwritable_out_and_binary_metadata_are_one_line(run_bag: Path, tmp_path: Path, tmpfs) -> None:  # noqa: ANN001
    mnt = tmpfs("1m", readonly=True)
    res = subprocess.run([sys.executable, str(SCORE), str(run_bag), "--no-figures", "--out", str(mnt / "s")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr, res.stderr
    assert f"--out {mnt / 's'}: cannot write (Read-only file system)" in res.stderr
    bag = tmp_path / "binary"
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes((run_bag / "bag_0.mcap").read_bytes())
    (bag / "metadata.yaml").write_bytes(bytes(range(128, 256)) * 8)
    for script in (SCORE, SCORE.with_name("replay_bag.py")):
        res = subprocess.run([sys.executable, str(script), str(bag)], capture_output=True, text=True, timeout=60)
        assert res.returncode == 2 and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr, res.stderr
        assert "metadata.yaml: not a text file" in res.stderr
