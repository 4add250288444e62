# relaymap office: 22 x 14 m, 1.8 m corridor (y 6.1..7.9), 11 rooms with 0.9 m doors, furniture.
# Built by scenarios/build_office.py; outside the outline is unknown (solid).
image: office_map.pgm
resolution: 0.05
origin: [-0.5, -0.5, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
