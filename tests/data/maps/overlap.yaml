# Two overlapping non-convex polygons (an L and a U) and a separate convex triangle.
name: overlap
bounds: [[0, 10], [0, 8]]
obstacles:
  - [[1, 1], [5, 1], [5, 2], [2, 2], [2, 6], [1, 6]]                 # L
  - [[4, 1.5], [8, 1.5], [8, 5], [7, 5], [7, 2.5], [5, 2.5], [5, 5], [4, 5]]   # U overlapping the L's foot
  - [[6, 6], [9, 6], [7.5, 7.5]]                                      # triangle
