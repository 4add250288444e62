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

from mapcore.grid import FREE, UNKNOWN, nearest_true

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
_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)


# ----------------------------------------------------------------------------------------------------
# Shared small helpers
# ----------------------------------------------------------------------------------------------------

def _dilate8(mask: np.ndarray) -> np.ndarray:
    """Cells that are in ``mask`` or 8-adjacent to it (the grid border is not padded with True)."""
    mask = np.ascontiguousarray(mask)
    return cv2.dilate(mask.view(np.uint8), _K3, borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)


def frontier_mask(grid: np.ndarray, free: np.ndarray | None = None) -> np.ndarray:
    """Bool grid of frontier cells: UNKNOWN with at least one FREE 4-neighbour."""
    if free is None:
        free = np.asarray(grid) == FREE
    near_free = cv2.dilate(np.ascontiguousarray(free).view(np.uint8), _CROSS,
                           borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return (np.asarray(grid) == UNKNOWN) & near_free.view(bool)


# ----------------------------------------------------------------------------------------------------
# Literal transcription (test oracle)
# ----------------------------------------------------------------------------------------------------

def extract_reference(grid: np.ndarray, source_cell, min_size: int) -> list[Frontier]:
    """Thesis Algorithm 5 (Frontier Points Search Algorithm), transcribed literally in pure Python.

    Cells are (row, col) tuples; MapQueue and FrontierQueue are explicit FIFO queues and MapOpen,
    MapClosed, FrontierOpen, FrontierClosed are flag arrays, as in the thesis. It is written for
    obviousness, not speed: it is the oracle that :func:`extract` is tested against.
    """
    grid = np.asarray(grid)
    h, w = grid.shape
    start = nearest_true(grid == FREE, source_cell)
    if start is None:
        return []
    value = grid.tolist()
    map_open = np.zeros((h, w), bool)
    map_closed = np.zeros((h, w), bool)
    frontier_open = np.zeros((h, w), bool)
    frontier_closed = np.zeros((h, w), bool)

    def neighbours(cell, offsets):
        r, c = cell
        for dr, dc in offsets:
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w:
                yield rr, cc

    def is_free(cell) -> bool:
        return value[cell[0]][cell[1]] == FREE

    def is_frontier_point(cell) -> bool:
        return value[cell[0]][cell[1]] == UNKNOWN and any(is_free(n) for n in neighbours(cell, _N4))

    def has_open_space_neighbour(cell) -> bool:
        return any(is_free(n) for n in neighbours(cell, _N8))

    found: list[list[tuple[int, int]]] = []
    map_queue = deque()
    map_queue.append(start)
    map_open[start] = True
    while map_queue:
        current_m = map_queue.popleft()
        if map_closed[current_m]:
            continue
        if is_frontier_point(current_m):
            frontier_queue = deque()
            new_frontier: list[tuple[int, int]] = []
            frontier_queue.append(current_m)
            frontier_open[current_m] = True
            while frontier_queue:
                current_f = frontier_queue.popleft()
                if map_closed[current_f] or frontier_closed[current_f]:
                    continue
                if is_frontier_point(current_f):
                    new_frontier.append(current_f)
                    for neighbour_f in neighbours(current_f, _N8):
                        if not (frontier_open[neighbour_f] or frontier_closed[neighbour_f]
                                or map_closed[neighbour_f]):
                            frontier_queue.append(neighbour_f)
                            frontier_open[neighbour_f] = True
                frontier_closed[current_f] = True
            if new_frontier and len(new_frontier) >= min_size:
                found.append(new_frontier)
        # Only FREE cells expand: the search stays in known open space and its one-cell rim, so it
        # reaches the frontier cells bordering that space but never crosses walls or unknown cells.
        if is_free(current_m):
            for neighbour_m in neighbours(current_m, _N8):
                if (not (map_open[neighbour_m] or map_closed[neighbour_m])
                        and has_open_space_neighbour(neighbour_m)):
                    map_queue.append(neighbour_m)
                    map_open[neighbour_m] = True
        map_closed[current_m] = True

    out = []
    for frontier in found:
        cells = sorted(frontier, key=lambda rc: rc[0] * w + rc[1])
        k = len(cells)
        mr = sum(r for r, _ in cells) / k
        mc = sum(c for _, c in cells) / k
        best = None
        for r, c in cells:  # in flat order, so strict < keeps the smallest flat index on ties
            dr, dc = r - mr, c - mc
            d2 = dr * dr + dc * dc  # plain products, as in extract, so both round identically
            if best is None or d2 < best[0]:
                best = (d2, r, c)
        first = cells[0][0] * w + cells[0][1]
        out.append((k, first, Frontier(np.array(cells, dtype=np.int64).reshape(k, 2), k,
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
    w = grid.shape[1]
    free = grid == FREE
    start = nearest_true(free, source_cell)
    if start is None:
        return []

    # R: the free component holding the start (8-connected). Labelling all free space with a parallel
    # block-based labeller is faster than a scanline flood fill from the start.
    _, free_lab = cv2.connectedComponentsWithAlgorithm(free.view(np.uint8), 8, cv2.CV_32S,
                                                       cv2.CCL_SPAGHETTI)
    reach = cv2.compare(free_lab, int(free_lab[start]), cv2.CMP_EQ)
    rim = cv2.dilate(reach, _K3, borderType=cv2.BORDER_CONSTANT, borderValue=0)

    fmask = frontier_mask(grid, free)
    nlab, labels = cv2.connectedComponentsWithAlgorithm(fmask.view(np.uint8), 8, cv2.CV_32S,
                                                        cv2.CCL_SPAGHETTI)
    if nlab <= 1:
        return []
    # From here on only the (few) frontier cells are touched, never the whole grid.
    flat = np.flatnonzero(fmask)                      # ascending flat index
    lab = labels.ravel()[flat]
    touched = np.zeros(nlab, bool)
    touched[lab[rim.ravel()[flat] != 0]] = True
    size_all = np.bincount(lab, minlength=nlab)
    keep_lab = touched & (size_all >= max(1, min_size))
    if not keep_lab.any():
        return []
    sel = keep_lab[lab]
    flat = flat[sel]
    lab = lab[sel]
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
