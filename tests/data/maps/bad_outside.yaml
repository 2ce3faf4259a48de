name: spill
bounds: [[0, 10], [0, 10]]
obstacles:
  - [[8, 8], [11, 8], [11, 9], [8, 9]]   # reaches x = 11 > 10
