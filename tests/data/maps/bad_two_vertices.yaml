name: sliver
bounds: [[0, 10], [0, 10]]
obstacles:
  - [[1, 1], [3, 1]]
