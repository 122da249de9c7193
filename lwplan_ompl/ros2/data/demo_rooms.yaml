image: demo_rooms.pgm
mode: trinary
resolution: 0.05
origin: [-3.2, -1.6, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
