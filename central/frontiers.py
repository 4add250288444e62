"""Frontier extraction on the merged map (thesis Algorithm 5, "Frontier Points Search Algorithm").

Definitions used by both implementations (the thesis leaves them implicit):

- A *frontier cell* is an UNKNOWN cell with at least one FREE 4-neighbour.
- Both breadth-first searches step to the 8 neighbours of a cell.
- The outer search starts at ``source_cell``, or at the FREE cell nearest to it (Euclidean distance in
  cells, ties broken by the smallest flat index ``row * W + col``) when the source is not FREE. It only
  expands FREE cells, so it covers the FREE cells 8-connected to the start and their one-cell rim; it
  never walks through walls or unknown space.
- A frontier is the set of frontier cells collected by one inner search. Frontiers with fewer than
  ``min_size`` cells are dropped (an empty collection is never a frontier, even with ``min_size <= 0``).
- Cell values other than FREE (0) and UNKNOWN (-1) count as obstacles.

Output: frontiers sorted by size, largest first; ties by the smallest flat index among the frontier's
cells. Each frontier's ``cells`` are sorted by flat index. ``mean`` is the spatial average (the thesis'
OptimalFrontierPoint) and ``point`` is the frontier cell nearest that average (ties: smallest flat index).

``extract_reference`` is the literal transcription (test oracle); ``extract`` is the vectorised version
that returns exactly the same frontiers; ``select_points`` applies the MISSION change (the point sent
must be a reachable frontier cell).
"""
from __future__ import annotations

import dataclasses
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from protocol.grid import FREE, UNKNOWN

__all__ = ["Frontier", "extract", "extract_reference", "select_points", "frontier_mask"]


@dataclass
class Frontier:
    """One connected frontier of Algorithm 5.

    ``cells`` is a (k, 2) int64 array of (row, col), sorted by flat index; ``size`` = k; ``mean`` is the
    (row, col) average of the cells; ``point`` is the representative frontier cell (row, col).
    """

    cells: np.ndarray
    size: int
    mean: tuple[float, float]
    point: tuple[int, int]


_N8 = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))
_N4 = ((-1, 0), (0, -1), (0, 1), (1, 0))
_K3 = np.ones((3, 3), np.uint8)


# ----------------------------------------------------------------------------------------------------
# Shared small helpers
# ----------------------------------------------------------------------------------------------------

def _nearest_true(mask: np.ndarray, cell) -> tuple[int, int] | None:
    """The True cell of ``mask`` nearest to ``cell`` (Euclidean, ties: smallest flat index), or None."""
    r, c = int(cell[0]), int(cell[1])
    h, w = mask.shape
    if 0 <= r < h and 0 <= c < w and mask[r, c]:
        return r, c
    flat = np.flatnonzero(mask)
    if flat.size == 0:
        return None
    rows, cols = np.divmod(flat, w)
    # Integer arithmetic keeps the tie-break exact; argmin returns the first, i.e. smallest flat index.
    d2 = (rows - r) ** 2 + (cols - c) ** 2
    i = int(np.argmin(d2))
    return int(rows[i]), int(cols[i])


def _dilate8(mask: np.ndarray) -> np.ndarray:
    """Cells that are in ``mask`` or 8-adjacent to it (the grid border is not padded with True)."""
    mask = np.ascontiguousarray(mask)
    return cv2.dilate(mask.view(np.uint8), _K3, borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)


def frontier_mask(grid: np.ndarray) -> np.ndarray:
    """Bool grid of frontier cells: UNKNOWN with at least one FREE 4-neighbour."""
    free = grid == FREE
    near_free = np.zeros_like(free)
    near_free[1:, :] |= free[:-1, :]
    near_free[:-1, :] |= free[1:, :]
    near_free[:, 1:] |= free[:, :-1]
    near_free[:, :-1] |= free[:, 1:]
    return (grid == UNKNOWN) & near_free


# ----------------------------------------------------------------------------------------------------
# Literal transcription (test oracle)
# ----------------------------------------------------------------------------------------------------

