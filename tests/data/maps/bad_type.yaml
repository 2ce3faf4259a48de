name: typo
bounds: [[0, 10], [0, "ten"]]
obstacles: []
