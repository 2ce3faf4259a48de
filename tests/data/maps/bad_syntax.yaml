name: broken
bounds: [[0, 10], [0, 10]
obstacles: []
