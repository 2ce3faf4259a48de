# tiny_grid with free_thresh 0.2: grey 205 (p = 0.196) stays free, grey 200 (p = 0.216) becomes an obstacle
image: tiny_grid.pgm
resolution: 0.5
origin: [-1.5, -1.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.2
mode: trinary
