"""The rclpy QoS profile of each contract QoS kind (from monitoring_common.codec.qos)."""

from __future__ import annotations

from rclpy.qos import QoSProfile

from monitoring_common.codec import qos

from .contract import QosKind

# /clock: the ROS default profile (reliable, volatile, keep last 10), as rclpy's time source expects.
CLOCK_QOS = QoSProfile(depth=10)


def profile_of(kind: QosKind) -> QoSProfile:
    return {"clock": CLOCK_QOS, "latched": qos.LATCHED, "lockstep": qos.LOCKSTEP, "reliable": qos.RELIABLE}[kind]
