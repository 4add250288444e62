"""From a merged map to the frontier list central sends down the hierarchy (thesis 3.2, Algorithm 5).

Central adds the global geometry Algorithm 7 needs: each frontier point's collision-free distance to the
source and a coarse path there, computed on the merged map (robots only have their own maps).
"""
from __future__ import annotations

import numpy as np

from mapcore import frontiers as fr
from mapcore import geodesic
from mapcore.grid import GridMeta, cell_to_world, world_to_cell
from mapcore.traversability import traversable


def frontier_points(merged: np.ndarray, meta: GridMeta, source_xy, robot_radius: float, min_size: int,
                    max_points: int, path_spacing_m: float = 0.5) -> list[list[float]]:
    """Wire rows [x, y, size, geo_dist, px0, py0, ...] (common frame), largest frontier first, of the
    ``max_points`` largest frontiers (the scenario's ``hierarchy.max_frontier_points``)."""
    source_cell = world_to_cell(meta, *source_xy)
    fronts = fr.extract(merged, source_cell, min_size)
    if not fronts:
        return []
    passable = traversable(merged, meta.resolution, robot_radius)
    field = geodesic.distance_field(passable, source_cell, meta.resolution)
    reachable = np.isfinite(field.dist)
    fronts = fr.select_points(fronts, reachable)
    rows = []
    H, W = merged.shape
    for f in fronts[:max_points]:
        r, c = f.point
        # the reachable neighbour nearest the source carries the geodesic distance and the path
        best = None
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr or dc) and 0 <= rr < H and 0 <= cc < W and reachable[rr, cc]:
                    if best is None or field.dist[rr, cc] < field.dist[best]:
                        best = (rr, cc)
        if best is None:
            continue
        x, y = cell_to_world(meta, r, c)
        dist = float(field.dist[best]) + meta.resolution
        path = geodesic.coarse_path(field.path_to_source(best), meta, path_spacing_m)
        row = [x, y, float(f.size), dist]
        for px, py in path:
            row += [float(px), float(py)]
        rows.append(row)
    return rows
