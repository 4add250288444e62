"""Costmaps for the global planner: obstacle inflation and a coarse traversal-cost grid.

This plays the part of move_base's global costmap in the thesis set-up: occupied cells are inflated by
the robot radius into lethal space, unknown space stays traversable at a higher cost (``allow_unknown``),
and a soft band around obstacles keeps paths off the walls.
"""
from __future__ import annotations

import numpy as np

from mapcore.grid import FREE, OCCUPIED, GridMeta
from mapcore.traversability import inflate, obstacle_distance

__all__ = ["downsample", "coarse_costs", "coarse_costs_with_grid"]


def downsample(grid: np.ndarray, factor: int) -> np.ndarray:
    """Coarsen a ternary grid by an integer factor (padding the top/right with UNKNOWN).

    A coarse cell is OCCUPIED if any fine cell is, FREE if any fine cell is free and none occupied,
    else UNKNOWN: occupancy wins so that thin walls never vanish, and free wins over unknown so that
    partly seen corridors stay cheap.
    """
    if factor == 1:
        return grid.astype(np.int8, copy=True)
    h, w = grid.shape
    hc, wc = -(-h // factor), -(-w // factor)
    pad = np.full((hc * factor, wc * factor), -1, dtype=np.int8)
    pad[:h, :w] = grid
    blocks = pad.reshape(hc, factor, wc, factor)
    occ = (blocks == OCCUPIED).any(axis=(1, 3))
    free = (blocks == FREE).any(axis=(1, 3))
    out = np.full((hc, wc), -1, dtype=np.int8)
    out[free] = FREE
    out[occ] = OCCUPIED
    return out


def coarse_costs(
    grid: np.ndarray,
    meta: GridMeta,
    robot_radius: float,
    coarse_res: float = 0.1,
    unknown_cost: float = 3.0,
    near_cost: float = 1.5,
):
    """Coarse traversal costs for A*: ``(cost float32 array, coarse GridMeta)``.

    cost = 1 on free cells, ``unknown_cost`` on unknown cells, inf on lethal cells (within
    ``robot_radius`` of an occupied coarse cell). Cells within 2 * robot_radius of an obstacle get an
    extra cost falling linearly from ``near_cost`` at the lethal edge to 0, so paths prefer the middle
    of corridors. The coarse grid shares the fine grid's origin; ``coarse_res`` is rounded to a whole
    number of fine cells.
    """
    cost, cmeta, _ = coarse_costs_with_grid(grid, meta, robot_radius, coarse_res, unknown_cost, near_cost)
    return cost, cmeta


def coarse_costs_with_grid(
    grid: np.ndarray,
    meta: GridMeta,
    robot_radius: float,
    coarse_res: float = 0.1,
    unknown_cost: float = 3.0,
    near_cost: float = 1.5,
):
    """``coarse_costs`` plus the downsampled ternary grid: ``(cost, coarse GridMeta, coarse grid)``."""
    factor = max(1, int(round(coarse_res / meta.resolution)))
    res = meta.resolution * factor
    cmeta = GridMeta(res, meta.origin_x, meta.origin_y)
    coarse = downsample(grid, factor)
    cost = np.where(coarse == FREE, np.float32(1.0), np.float32(unknown_cost)).astype(np.float32)
    dist = obstacle_distance(coarse, res)
    band = (dist > robot_radius) & (dist <= 2.0 * robot_radius)
    if robot_radius > 0 and band.any():
        cost[band] += near_cost * (2.0 * robot_radius - dist[band]) / robot_radius
    cost[dist <= robot_radius + 1e-6] = np.inf
    return cost, cmeta, coarse

