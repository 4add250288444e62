# TurtleBot3 house (turtlebot3_simulations, Apache-2.0: see LICENSE-house.txt),
# rebuilt by scenarios/build_house.py from the wall boxes that cross the lidar plane (z = 0.132 m).
# footprint 15.15 x 10.70 m (x -7.575..7.578, y -5.350..5.350)
# outline NOT closed at lidar height: flood fill from the source escapes
# sealed outer opening x 0.68..1.58, y -0.25..-0.10 (54 cells set occupied)
# Free = reachable from the source (-3.0, 1.0); outside and margin are unknown (solid).
image: house_map.pgm
resolution: 0.05
origin: [-8.075, -5.85, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
