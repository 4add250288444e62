"""What the floor-plan generators share (build_office.py, build_campus.py): filling a rectangle of a
grid, and the check that a plan is closed and that a robot can reach every room from the source."""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from mapcore.grid import FREE, world_to_cell


def fill(grid, meta, x0, y0, x1, y1, value) -> None:
    """Set the cells whose centres lie in the rectangle."""
    h, w = grid.shape
    c0 = max(0, int(np.ceil((x0 - meta.origin_x) / meta.resolution - 0.5 - 1e-9)))
    c1 = min(w, int(np.floor((x1 - meta.origin_x) / meta.resolution - 0.5 + 1e-9)) + 1)
    r0 = max(0, int(np.ceil((y0 - meta.origin_y) / meta.resolution - 0.5 - 1e-9)))
    r1 = min(h, int(np.floor((y1 - meta.origin_y) / meta.resolution - 0.5 + 1e-9)) + 1)
    grid[r0:r1, c0:c1] = value


def check(grid, meta, source, rooms, name: str, robot_radius: float = 0.2) -> None:
    """Raise if the outline of plan ``name`` leaks, a free cell cannot be reached from ``source``, or a
    room of ``rooms`` (clear rectangles) cannot be reached by a robot of ``robot_radius``."""
    free = grid == FREE
    src = world_to_cell(meta, *source)
    lab, _ = ndimage.label(free)
    region = lab == lab[src]
    if region[0].any() or region[-1].any() or region[:, 0].any() or region[:, -1].any():
        raise RuntimeError(f"{name} outline is open")
    if (free & ~region).any():
        raise RuntimeError(f"{name} has free cells that the source cannot reach")
    # A robot needs its radius (plus the half cell the distance transform measures to) of clearance.
    clear = ndimage.distance_transform_edt(free) * meta.resolution > robot_radius + meta.resolution / 2
    lab, _ = ndimage.label(clear, structure=np.ones((3, 3), dtype=bool))
    reach = lab == lab[src]
    for i, (x0, y0, x1, y1) in enumerate(rooms):
        r0, c0 = world_to_cell(meta, x0, y0)
        r1, c1 = world_to_cell(meta, x1, y1)
        if not reach[r0:r1, c0:c1].any():
            raise RuntimeError(f"room {i} at ({x0}, {y0}) is not reachable by the robot")
