"""The greedy policy: each robot to the nearest frontier, the radio ignored (an unconstrained baseline).

What explore_lite does for one robot (docs/algorithms.md, "Policies"): the frontier points of thesis
Algorithm 5 on the merged map, and each robot of the order to a different one, least total drive (the
assignment problem, scipy's ``linear_sum_assignment``). Nothing keeps a chain to the source: it is the
baseline for time to coverage, meant to be run with a radio that reaches everywhere
(``--set radio.range_m=1000``); at a short range its robots drive out of reach and their maps come back
late or not at all.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from mapcore import geodesic
from mapcore.frontiers import extract, select_points
from mapcore.grid import GridMeta, cell_to_world, world_to_cell
from mapcore.relay_tree import HOLD, VIEW, Post
from mapcore.traversability import traversable

_FAR = 1e9


def plan(grid: np.ndarray, meta: GridMeta, source, robot_xy: list[tuple[float, float]], robot_radius: float,
         min_size: int, excluded=lambda x, y: False) -> list[Post]:
    """Each robot's post (one per row of ``robot_xy``, common frame): a distinct frontier point, least total
    drive; HOLD where it stands when it has none. ``excluded(x, y)``: spots central has dropped."""
    out = [Post(-1, (float(x), float(y)), HOLD) for x, y in robot_xy]
    fronts = extract(grid, world_to_cell(meta, *source), min_size)
    if not fronts or not robot_xy:
        return out
    passable = traversable(grid, meta.resolution, robot_radius)
    points = []
    for f in select_points(fronts, passable):
        x, y = cell_to_world(meta, *f.point)
        if not excluded(x, y):
            points.append((f.point, (float(x), float(y)), int(f.size)))
    if not points:
        return out
    travel = geodesic.distances_from(passable, [world_to_cell(meta, x, y) for x, y in robot_xy], meta.resolution)
    cost = np.empty((len(robot_xy), len(points)))
    for j, (cell, _, _) in enumerate(points):
        r0, c0 = max(cell[0] - 1, 0), max(cell[1] - 1, 0)
        # the point sits on the frontier; the drive ends at its nearest reachable neighbour
        cost[:, j] = travel[:, r0:cell[0] + 2, c0:cell[1] + 2].reshape(len(robot_xy), -1).min(axis=1)
    cost = np.where(np.isfinite(cost), cost, _FAR)
    for k, j in zip(*linear_sum_assignment(cost)):
        if cost[k, j] < _FAR:
            out[k] = Post(-1, points[j][1], VIEW, points[j][2])
    return out
