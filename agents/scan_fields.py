"""Likelihood fields of a map window and their search pyramid (docs/slam.md, "Match").

``likelihood_field`` is the likelihood-field sensor model ``exp(-d^2 / 2 sigma^2)``, d the distance to
the nearest occupied cell. ``directional_fields`` splits it by side: one field per quadrant of beam
direction, holding only the wall faces such a beam can hit from free space (``face_masks``), so that a
thin wall seen from one side does not pull the points of its other side through it. ``build_pyramid``
max-pools a field into the levels of the correlative search (Olson 2009), and ``point_layers`` says
which directional field each scan point reads.

Grids follow docs/design.md (``field[row, col]``, row = y, cell (0, 0) lower-left).
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from mapcore.grid import OCCUPIED


def likelihood_field(grid: np.ndarray, resolution: float, sigma_m: float = 0.05,
                     occ_threshold: float = 0.6) -> np.ndarray:
    """Likelihood field ``exp(-d^2 / (2 sigma^2))`` (float32) of a log-odds or ternary grid.

    ``d`` is the Euclidean distance (m) from each cell centre to the nearest occupied cell centre;
    occupied means ``== 100`` for an int8 ternary grid and ``>= occ_threshold`` for a float log-odds
    grid. With no occupied cell the field is all zero.
    """
    grid = np.asarray(grid)
    occ = grid == OCCUPIED if grid.dtype == np.int8 else grid >= occ_threshold
    if not occ.any():
        return np.zeros(grid.shape, dtype=np.float32)
    # cv2 measures the distance of non-zero pixels to the nearest zero one: occupied cells are zeros.
    d = cv2.distanceTransform((~occ).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    d *= float(resolution)
    out = np.exp(d * d * (-0.5 / (sigma_m * sigma_m)))
    return out.astype(np.float32, copy=False)


def face_masks(grid: np.ndarray, occ_threshold: float = 0.6, free_threshold: float = -0.35,
               reach: int = 1) -> np.ndarray:
    """Occupied cells per quadrant of beam direction (4, H, W) bool, as used by ``directional_fields``.

    An occupied cell is a face with outward normal +x, -x, +y or -y when a free cell lies within ``reach``
    cells on that side (1, the robots' value: with 2 the cell behind a face counted too,
    and the office maps were worse, docs/slam.md "Team bench"). Quadrant q of beam direction
    (sign x, sign y) = (+,+), (-,+), (-,-), (+,-) only sees faces a beam of that direction can hit from
    free space: normal -x or -y for (+,+), and so on.
    """
    grid = np.asarray(grid)
    if grid.dtype == np.int8:
        occ, free = grid == OCCUPIED, grid == 0
    else:
        occ, free = grid >= occ_threshold, grid <= free_threshold
    near = []
    for ax, sgn in ((1, 1), (1, -1), (0, 1), (0, -1)):  # +x, -x, +y, -y (axis 1 = cols = x)
        m = np.zeros_like(free)
        for k in range(1, reach + 1):
            sh = np.roll(free, -sgn * k, axis=ax)  # sh[r, c] = free at k cells towards the face normal
            if sgn > 0:
                (sh[:, -k:] if ax == 1 else sh[-k:, :])[...] = False
            else:
                (sh[:, :k] if ax == 1 else sh[:k, :])[...] = False
            m |= sh
        near.append(occ & m)
    px, mx, py, my = near
    # Quadrant q: the faces whose normal points against the beam (beam (+,+) hits faces facing -x or -y).
    return np.stack([mx | my, px | my, px | py, mx | py])


def directional_fields(grid: np.ndarray, resolution: float, sigma_m: float = 0.05, occ_threshold: float = 0.6,
                       free_threshold: float = -0.35, reach: int = 1, faces: np.ndarray | None = None) -> np.ndarray:
    """Four side-aware likelihood fields (4, H, W), one per quadrant of beam direction.

    A thin wall seen so far from one side must not attract the points of its other side (they lie a
    wall's thickness away, and would pull the pose through the wall when a robot passes a doorway).
    ``face_masks`` says which occupied cells each quadrant can see (pass ``faces`` when already computed).
    """
    if faces is None:
        faces = face_masks(grid, occ_threshold, free_threshold, reach)
    out = np.empty(faces.shape, dtype=np.float32)
    for q, f in enumerate(faces):
        out[q] = likelihood_field(f.astype(np.int8) * OCCUPIED, resolution, sigma_m)
    return out


def beam_quadrant(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Quadrant index (0..3) of world beam directions, as used by ``directional_fields``."""
    q = np.where(dx >= 0, np.where(dy >= 0, 0, 3), np.where(dy >= 0, 1, 2))
    return q.astype(np.int64)


def point_layers(pts: np.ndarray, heading: float, n_layers: int) -> np.ndarray:
    """Layer index of each robot-frame point: its world beam quadrant at ``heading`` for the four
    side-aware layers, 0 for a single layer."""
    if n_layers != 4:
        return np.zeros(len(pts), dtype=np.int64)
    c, s = math.cos(heading), math.sin(heading)
    return beam_quadrant(c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1])


def build_pyramid(field0: np.ndarray, n_levels: int = 3) -> list[np.ndarray]:
    """Max-pooled pyramid at full resolution: ``levels[l][..., r, c] = max field0[..., r:r+2^l, c:c+2^l]``.

    The block is anchored at its lower-left cell so that a score at block offset (tx, ty) bounds the
    scores of the offsets (tx..tx+2^l-1, ty..ty+2^l-1) (Olson 2009). Cells past the top/right edge count
    as zero.
    """
    levels = [np.ascontiguousarray(field0, dtype=np.float32)]
    for lv in range(1, n_levels):
        h = 1 << (lv - 1)
        p = levels[-1]
        q = p.copy()
        # Max of the four half-size blocks at (0,0), (0,h), (h,0), (h,h): doubles the block side.
        np.maximum(q[..., :, :-h], p[..., :, h:], out=q[..., :, :-h])
        r = q.copy()
        np.maximum(r[..., :-h, :], q[..., h:, :], out=r[..., :-h, :])
        levels.append(r)
    return levels
