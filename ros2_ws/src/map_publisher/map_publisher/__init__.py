"""The map node: decompose a map file and publish obstacles, ellipsoids and graph, latched."""
