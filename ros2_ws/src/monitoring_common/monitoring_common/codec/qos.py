"""QoS profiles of the topic contract."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Map, run config, static partition: late joiners get the last message.
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# Lockstep state and commands: reliable, and transient-local so a node that
# subscribes after the first tick was sent (start-up races) still receives it
# instead of deadlocking the lockstep.  The history (100 ticks = 12.5 s) also
# lets a passive subscriber that the world does not wait for (the recorder)
# stall for a while without losing samples.
LOCKSTEP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# Events and diagnostics (visits, plans, solver statistics).
RELIABLE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
