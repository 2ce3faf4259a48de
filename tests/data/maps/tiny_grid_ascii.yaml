# tiny_grid.yaml with the ASCII (P2) image
image: tiny_grid_ascii.pgm
resolution: 0.5
origin: [-1.5, -1.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
