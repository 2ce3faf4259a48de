# "box3d": a 10 m cube with four boxes and two convex polyhedra (a tetrahedron and a
# triangular prism).  Free space connected, every gap at least 2 m.
name: box3d
bounds: [[0, 10], [0, 10], [0, 10]]
robot_radius: 0.0
obstacles:
  - {box: {min: [2.0, 2.0, 0.0], max: [3.5, 3.5, 7.0]}}    # pillar standing on the floor
  - {box: {min: [5.5, 1.0, 3.0], max: [9.0, 4.0, 4.2]}}    # floating slab
  - {box: {min: [6.5, 6.5, 0.0], max: [8.5, 8.5, 5.5]}}    # block
  - {box: {min: [0.0, 5.5, 0.0], max: [4.5, 6.2, 3.0]}}    # low wall against the x = 0 face
  # tetrahedron above the low wall
  - [[1.0, 6.0, 5.0], [4.0, 6.0, 5.0], [2.5, 8.5, 5.0], [2.5, 7.0, 8.5]]
  # triangular prism above the slab
  - [[6.0, 1.0, 6.5], [9.0, 1.0, 6.5], [7.5, 4.0, 6.5], [6.0, 1.0, 8.5], [9.0, 1.0, 8.5], [7.5, 4.0, 8.5]]
