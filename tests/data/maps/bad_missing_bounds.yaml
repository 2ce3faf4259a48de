name: nobounds
obstacles:
  - [[1, 1], [3, 1], [3, 3]]
