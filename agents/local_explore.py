"""Exploring before central has placed the robot (feature-based merging has not matched its map yet).

Such a robot takes no goal from the hierarchy: it does not know where its frame sits in the common frame.
It grows its own map instead, so that it will match, without leaving the radio link it knows: it picks
the largest frontier of its own map close to where it last had a route to central, and when the route
drops it drives back to that spot.
"""
from __future__ import annotations

import math

import numpy as np

from mapcore.frontiers import extract, select_points
from mapcore.grid import GridMeta, cell_to_world, world_to_cell
from mapcore.traversability import traversable

LOCAL_RADIUS_M = 3.5


def pick_local_goal(grid: np.ndarray, meta: GridMeta, pose, anchor_xy, robot_radius: float,
                    radius_m: float = LOCAL_RADIUS_M, min_size: int = 8):
    """The representative point (robot frame) of the largest frontier of the robot's own map (thesis
    Algorithm 5 run from the robot) within ``radius_m`` of ``anchor_xy``, else the nearest frontier (the
    robot turns back when its link drops); None if the map has no reachable frontier."""
    cell = world_to_cell(meta, pose[0], pose[1])
    fronts = extract(grid, cell, min_size)
    if not fronts:
        return None
    best, best_d = None, math.inf
    for f in select_points(fronts, traversable(grid, meta.resolution, robot_radius)):
        x, y = cell_to_world(meta, *f.point)
        d = math.hypot(x - anchor_xy[0], y - anchor_xy[1])
        if d <= radius_m:
            return (x, y)
        if d < best_d:
            best, best_d = (x, y), d
    return best
