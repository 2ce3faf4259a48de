"""Target assignment, visit detection and staleness-ordered visiting.

Pure cores (no rclpy): visits (the viewing-cone test), kcenter, assignment
(the four methods), visit_order (t_seen and the staleness heuristic),
liveness, core (one tick), lockstep (tick assembly: which tick is processed
when).  node.py is the `coordinator` ROS node.
"""

from pathlib import Path

DEFAULT_PARAMS_FILE = Path(__file__).resolve().parent / "params" / "coordinator_defaults.yaml"
