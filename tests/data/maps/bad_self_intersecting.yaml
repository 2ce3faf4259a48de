name: bowtie
bounds: [[0, 10], [0, 10]]
obstacles:
  - [[1, 1], [3, 1], [3, 3], [2, 3]]
  - [[5, 5], [7, 7], [7, 5], [5, 7]]     # a bow-tie: edges cross at (6, 6)
