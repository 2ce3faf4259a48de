"""Everything a scorer or a figure needs from a bag, decoded into arrays indexed by tick.

Reads only the bag (via bag_reading + the ellipsoid_map codec decoders).
Tick index t = tick - first_tick, where ticks are those of /targets/poses.
Missing samples (a lost or crashed tracker) are NaN in the float arrays.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.errors import BagError, EllipsoidGraphsError
from ellipsoid_map.obstacle_map import ObstacleMap
from monitoring_common import contract as c
from monitoring_common.codec import coordinator_msgs, map_msgs, world_msgs
from monitoring_common.codec.sim_time import DT_S

from ..bag.reader import Bag, open_bag

_TRACKER_ODOM = re.compile(r"^/tracker_(\d+)/odom$")


@dataclass
class RunData:
    bag: Bag
    config: dict[str, Any]
    dt_s: float
    ticks: np.ndarray  # (K,) ticks of /targets/poses, ascending
    missing_ticks: list[int]  # ticks absent between the first and the last
    tracker_states: np.ndarray  # (K, N, 5) [x, y, theta, v, omega]; NaN when not published
    target_xy: np.ndarray  # (K, M, 2)
    target_heading: np.ndarray  # (K, M)
    viewpoint_xy: np.ndarray  # (K, M, 2)
    eta: np.ndarray  # (K, M)
    assignment: list[dict[int, list[int]]]  # per tracker: tick -> targets in visit order
    visits_topic: list[coordinator_msgs.VisitEvent]
    obstacle_map: ObstacleMap
    ellipsoids: list[Ellipsoid]
    partition: np.ndarray | None  # owner tracker per ellipsoid, -1 none; None if not recorded
    plans: list[dict[int, np.ndarray]] = field(default_factory=list)  # per tracker: tick -> (H+1, 3)
    mpc_stats: list[list[Any]] = field(default_factory=list)  # per tracker: MpcStats in tick order
    # tick -> trackers the world held live (/world/live_trackers); None: not recorded (older bags)
    live_trackers: dict[int, list[int]] | None = None
    cmd_ticks: list[list[int]] = field(default_factory=list)  # per tracker: ticks of its recorded cmd_accel

    @property
    def num_trackers(self) -> int:
        return int(self.tracker_states.shape[1])

    @property
    def num_targets(self) -> int:
        return int(self.target_xy.shape[1])

    @property
    def first_tick(self) -> int:
        return int(self.ticks[0])

    @property
    def last_tick(self) -> int:
        return int(self.ticks[-1])

    @property
    def method(self) -> str:
        return str(self.config.get("method", "unknown"))

    def index_of(self, tick: int) -> int:
        return int(tick) - self.first_tick


def _decode(bag: Bag, topic: str, fn: Any, *, required: bool = True) -> list[tuple[int, Any]]:
    out = []
    for log_time, msg in bag.decoded(topic, required=required):
        try:
            out.append((log_time, fn(msg)))
        except EllipsoidGraphsError as exc:
            raise BagError(f"{bag.mcap_path}: topic {topic}: {exc}") from None
    return out


def _latest(bag: Bag, topic: str, fn: Any, *, required: bool = True) -> Any:
    items = _decode(bag, topic, fn, required=required)
    return items[-1][1] if items else None


def tracker_indices(bag: Bag) -> list[int]:
    found = sorted(int(m.group(1)) for t in bag.topics if (m := _TRACKER_ODOM.match(t)))
    if not found:
        raise BagError(f"{bag.mcap_path}: required topic /tracker_<i>/odom is not in the bag")
    return found


def live_trackers_of(bag: Bag) -> dict[int, list[int]] | None:
    """tick -> live tracker ids from /world/live_trackers; None if the bag does not have that topic."""
    if c.LIVE_TRACKERS not in bag.topics:
        return None
    return {tick: ids for _, (tick, ids) in _decode(bag, c.LIVE_TRACKERS, world_msgs.decode_live_trackers)}


def cmd_ticks_of(bag: Bag, num_trackers: int) -> list[list[int]]:
    """Per tracker: the ticks its recorded /tracker_<i>/cmd_accel answered, ascending."""
    return [
        sorted(tick for _, (tick, _a) in _decode(bag, c.tracker_topic(i, "cmd_accel"), world_msgs.decode_cmd,
                                                 required=False))
        for i in range(num_trackers)
    ]


def assignments_of(bag: Bag, num_trackers: int) -> list[dict[int, list[int]]]:
    """Per tracker: tick -> its targets in visit order, every tick the coordinator processed.

    From /coordinator/assignments (one message per tick); bags without it (before the batching) have
    every tick on /tracker_<i>/assignment, which now carries only the changes."""
    assignment: list[dict[int, list[int]]] = [dict() for _ in range(num_trackers)]
    topic = bag.topics.get(c.ASSIGNMENTS)
    if topic is not None and topic.message_count:
        for _, (tick, rows) in _decode(bag, c.ASSIGNMENTS, coordinator_msgs.decode_assignments):
            if len(rows) != num_trackers:
                raise BagError(f"{bag.mcap_path}: topic {c.ASSIGNMENTS}: {len(rows)} trackers at tick {tick}, "
                               f"the run has {num_trackers}")
            for i, ids in enumerate(rows):
                assignment[i][tick] = ids
        return assignment
    for i in range(num_trackers):
        for _, (tick, ids) in _decode(
            bag, c.tracker_topic(i, c.ASSIGNMENT), coordinator_msgs.decode_assignment, required=False
        ):
            assignment[i][tick] = ids
    return assignment


def load_run(path: Path | str | Bag, *, with_plans: bool = True) -> RunData:
    """Decode a bag (path or an opened Bag) into a RunData."""
    bag = path if isinstance(path, Bag) else open_bag(path)
    config = _latest(bag, c.RUN_CONFIG, world_msgs.decode_run_config, required=False) or {}
    dt_s = float(config.get("dt_s", DT_S))
    poses = _decode(bag, c.TARGET_POSES, world_msgs.decode_target_poses)
    views = _decode(bag, c.TARGET_VIEWPOINTS, world_msgs.decode_viewpoints)
    pose_by_tick = {tick: (xy, hd) for _, (tick, xy, hd) in poses}
    view_by_tick = {tick: (xy, eta) for _, (tick, xy, eta) in views}
    ticks = np.array(sorted(pose_by_tick), dtype=np.int64)
    first, last = int(ticks[0]), int(ticks[-1])
    missing = sorted(set(range(first, last + 1)) - set(pose_by_tick))
    num_ticks = last - first + 1
    num_targets = int(next(iter(pose_by_tick.values()))[0].shape[0])
    for table, topic in ((pose_by_tick, c.TARGET_POSES), (view_by_tick, c.TARGET_VIEWPOINTS)):
        odd = sorted(t for t, (xy, _) in table.items() if xy.shape[0] != num_targets)
        if odd:  # e.g. another run published in the same ROS domain
            raise BagError(f"{bag.mcap_path}: {topic} has {table[odd[0]][0].shape[0]} targets at tick {odd[0]}, "
                           f"{num_targets} at tick {first}: messages of two runs are mixed")
    trackers = tracker_indices(bag)
    n = max(int(config.get("num_trackers", 0)), trackers[-1] + 1)

    target_xy = np.full((num_ticks, num_targets, 2), np.nan)
    heading = np.full((num_ticks, num_targets), np.nan)
    view_xy = np.full((num_ticks, num_targets, 2), np.nan)
    eta = np.full((num_ticks, num_targets), np.nan)
    for tick, (xy, hd) in pose_by_tick.items():
        target_xy[tick - first], heading[tick - first] = xy, hd
    for tick, (xy, e) in view_by_tick.items():
        if first <= tick <= last:
            view_xy[tick - first], eta[tick - first] = xy, e

    states = np.full((num_ticks, n, 5), np.nan)
    for i in range(n):
        for _, (tick, state) in _decode(bag, c.tracker_topic(i, "odom"), world_msgs.decode_odom, required=False):
            if first <= tick <= last:
                states[tick - first, i] = state
    assignment = assignments_of(bag, n)

    visits = [v for _, vs in _decode(bag, c.VISITS, coordinator_msgs.decode_visits, required=False) for v in vs]
    obstacles = _latest(bag, c.MAP_OBSTACLES, map_msgs.decode_obstacles)
    ellipsoids = _latest(bag, c.MAP_ELLIPSOIDS, map_msgs.decode_ellipsoids)
    partition = _latest(bag, c.PARTITION, coordinator_msgs.decode_partition, required=False)

    run = RunData(
        bag=bag, config=config, dt_s=dt_s, ticks=np.arange(first, last + 1), missing_ticks=missing,
        tracker_states=states, target_xy=target_xy, target_heading=heading, viewpoint_xy=view_xy, eta=eta,
        assignment=assignment, visits_topic=visits, obstacle_map=obstacles, ellipsoids=ellipsoids,
        partition=partition,
    )
    run.live_trackers = live_trackers_of(bag)
    run.cmd_ticks = cmd_ticks_of(bag, n)
    run.mpc_stats = [
        [s for _, s in _decode(bag, c.tracker_topic(i, "mpc_stats"), _decode_stats, required=False)]
        for i in range(n)
    ]
    if with_plans:
        run.plans = [
            {tick: plan for _, (tick, plan) in _decode(bag, c.tracker_topic(i, "plan"), _decode_plan, required=False)}
            for i in range(n)
        ]
    return run


def _decode_stats(msg: Any) -> Any:
    from monitoring_common.codec.tracker_msgs import decode_mpc_stats

    return decode_mpc_stats(msg)


def _decode_plan(msg: Any) -> Any:
    from monitoring_common.codec.tracker_msgs import decode_plan

    return decode_plan(msg)
