# A long wall from the left edge to x = 3 with a gap on the right: a target just below the wall is
# near a tracker above it in a straight line but far from it by path (coordinator tests).
name: coord_wall
bounds: [[-7, 7], [-6, 6]]
obstacles:
  - {box: {min: [-7, -0.25], max: [3, 0.25]}}
