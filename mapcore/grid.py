"""Occupancy grids: cell values, metadata and world/cell conversions.

Conventions (docs/architecture.md): ``grid[row, col]`` is int8, row = y index, cell (0, 0) is the lower-left
cell, values -1 unknown, 0 free, 100 occupied (ROS OccupancyGrid).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

UNKNOWN = -1
FREE = 0
OCCUPIED = 100


@dataclass(frozen=True)
class GridMeta:
    """Resolution (m/cell) and the world position of the lower-left corner of cell (0, 0)."""

    resolution: float
    origin_x: float
    origin_y: float


def world_to_cell(meta: GridMeta, x, y):
    """World coordinates to (row, col), floored. Accepts scalars or numpy arrays."""
    col = np.floor((np.asarray(x, dtype=float) - meta.origin_x) / meta.resolution).astype(np.int64)
    row = np.floor((np.asarray(y, dtype=float) - meta.origin_y) / meta.resolution).astype(np.int64)
    if col.ndim == 0:
        return int(row), int(col)
    return row, col


def cell_to_world(meta: GridMeta, row, col):
    """(row, col) to the world position of the cell centre. Accepts scalars or numpy arrays."""
    x = meta.origin_x + (np.asarray(col, dtype=float) + 0.5) * meta.resolution
    y = meta.origin_y + (np.asarray(row, dtype=float) + 0.5) * meta.resolution
    if x.ndim == 0:
        return float(x), float(y)
    return x, y


def in_bounds(shape, row, col) -> bool:
    return 0 <= row < shape[0] and 0 <= col < shape[1]


def nearest_true(mask: np.ndarray, cell) -> tuple[int, int] | None:
    """The True cell of ``mask`` nearest to ``cell`` (Euclidean, ties: smallest flat index), or None."""
    r, c = int(cell[0]), int(cell[1])
    h, w = mask.shape
    if 0 <= r < h and 0 <= c < w and mask[r, c]:
        return r, c
    flat = np.flatnonzero(mask)
    if flat.size == 0:
        return None
    rows, cols = np.divmod(flat, w)
    # integer arithmetic keeps the tie-break exact; argmin returns the first, the smallest flat index
    i = int(np.argmin((rows - r) ** 2 + (cols - c) ** 2))
    return int(rows[i]), int(cols[i])



def crop_box(a: np.ndarray, box):
    """A mostly empty array as (shape, offset, window): only ``box`` (r0, r1, c0, c1 inclusive, of its
    last two axes, or None for nothing) holds non-zero cells. For saving a robot's 1280 x 1280 map,
    which is mostly unobserved, compactly."""
    if box is None:
        return a.shape, (0, 0), a[..., :0, :0].copy()
    r0, r1, c0, c1 = box
    return a.shape, (int(r0), int(c0)), a[..., r0:r1 + 1, c0:c1 + 1].copy()


def uncrop(cropped, dtype) -> np.ndarray:
    """The array ``crop_box`` saved."""
    shape, (r0, c0), window = cropped
    a = np.zeros(shape, dtype=dtype)
    a[..., r0:r0 + window.shape[-2], c0:c0 + window.shape[-1]] = window
    return a


def sparse_cells(a: np.ndarray, box):
    """A sparse array (..., H, W) as (shape, rows, cols, values): the cells within ``box`` (r0, r1, c0, c1
    inclusive, or None for none) that are non-zero in any plane, and their values (..., n). For saving
    a robot's sub-cell hits, which are non-zero only where a beam ended: a few per cent of its map's
    window, so this is several times smaller than ``crop_box`` and copies no float window."""
    if box is None:
        rows = cols = np.zeros(0, dtype=np.int32)
    else:
        r0, r1, c0, c1 = box
        win = a[..., r0:r1 + 1, c0:c1 + 1]
        nz = (win != 0).reshape(-1, *win.shape[-2:]).any(axis=0)
        rows, cols = np.nonzero(nz)
        rows, cols = (rows + r0).astype(np.int32), (cols + c0).astype(np.int32)
    return a.shape, rows, cols, a[..., rows, cols].copy()


def unsparse_cells(saved, dtype) -> np.ndarray:
    """The array ``sparse_cells`` saved."""
    shape, rows, cols, values = saved
    a = np.zeros(shape, dtype=dtype)
    a[..., rows, cols] = values
    return a
