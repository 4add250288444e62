"""Viewpoints: places a robot can stand from which its lidar sees unknown cells (the relay-tree policy).

Thesis Algorithm 5 gives one point per frontier and Algorithms 6 and 7 send a robot there. A frontier is
seen from anywhere within lidar range and line of sight, so a robot that cannot be chained to the
frontier's own point may still be chained to a place that sees it. For each candidate position (a relay
graph node, mapcore/relay_graph.py) this casts the lidar's rays over the merged map: a ray crosses FREE
cells, stops at an OCCUPIED one, and the first UNKNOWN cell it meets within range is a cell that standing
there would reveal (the next-best-view gain of frontier exploration: Yamauchi 1997, Gonzalez-Banos and
Latombe 2002). A viewpoint's score weighs what it would reveal against the travel to it (``score``).
"""
from __future__ import annotations

import math

import numpy as np

from mapcore.grid import OCCUPIED, UNKNOWN, GridMeta

GAIN_CELLS_PER_M = 4.0  # a viewpoint one metre further away must reveal this many more cells


def visible_unknown(grid: np.ndarray, meta: GridMeta, cells: np.ndarray, range_m: float,
                    n_beams: int = 180, targets: np.ndarray | None = None) -> list[np.ndarray]:
    """For each of ``cells`` ((K, 2) rows, cols), the flat indices of the UNKNOWN cells a lidar there sees
    first along its rays (at most one per ray, within ``range_m``). ``targets``: a boolean mask; only
    unknown cells on it count (central leaves out cells found unobservable)."""
    grid = np.asarray(grid)
    h, w = grid.shape
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    out: list[np.ndarray] = []
    if len(cells) == 0:
        return out
    step = 0.5  # cells
    n_steps = int(math.ceil(range_m / meta.resolution / step)) + 1
    t = np.arange(1, n_steps) * step
    ang = np.arange(n_beams) * (2 * math.pi / n_beams)
    dr = np.sin(ang)[:, None] * t[None, :]
    dc = np.cos(ang)[:, None] * t[None, :]
    unknown = grid == UNKNOWN
    if targets is not None:
        wanted = unknown & np.asarray(targets, dtype=bool)
    else:
        wanted = unknown
    chunk = max(1, 2_000_000 // (n_beams * len(t)))
    for i in range(0, len(cells), chunk):
        p = cells[i:i + chunk]
        fr = np.floor(p[:, 0, None, None] + 0.5 + dr[None]).astype(np.int64)
        fc = np.floor(p[:, 1, None, None] + 0.5 + dc[None]).astype(np.int64)
        inside = (fr >= 0) & (fr < h) & (fc >= 0) & (fc < w)
        fr, fc = np.clip(fr, 0, h - 1), np.clip(fc, 0, w - 1)
        v = grid[fr, fc]
        stop = (v == OCCUPIED) | (v == UNKNOWN) | ~inside
        first = np.argmax(stop, axis=2)  # the first sample that is not FREE (0 if none: checked below)
        kk = np.arange(len(p))[:, None]
        bb = np.arange(n_beams)[None, :]
        rr, cc = fr[kk, bb, first], fc[kk, bb, first]
        hit = stop[kk, bb, first] & inside[kk, bb, first] & wanted[rr, cc]
        flat = rr * w + cc
        for k in range(len(p)):
            out.append(np.unique(flat[k][hit[k]]))
    return out


def score(new_cells: int, travel_m: float, cells_per_m: float = GAIN_CELLS_PER_M) -> float:
    """A viewpoint's worth: the unknown cells it would reveal that no other chosen viewpoint does, less
    ``cells_per_m`` for each metre of the shortest drive to it."""
    return float(new_cells) - cells_per_m * float(travel_m)
