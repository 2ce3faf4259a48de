"""Level bounds the tracker MPC puts on its ellipsoid constraints, shared with the graph builder.

The MPC keeps inner collocation points at level <= ``MPC_LEVEL_MAX`` and knots
at ``MPC_LEVEL_MAX - KNOT_LEVEL_OFFSET``; a graph edge is usable only if the
two ellipsoids still overlap after tightening to ``MPC_EDGE_LEVEL`` (the
tighter of the two).  They live here, below tracker_mpc, so both packages read
one definition.  No ROS imports.
"""

MPC_LEVEL_MAX = 0.995  # ellipsoid rows: level <= this (< 1 leaves room for the plant between points)
KNOT_LEVEL_OFFSET = 1e-3  # knot rows use MPC_LEVEL_MAX - this
# The MPC cost of a plan; /mpc_stats sends its index.
COST_MODES = ("hold", "waypoint", "adjacent", "viewpoint")
MPC_EDGE_LEVEL = MPC_LEVEL_MAX - KNOT_LEVEL_OFFSET  # 0.994: an edge's overlap must survive this tightening
