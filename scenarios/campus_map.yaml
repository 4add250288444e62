# relaymap campus: 56 x 44 m walled site, four 24.5 x 18.5 m office wings on 2 to 3 m halls,
# 42 rooms with 0.9 m doors. Built by scenarios/build_campus.py; outside is unknown (solid).
image: campus_map.pgm
resolution: 0.05
origin: [-0.5, -0.5, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
