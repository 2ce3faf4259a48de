"""The topic contract of a run (docs/architecture.md §4) as data: name, type, QoS kind.

The one source of the topic names: the nodes, the map listener, recorder, replay and scorer import them from here.
The recorder subscribes to all of these before the world starts (so tick 0 is
never missed) and the integration tests check that each one is in the bag.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

QosKind = Literal["clock", "latched", "lockstep", "reliable"]


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the contract: `type_name` is the ROS 2 form `pkg/msg/Type`."""

    name: str
    type_name: str
    qos_kind: QosKind


CLOCK = "/clock"
RUN_CONFIG = "/run/config"
MAP_OBSTACLES = "/map/obstacles"
MAP_ELLIPSOIDS = "/map/ellipsoids"
MAP_GRAPH = "/map/graph"
TARGET_POSES = "/targets/poses"
TARGET_VIEWPOINTS = "/targets/viewpoints"
ASSIGNMENTS = "/coordinator/assignments"  # every tracker's assignment of one tick (codec.coordinator_msgs)
VISITS = "/coordinator/visits"  # every visit of one tick in one message (codec.coordinator_msgs)
PARTITION = "/coordinator/partition"
LIVE_TRACKERS = "/world/live_trackers"

# Per-tracker topics: relative names inside the tracker's namespace /tracker_<i>.
ODOM = "odom"
CMD_ACCEL = "cmd_accel"
PLAN = "plan"
MPC_STATS = "mpc_stats"
ASSIGNMENT = "assignment"  # published when the tracker's list changes; latched (the current one)


def tracker_topic(tracker_index: int, leaf: str) -> str:
    """`/tracker_<i>/<leaf>` for leaf in odom, cmd_accel, plan, mpc_stats, assignment."""
    return f"/tracker_{int(tracker_index)}/{leaf}"


_SHARED: tuple[TopicSpec, ...] = (
    TopicSpec(CLOCK, "rosgraph_msgs/msg/Clock", "clock"),
    TopicSpec(RUN_CONFIG, "std_msgs/msg/String", "latched"),
    TopicSpec(MAP_OBSTACLES, "visualization_msgs/msg/MarkerArray", "latched"),
    TopicSpec(MAP_ELLIPSOIDS, "visualization_msgs/msg/MarkerArray", "latched"),
    TopicSpec(MAP_GRAPH, "std_msgs/msg/Float64MultiArray", "latched"),
    TopicSpec(TARGET_POSES, "geometry_msgs/msg/PoseArray", "lockstep"),
    TopicSpec(TARGET_VIEWPOINTS, "geometry_msgs/msg/PoseArray", "lockstep"),
    TopicSpec(ASSIGNMENTS, "std_msgs/msg/Int32MultiArray", "lockstep"),
    TopicSpec(VISITS, "std_msgs/msg/Int32MultiArray", "reliable"),
    TopicSpec(PARTITION, "std_msgs/msg/Int32MultiArray", "latched"),
    TopicSpec(LIVE_TRACKERS, "std_msgs/msg/Int32MultiArray", "lockstep"),
)

_PER_TRACKER: tuple[tuple[str, str, QosKind], ...] = (
    (ODOM, "nav_msgs/msg/Odometry", "lockstep"),
    (CMD_ACCEL, "geometry_msgs/msg/AccelStamped", "lockstep"),
    (PLAN, "nav_msgs/msg/Path", "reliable"),
    (MPC_STATS, "std_msgs/msg/Float64MultiArray", "reliable"),
    (ASSIGNMENT, "std_msgs/msg/Int32MultiArray", "latched"),
)


def contract_topics(num_trackers: int) -> list[TopicSpec]:
    """Every topic a run with `num_trackers` trackers publishes, shared ones first."""
    specs = list(_SHARED)
    for i in range(int(num_trackers)):
        specs.extend(TopicSpec(tracker_topic(i, leaf), t, kind) for leaf, t, kind in _PER_TRACKER)
    return specs
