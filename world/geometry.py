"""Wall geometry from an occupancy grid: solid rectangles, their edges and the solid/free boundary.

The map outside the grid is solid: every function here pads the grid with a 1-cell solid border, so
rectangles and segments also cover the ring of cells just outside the grid.
"""
from __future__ import annotations

import numpy as np

from mapcore.grid import OCCUPIED, UNKNOWN, GridMeta


def solid_mask(grid: np.ndarray, unknown_is_solid: bool = True) -> np.ndarray:
    """Boolean mask of solid cells, padded with a 1-cell solid border (shape (H+2, W+2))."""
    g = np.asarray(grid)
    solid = g == OCCUPIED
    if unknown_is_solid:
        solid |= g == UNKNOWN
    return np.pad(solid, 1, constant_values=True)


def _runs(mask: np.ndarray):
    """Horizontal runs of True per row: arrays (row, c0, c1) with c1 exclusive, sorted by row then c0."""
    h, w = mask.shape
    m = np.zeros((h, w + 2), dtype=np.int8)
    m[:, 1:-1] = mask
    d = np.diff(m, axis=1)
    rs, cs = np.nonzero(d == 1)
    _, ce = np.nonzero(d == -1)
    # nonzero is row-major, so starts and ends pair up in order within each row.
    return rs, cs, ce


def walls_from_grid(grid: np.ndarray, meta: GridMeta, unknown_is_solid: bool = True) -> np.ndarray:
    """Axis-aligned rectangles (M, 4) [xmin, ymin, xmax, ymax] in metres exactly covering solid cells.

    Solid = occupied (and unknown if ``unknown_is_solid``), plus a 1-cell solid border around the grid.
    Runs are merged per row, then identical runs in consecutive rows merge into one rectangle.
    """
    mask = solid_mask(grid, unknown_is_solid)
    rows, c0, c1 = _runs(mask)
    if rows.size == 0:
        return np.zeros((0, 4))
    # Sort by (c0, c1, row) so a run continuing the rectangle of the row below is its predecessor.
    order = np.lexsort((rows, c1, c0))
    r, a, b = rows[order], c0[order], c1[order]
    new = np.ones(r.size, dtype=bool)
    new[1:] = ~((a[1:] == a[:-1]) & (b[1:] == b[:-1]) & (r[1:] == r[:-1] + 1))
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], r.size) - 1
    res = meta.resolution
    # Padded index i corresponds to grid index i - 1.
    ox, oy = meta.origin_x - res, meta.origin_y - res
    return np.column_stack([
        ox + a[starts] * res,
        oy + r[starts] * res,
        ox + b[starts] * res,
        oy + (r[ends] + 1) * res,
    ]).astype(np.float64)


def rect_edges(rects: np.ndarray) -> np.ndarray:
    """The 4 edges of each rectangle as segments (4M, 4) [x0, y0, x1, y1], counter-clockwise."""
    r = np.asarray(rects, dtype=np.float64).reshape(-1, 4)
    x0, y0, x1, y1 = r[:, 0], r[:, 1], r[:, 2], r[:, 3]
    edges = np.stack([
        np.column_stack([x0, y0, x1, y0]),
        np.column_stack([x1, y0, x1, y1]),
        np.column_stack([x1, y1, x0, y1]),
        np.column_stack([x0, y1, x0, y0]),
    ], axis=1)
    return edges.reshape(-1, 4)


def boundary_segments(grid: np.ndarray, meta: GridMeta, unknown_is_solid: bool = True) -> np.ndarray:
    """Merged cell edges between solid and non-solid cells (K, 4), solid on the left of each segment.

    Rays and radio links from free space meet these exactly where they meet the rectangles of
    ``walls_from_grid``, but there are far fewer of them (no edges buried inside solid areas).
    """
    mask = solid_mask(grid, unknown_is_solid)
    res = meta.resolution
    ox, oy = meta.origin_x - res, meta.origin_y - res
    out = []
    # Horizontal edges: the line y = j between padded rows j-1 and j.
    below, above = mask[:-1, :], mask[1:, :]
    for m, solid_above in ((below & ~above, False), (above & ~below, True)):
        j, c0, c1 = _runs(m)
        y = oy + (j + 1) * res
        xa, xb = ox + c0 * res, ox + c1 * res
        # Solid on the left: going +x has the left side above.
        seg = np.column_stack([xa, y, xb, y]) if solid_above else np.column_stack([xb, y, xa, y])
        out.append(seg)
    # Vertical edges: transpose and reuse the run finder along columns.
    left, right = mask[:, :-1], mask[:, 1:]
    for m, solid_right in ((left & ~right, False), (right & ~left, True)):
        i, r0, r1 = _runs(m.T)
        x = ox + (i + 1) * res
        ya, yb = oy + r0 * res, oy + r1 * res
        # Going +y has the left side at -x, so solid on the right goes -y.
        seg = np.column_stack([x, yb, x, ya]) if solid_right else np.column_stack([x, ya, x, yb])
        out.append(seg)
    return np.concatenate(out).astype(np.float64)
