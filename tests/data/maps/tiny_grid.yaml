# 6 x 4 cells of 0.5 m, lower-left corner at (-1.5, -1.0); no mode key: trinary by default
image: tiny_grid.pgm
resolution: 0.5
origin: [-1.5, -1.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
