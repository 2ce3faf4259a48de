"""Collocation MPC with switching ellipsoid constraints and one controller node per tracker.

Core modules (no rclpy): dynamics (unicycle + RK4 plant), collocation, nlp
(the parametric NLP and its solvers), switching (h_t, h_e), route, initial_guess,
controller (TrackerController), closed_loop (runs against the plant), params,
lockstep (the per-tick protocol: speculate, answer, prune).
ROS: node (the tracker_mpc executable).
"""

from pathlib import Path

DEFAULT_PARAMS_FILE = Path(__file__).resolve().parent / "config" / "default.yaml"