def extract_reference(grid: np.ndarray, source_cell, min_size: int) -> list[Frontier]:
    """Thesis Algorithm 5 (Frontier Points Search Algorithm), transcribed literally in pure Python.

    Explicit MapQueue / FrontierQueue and the four flag arrays MapOpen, MapClosed, FrontierOpen,
    FrontierClosed, as in the thesis. Slow; it exists as the oracle for :func:`extract`.
    """
    grid = np.asarray(grid)
    h, w = grid.shape
    start = _nearest_true(grid == FREE, source_cell)
    if start is None:
        return []

    # Work on a padded flat list so neighbour lookups need no bounds checks. The padding cells are
    # marked closed for both searches from the start, which is the same as "not part of the map".
    pw = w + 2
    n = (h + 2) * pw
    OUTSIDE = 1  # a value that is neither FREE nor UNKNOWN
    val = [OUTSIDE] * n
    rows = grid.tolist()
    for r in range(h):
        base = (r + 1) * pw + 1
        val[base:base + w] = rows[r]
    map_open = bytearray(n)
    map_closed = bytearray(n)
    frontier_open = bytearray(n)
    frontier_closed = bytearray(n)
    for i in range(pw):
        map_closed[i] = map_closed[n - pw + i] = 1
        frontier_closed[i] = frontier_closed[n - pw + i] = 1
    for r in range(h + 2):
        for i in (r * pw, r * pw + pw - 1):
            map_closed[i] = frontier_closed[i] = 1
    n8 = [dr * pw + dc for dr, dc in _N8]
    n4 = [dr * pw + dc for dr, dc in _N4]

    def is_frontier_point(i: int) -> bool:
        if val[i] != UNKNOWN:
            return False
        for d in n4:
            if val[i + d] == FREE:
                return True
        return False

    def has_open_space_neighbour(i: int) -> bool:
        for d in n8:
            if val[i + d] == FREE:
                return True
        return False

    found: list[list[int]] = []
    map_queue = deque()
    s = (start[0] + 1) * pw + start[1] + 1
    map_queue.append(s)
    map_open[s] = 1
    while map_queue:
        current_m = map_queue.popleft()
        if map_closed[current_m]:
            continue
        if is_frontier_point(current_m):
            frontier_queue = deque()
            new_frontier: list[int] = []
            frontier_queue.append(current_m)
            frontier_open[current_m] = 1
            while frontier_queue:
                current_f = frontier_queue.popleft()
                if map_closed[current_f] or frontier_closed[current_f]:
                    continue
                if is_frontier_point(current_f):
                    new_frontier.append(current_f)
                    for d in n8:
                        nb = current_f + d
                        if not (frontier_open[nb] or frontier_closed[nb] or map_closed[nb]):
                            frontier_queue.append(nb)
                            frontier_open[nb] = 1
                frontier_closed[current_f] = 1
            if new_frontier and len(new_frontier) >= min_size:
                found.append(new_frontier)
        # Only FREE cells expand: the search stays in known open space and its one-cell rim, so it
        # reaches the frontier cells bordering that space but never crosses walls or unknown cells.
        if val[current_m] == FREE:
            for d in n8:
                nb = current_m + d
                if not (map_open[nb] or map_closed[nb]) and has_open_space_neighbour(nb):
                    map_queue.append(nb)
                    map_open[nb] = 1
        map_closed[current_m] = 1

    out = []
    for padded in found:
        flat = sorted((p // pw - 1) * w + (p % pw - 1) for p in padded)
        cells = [(f // w, f % w) for f in flat]
        k = len(cells)
        mr = sum(r for r, _ in cells) / k
        mc = sum(c for _, c in cells) / k
        best = None
        for r, c in cells:  # in flat order, so strict < keeps the smallest flat index on ties
            dr, dc = r - mr, c - mc
            d2 = dr * dr + dc * dc  # plain products, as in extract, so both round identically
            if best is None or d2 < best[0]:
                best = (d2, r, c)
        out.append((k, flat[0], Frontier(np.array(cells, dtype=np.int64).reshape(k, 2), k,
                                         (mr, mc), (best[1], best[2]))))
    out.sort(key=lambda t: (-t[0], t[1]))
    return [f for _, _, f in out]


# ----------------------------------------------------------------------------------------------------
# Vectorised version
# ----------------------------------------------------------------------------------------------------

def extract(grid: np.ndarray, source_cell, min_size: int) -> list[Frontier]:
    """Thesis Algorithm 5 (Frontier Points Search Algorithm), vectorised; same output as
    :func:`extract_reference`.

    Why it is equivalent: the outer search visits R, the FREE cells 8-connected to the start, plus every
    8-neighbour of R. The first time it meets a frontier cell of some 8-connected component C of
    frontier cells, no cell of C is MapClosed yet, so the inner search collects all of C (also the
    cells of C that border only an unreachable free island). Later meetings with C add nothing. So the
    frontiers are exactly the components C that intersect the 8-dilation of R.
    """
    grid = np.asarray(grid)
    h, w = grid.shape
    free = grid == FREE
    start = _nearest_true(free, source_cell)
    if start is None:
        return []

    # R: flood fill the free space from the start (8-connected). floodFill wants a mask 2 px larger.
    fill = free.astype(np.uint8)
    ff_mask = np.zeros((h + 2, w + 2), np.uint8)
    cv2.floodFill(fill, ff_mask, (start[1], start[0]), 2, 0, 0, flags=8 | cv2.FLOODFILL_FIXED_RANGE)
    reach = fill == 2
    rim = _dilate8(reach)

    fmask = frontier_mask(grid)
    nlab, labels = cv2.connectedComponents(fmask.view(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    if nlab <= 1:
        return []
    touched = np.zeros(nlab, bool)
    touched[labels[rim & fmask]] = True
    touched[0] = False
    size_all = np.bincount(labels.ravel(), minlength=nlab)
    keep_lab = touched & (size_all >= max(1, min_size))
    if not keep_lab.any():
        return []

    keep = keep_lab[labels]
    flat = np.flatnonzero(keep)                       # ascending flat index
    lab = labels.ravel()[flat]
    order = np.argsort(lab, kind="stable")            # group by label, flat order kept inside a group
    flat = flat[order]
    lab = lab[order]
    starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    sizes = np.diff(np.r_[starts, lab.size])
    rows, cols = np.divmod(flat, w)

    # Means: sums of integers are exact in float64, so these match the reference bit for bit.
    group = np.repeat(np.arange(starts.size), sizes)
    mr = np.add.reduceat(rows.astype(np.float64), starts) / sizes
    mc = np.add.reduceat(cols.astype(np.float64), starts) / sizes
    dr = rows - mr[group]
    dc = cols - mc[group]
    d2 = dr * dr + dc * dc
    dmin = np.minimum.reduceat(d2, starts)
    # First cell (smallest flat index) in each group that attains the minimum distance.
    hit = np.flatnonzero(d2 == dmin[group])
    first_hit = hit[np.r_[True, group[hit][1:] != group[hit][:-1]]]

    min_flat = flat[starts]
    rank = np.lexsort((min_flat, -sizes))
    cells_all = np.stack([rows, cols], axis=1)
    out = []
    for g in rank:
        a, k = starts[g], sizes[g]
        p = first_hit[g]
        out.append(Frontier(cells_all[a:a + k], int(k), (float(mr[g]), float(mc[g])),
                            (int(rows[p]), int(cols[p]))))
    return out


# ----------------------------------------------------------------------------------------------------
# MISSION change: the representative point must be reachable
# ----------------------------------------------------------------------------------------------------

def select_points(frontiers: list[Frontier], traversable: np.ndarray) -> list[Frontier]:
    """Reachable representative points (the MISSION change to thesis Algorithm 5's
    OptimalFrontierPoint).

    The average of a curved frontier often falls inside a wall or unknown space, so the point sent is
    re-picked as the frontier cell nearest ``mean`` among the cells that are 8-adjacent to a
    ``traversable`` cell (ties: smallest flat index). Frontiers with no such cell are dropped. The
    input list and its frontiers are not modified; order is kept.
    """
    traversable = np.asarray(traversable, dtype=bool)
    near = _dilate8(np.ascontiguousarray(traversable))
    w = traversable.shape[1]
    out = []
    for f in frontiers:
        rows, cols = f.cells[:, 0], f.cells[:, 1]
        ok = near[rows, cols]
        if not ok.any():
            continue
        rows, cols = rows[ok], cols[ok]
        dr = rows - f.mean[0]
        dc = cols - f.mean[1]
        d2 = dr * dr + dc * dc
        flat = rows * w + cols
        i = np.lexsort((flat, d2))[0]
        out.append(dataclasses.replace(f, point=(int(rows[i]), int(cols[i]))))
    return out
