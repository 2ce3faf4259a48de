"""Free-space ellipsoid decomposition, ellipsoid graph, planning and the map node."""
