"""The core layer (no ROS): free-space ellipsoid decomposition, graph, planning, map loading, viewing cone, unicycle model."""
