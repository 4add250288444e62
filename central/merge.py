"""Map merging at central with known start poses (``merge: known``, docs/architecture.md "Conventions").

Each robot's map is in its own odometry frame; its transform ``(x, y, theta)`` maps that frame to the
common frame: ``p_common = R(theta) @ p_robot + (x, y)``. The merged map is what central runs frontier
extraction (thesis Algorithm 5) on.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta

__all__ = ["merge_known"]

# Unknown cells kept around the merged known extent, so a frontier on the extent's edge still has its
# unknown neighbour inside the grid.
MARGIN_CELLS = 2
_EPS = 1e-9


def _known_box(grid: np.ndarray, meta: GridMeta, transform):
    """Common-frame axis-aligned bounds (x0, y0, x1, y1) of a map's known cells after the transform,
    or None if nothing is known.

    The bounds of a rotated set equal those of its rotated convex hull, so only the corners of the
    cells on the hull of the known cells are transformed (a rotated bounding box would overshoot).
    """
    known = np.ascontiguousarray(grid != UNKNOWN).view(np.uint8)
    pts = cv2.findNonZero(known)
    if pts is None:
        return None
    hull = cv2.convexHull(pts).reshape(-1, 2).astype(np.float64)       # (col, row) of hull cells
    res = meta.resolution
    corners = np.concatenate([hull + d for d in ((0, 0), (1, 0), (0, 1), (1, 1))])
    x = meta.origin_x + corners[:, 0] * res
    y = meta.origin_y + corners[:, 1] * res
    tx, ty, th = transform
    c, s = math.cos(th), math.sin(th)
    xs = c * x - s * y + tx
    ys = s * x + c * y + ty
    return xs.min(), ys.min(), xs.max(), ys.max()


def merge_known(maps, resolution: float | None = None):
    """Merge robot maps whose transforms to the common frame are known.

    ``maps`` is a list of ``(grid int8, GridMeta, (x, y, theta))``. The output covers the union of the
    transformed known extents plus ``MARGIN_CELLS`` unknown cells, at the first map's resolution unless
    ``resolution`` is given; its origin sits on a multiple of the resolution so that cells stay put from
    one merge to the next. Every output cell centre is warped back into each robot map and takes the
    value of the cell it lands in (nearest neighbour: classes are never interpolated). Votes then decide:
    occupied if occupied votes >= free votes and > 0, free if free votes > occupied votes, else unknown.
    Values other than FREE and UNKNOWN count as occupied votes.

    Returns ``(grid int8, GridMeta)``. With no known cell anywhere the grid is empty (0 x 0) and its
    origin is (0, 0).
    """
    if resolution is None:
        if not maps:
            raise ValueError("merge_known needs at least one map or an explicit resolution")
        resolution = maps[0][1].resolution
    res = float(resolution)

    # Common-frame bounding box of every map's transformed known rectangle.
    boxes = [_known_box(np.asarray(g), m, t) for g, m, t in maps]
    present = [b for b in boxes if b is not None]
    if not present:
        return np.zeros((0, 0), np.int8), GridMeta(res, 0.0, 0.0)
    bx = np.array(present)
    # Snap outward to the resolution lattice (the epsilon keeps exact multiples from growing a cell).
    c0 = math.floor(bx[:, 0].min() / res + _EPS) - MARGIN_CELLS
    r0 = math.floor(bx[:, 1].min() / res + _EPS) - MARGIN_CELLS
    c1 = math.ceil(bx[:, 2].max() / res - _EPS) + MARGIN_CELLS
    r1 = math.ceil(bx[:, 3].max() / res - _EPS) + MARGIN_CELLS
    out_meta = GridMeta(res, c0 * res, r0 * res)
    h, w = r1 - r0, c1 - c0

    occ_votes = np.zeros((h, w), np.int32)
    free_votes = np.zeros((h, w), np.int32)
    for (grid, meta, (tx, ty, th)), box in zip(maps, boxes):
        if box is None:
            continue
        grid = np.asarray(grid)
        # Only the output window covering this map's transformed known extent needs sampling; one
        # spare cell each side so rounding at the box edge never drops a sample.
        wc0 = max(0, math.floor((box[0] - out_meta.origin_x) / res) - 1)
        wr0 = max(0, math.floor((box[1] - out_meta.origin_y) / res) - 1)
        wc1 = min(w, math.ceil((box[2] - out_meta.origin_x) / res) + 1)
        wr1 = min(h, math.ceil((box[3] - out_meta.origin_y) / res) + 1)
        rr = np.arange(wr0, wr1)
        cc = np.arange(wc0, wc1)
        xc = out_meta.origin_x + (cc + 0.5) * res          # output cell centres, common frame
        yc = out_meta.origin_y + (rr + 0.5) * res
        dx = xc[None, :] - tx
        dy = yc[:, None] - ty
        c, s = math.cos(th), math.sin(th)
        # Inverse transform: p_robot = R(theta)^T (p_common - t), then into this map's own cells.
        px = c * dx + s * dy
        py = -s * dx + c * dy
        col = np.floor((px - meta.origin_x) / meta.resolution).astype(np.int64)
        row = np.floor((py - meta.origin_y) / meta.resolution).astype(np.int64)
        inside = (row >= 0) & (row < grid.shape[0]) & (col >= 0) & (col < grid.shape[1])
        v = np.full(inside.shape, UNKNOWN, dtype=np.int16)
        v[inside] = grid[row[inside], col[inside]]
        occ_votes[wr0:wr1, wc0:wc1] += (v != FREE) & (v != UNKNOWN)
        free_votes[wr0:wr1, wc0:wc1] += v == FREE

    out = np.full((h, w), UNKNOWN, np.int8)
    out[free_votes > occ_votes] = FREE
    out[(occ_votes >= free_votes) & (occ_votes > 0)] = OCCUPIED
    return out, out_meta
