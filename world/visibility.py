"""What a lidar can see from a set of positions: the ray casting behind m_complete (world/evaluate.py).

Rays march at half-cell steps from cell centres; a ray marks each cell it crosses up to and including the
first solid one, and stops there or at the grid edge. Because every sample position is a cell, a beam
visits the same cell offsets from wherever it starts: one integer template per beam (consecutive
repeats of a cell dropped) serves every position. The rays are cast beam by beam over all positions at
once, and a ray leaves the working set as soon as it is blocked, so the cost follows how far the rays
really get, not the lidar's range. On a campus-size map (about 1 M cells, 36 000 positions) this takes
seconds where marching every ray to full range took minutes, which is what made a world too slow to
start (issue 21).
"""
from __future__ import annotations

import math

import numpy as np

from mapcore.relay_graph import sample_positions
from mapcore.traversability import solid_mask

# Half-cell steps, as the lidar model's evaluation has always marched (in cells).
STEP_CELLS = 0.5
# The magnitude of cell index the templates are rounded at: (p + 0.5) + d is floored as it would be for
# a position p of this size, so float noise at exact half-cell crossings (sin 30 deg, ...) falls the way
# it does for the rows and columns of real maps.
_REF = 512.0

FREE_CODE, SOLID_CODE, OUTSIDE_CODE = 0, 1, 2


def ray_templates(range_cells: float, n_beams: int) -> list[np.ndarray]:
    """Per beam, the (row, col) cell offsets its ray visits in order, each cell once: (K_b, 2) int arrays."""
    n_steps = int(math.ceil(range_cells / STEP_CELLS)) + 1
    t = np.arange(n_steps) * STEP_CELLS
    ang = np.arange(n_beams) * (2 * math.pi / n_beams)
    dr = np.floor(_REF + 0.5 + np.sin(ang)[:, None] * t[None, :]).astype(np.int64) - int(_REF)
    dc = np.floor(_REF + 0.5 + np.cos(ang)[:, None] * t[None, :]).astype(np.int64) - int(_REF)
    out = []
    for b in range(n_beams):
        cells = np.stack([dr[b], dc[b]], axis=1)
        keep = np.ones(n_steps, dtype=bool)
        keep[1:] = (np.diff(cells, axis=0) != 0).any(axis=1)
        out.append(cells[keep])
    return out


def cast(solid: np.ndarray, starts: np.ndarray, templates: list[np.ndarray], progress=None) -> np.ndarray:
    """Cells seen by casting every template from every start cell ((K, 2) rows, cols) over ``solid``.

    ``progress(done, total)``, if given, is called after each beam.
    """
    h, w = solid.shape
    seen = np.zeros((h, w), dtype=bool)
    if starts.shape[0] == 0 or not templates:
        return seen
    reach = max(int(np.abs(t).max()) for t in templates) + 1
    # A border of OUTSIDE cells, as wide as any ray gets, spares every bounds check.
    code = np.full((h + 2 * reach, w + 2 * reach), OUTSIDE_CODE, dtype=np.uint8)
    code[reach:reach + h, reach:reach + w] = np.where(solid, SOLID_CODE, FREE_CODE)
    pw = w + 2 * reach
    flat = code.ravel()
    seen_flat = np.zeros(code.size, dtype=bool)  # the border's cells are marked too, and cropped off
    itype = np.int32 if code.size < 2 ** 31 else np.int64
    base0 = ((starts[:, 0] + reach) * pw + starts[:, 1] + reach).astype(itype)
    for b, tpl in enumerate(templates):
        offs = (tpl[:, 0] * pw + tpl[:, 1]).astype(itype)
        steps = np.diff(offs, append=offs[-1])  # from each cell of the ray to the next
        idx = base0 + offs[0]
        for step in steps:
            c = flat.take(idx)
            seen_flat[idx] = True
            idx = idx[c == FREE_CODE]
            if idx.size == 0:
                break
            idx += step
        if progress is not None:
            progress(b + 1, len(templates))
    return seen_flat.reshape(code.shape)[reach:reach + h, reach:reach + w].copy()


def visible_cells(grid: np.ndarray, meta, reachable: np.ndarray, range_max: float = 3.5, stride_m: float = 0.25,
                  n_beams: int = 360, progress=None) -> np.ndarray:
    """m_complete: cells a lidar of ``n_beams`` beams and ``range_max`` m sees from sample positions on
    ``reachable`` (one per ``stride_m`` block), unknown counting as solid."""
    pos = sample_positions(reachable, meta, stride_m)
    return cast(solid_mask(grid), pos, ray_templates(range_max / meta.resolution, n_beams), progress)
