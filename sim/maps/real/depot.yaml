image: depot.ppm
mode: trinary
resolution: 0.05
origin: [-7.14, -7.83, 0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
