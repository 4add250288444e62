"""Where a robot fits: distances to obstacles, inflation, traversable cells and reachable free space.

One distance transform (OpenCV's exact Euclidean one, several times faster than scipy's on these sizes)
serves every question of the kind "can a robot of radius r stand here":

* the planner's lethal mask (``inflate``, move_base's inflation layer): within r of an obstacle centre;
* central's and the robots' traversable cells (``traversable``): known free and not lethal, the cells
  frontier points and relay poses may use (thesis Algorithms 5 to 7);
* the evaluator's reachable space (``clearance_m``, ``reachable_free``): on the true map, where unknown
  and the outside of the grid are solid too, clearance is measured to the solid cell's face.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from mapcore.grid import FREE, UNKNOWN, GridMeta, world_to_cell

__all__ = ["components8", "obstacle_mask", "distance_to", "obstacle_distance", "inflate", "traversable", "solid_mask",
           "clearance_m", "reachable_free"]

# "exactly r away" counts as touching, whatever the float rounding of the transform
_SLACK_M = 1e-6


def components8(mask: np.ndarray) -> np.ndarray:
    """8-connected components of ``mask``: int32 labels, 0 off the mask, 1.. on it (numbered as OpenCV
    finds them; callers compare labels, never rely on their order). OpenCV's labelling rather than
    scipy.ndimage's: a robot process would import scipy.ndimage (24 MiB of RSS) for this alone."""
    mask = np.asarray(mask, dtype=bool)
    if mask.size == 0:
        return np.zeros(mask.shape, dtype=np.int32)
    _, labels = cv2.connectedComponents(np.ascontiguousarray(mask).view(np.uint8), connectivity=8,
                                        ltype=cv2.CV_32S)
    return labels


def obstacle_mask(grid: np.ndarray) -> np.ndarray:
    """Cells that are neither FREE nor UNKNOWN (normally OCCUPIED = 100)."""
    grid = np.asarray(grid)
    return (grid != FREE) & (grid != UNKNOWN)


def distance_to(mask: np.ndarray, resolution: float) -> np.ndarray:
    """Euclidean distance (m, float32) from every cell centre to the nearest True cell centre of ``mask``;
    inf everywhere when ``mask`` has no True cell."""
    mask = np.asarray(mask, dtype=bool)
    if mask.size == 0:
        return np.zeros(mask.shape, dtype=np.float32)
    if not mask.any():
        return np.full(mask.shape, np.inf, dtype=np.float32)
    src = np.where(mask, 0, 1).astype(np.uint8)  # zeros are what the transform measures to
    return cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * np.float32(resolution)


def obstacle_distance(grid: np.ndarray, resolution: float) -> np.ndarray:
    """Distance (m) from every cell centre to the nearest obstacle cell centre (inf if none)."""
    return distance_to(obstacle_mask(grid), resolution)


def inflate(grid: np.ndarray, resolution: float, radius: float) -> np.ndarray:
    """Lethal mask: cells whose centre lies within ``radius`` m of an obstacle cell centre."""
    return obstacle_distance(grid, resolution) <= radius + _SLACK_M


def traversable(grid: np.ndarray, resolution: float, robot_radius: float) -> np.ndarray:
    """Cells a robot centre may occupy: FREE and farther than ``robot_radius`` (m) from every obstacle
    cell (centre to centre). Unknown cells are never traversable."""
    return (np.asarray(grid) == FREE) & ~inflate(grid, resolution, robot_radius)


def solid_mask(grid: np.ndarray) -> np.ndarray:
    """Occupied or unknown (anything that is not free) is solid."""
    return np.asarray(grid) != FREE


def clearance_m(grid: np.ndarray, meta: GridMeta) -> np.ndarray:
    """Distance (m) from each cell centre to the nearest solid cell's face; 0 on solid cells.

    Unknown cells and the outside of the grid count as solid (the evaluator's view of the true map).
    """
    solid = np.pad(solid_mask(grid), 1, constant_values=True)
    d = distance_to(solid, 1.0)[1:-1, 1:-1].astype(np.float64)
    # The transform measures centre to centre; the solid cell's face is half a cell nearer.
    return np.where(d > 0, (d - 0.5) * meta.resolution, 0.0)


def reachable_free(grid: np.ndarray, meta: GridMeta, source_xy, robot_radius: float) -> np.ndarray:
    """Free cells with clearance > robot_radius, 8-connected to the source cell.

    If the source cell itself is too close to a wall, the clear cells within robot_radius + one cell of
    it seed the search instead (a wall cannot lie between them); no such cell gives an empty mask.
    """
    clear = clearance_m(grid, meta) > robot_radius
    r, c = world_to_cell(meta, source_xy[0], source_xy[1])
    h, w = clear.shape
    if not (0 <= r < h and 0 <= c < w):
        return np.zeros_like(clear)
    lab = components8(clear)
    if clear[r, c]:
        return lab == lab[r, c]
    k = int(math.ceil(robot_radius / meta.resolution)) + 1
    win = lab[max(0, r - k):r + k + 1, max(0, c - k):c + k + 1]
    yy, xx = np.mgrid[max(0, r - k):r + k + 1, max(0, c - k):c + k + 1]
    near = (np.hypot(yy - r, xx - c) * meta.resolution <= robot_radius + meta.resolution) & (win > 0)
    return np.isin(lab, np.unique(win[near])) & clear
