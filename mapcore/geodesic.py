"""Geodesic distances: shortest 8-connected collision-free paths over a grid of passable cells.

Used by central to check that frontier points are reachable (MISSION change to Algorithm 5) and by the
backup choice (thesis Algorithm 7), which needs each frontier point's shortest collision-free path to
the source and relay poses placed along it; by the world to place the robots' start poses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from mapcore.grid import GridMeta, cell_to_world, nearest_true

__all__ = ["DistanceField", "distance_field", "coarse_path"]


@dataclass
class DistanceField:
    """Shortest-path distances (metres) from ``source`` over a passable grid.

    ``dist[row, col]`` is inf where unreachable. ``source`` is the seed actually used (the passable
    cell nearest the requested source), or None if nothing is passable. ``pred`` holds, for each cell,
    the flat index of the previous cell on its shortest path (-1 at the source and where unreachable).
    """

    dist: np.ndarray
    pred: np.ndarray
    source: tuple[int, int] | None

    def path_to_source(self, cell) -> list[tuple[int, int]]:
        """Cells from ``cell`` to the source, both included; [] if ``cell`` is unreachable."""
        r, c = int(cell[0]), int(cell[1])
        h, w = self.dist.shape
        if not (0 <= r < h and 0 <= c < w) or not np.isfinite(self.dist[r, c]):
            return []
        path = [(r, c)]
        i = r * w + c
        pred = self.pred.ravel()
        while pred[i] >= 0:
            i = int(pred[i])
            path.append(divmod(i, w))
        return path


def _grid_graph(passable: np.ndarray, resolution: float, corner_cutting: bool):
    """The 8-connected graph of ``passable`` cells: (csr graph, node id per cell or -1, flat cell per node)."""
    h, w = passable.shape
    n_cells = h * w
    # Compact node ids for passable cells only, so the graph stays small on mostly-blocked maps.
    node_of = np.full(n_cells, -1, dtype=np.int64)
    cells = np.flatnonzero(passable.ravel())
    node_of[cells] = np.arange(cells.size)
    node_grid = node_of.reshape(h, w)

    res = float(resolution)
    src, dst, wt = [], [], []
    # Half of the 8 directions; each edge is then added both ways.
    for dr, dc, cost in ((0, 1, res), (1, 0, res), (1, 1, res * math.sqrt(2)), (1, -1, res * math.sqrt(2))):
        r0, r1 = 0, h - dr
        c0, c1 = max(0, -dc), w - max(0, dc)
        a = passable[r0:r1, c0:c1]
        b = passable[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        ok = a & b
        if dr and dc and not corner_cutting:
            ok &= passable[r0 + dr:r1 + dr, c0:c1] & passable[r0:r1, c0 + dc:c1 + dc]
        na = node_grid[r0:r1, c0:c1][ok]
        nb = node_grid[r0 + dr:r1 + dr, c0 + dc:c1 + dc][ok]
        src += [na, nb]
        dst += [nb, na]
        wt.append(np.full(2 * na.size, cost))
    src = np.concatenate(src)
    dst = np.concatenate(dst)
    wt = np.concatenate(wt)
    graph = csr_matrix((wt, (src, dst)), shape=(cells.size, cells.size))

    return graph, node_grid, cells


def distances_from(passable: np.ndarray, cells, resolution: float) -> np.ndarray:
    """(K, H, W): the shortest collision-free drive from each of ``cells`` (rows, cols) to every cell, as
    ``distance_field`` measures it (inf where it cannot drive; from the nearest passable cell when a
    start cell is not passable)."""
    passable = np.asarray(passable, dtype=bool)
    h, w = passable.shape
    out = np.full((len(cells), h, w), np.inf)
    graph, node_grid, flat = _grid_graph(passable, resolution, False)
    starts, rows = [], []
    for k, cell in enumerate(cells):
        seed = nearest_true(passable, tuple(int(v) for v in cell))
        if seed is not None:
            starts.append(int(node_grid[seed]))
            rows.append(k)
    if starts:
        d = dijkstra(graph, directed=True, indices=starts)
        for k, row in zip(rows, d):
            out[k].ravel()[flat] = row
    return out


def coarse_distances_at(passable: np.ndarray, cells, resolution: float, at: np.ndarray,
                        block: int = 2) -> np.ndarray:
    """(K, M): about the shortest drive from each of ``cells`` to each of the M cells of ``at`` ((M, 2)
    rows, cols), searched on ``block`` x ``block`` blocks (a block is passable when any of its cells is),
    for a large map's many starts: 2 x 2 blocks search a quarter of the nodes. Within a block and a
    diagonal step of the exact drive (blocks 2 cells wide cannot bridge the robot-diameter gap between
    two passable regions); inf where it cannot drive, from the nearest passable cell when a start cell is
    not passable. Starts in the same block share one search."""
    passable = np.asarray(passable, dtype=bool)
    at = np.asarray(at, dtype=np.int64).reshape(-1, 2)
    h, w = passable.shape
    hb, wb = -(-h // block), -(-w // block)
    padded = np.zeros((hb * block, wb * block), dtype=bool)
    padded[:h, :w] = passable
    coarse = padded.reshape(hb, block, wb, block).any(axis=(1, 3))
    out = np.full((len(cells), len(at)), np.inf)
    graph, node_grid, _ = _grid_graph(coarse, resolution * block, False)
    seeds: dict[int, list[int]] = {}
    for k, cell in enumerate(cells):
        seed = nearest_true(passable, tuple(int(v) for v in cell))
        if seed is not None:
            seeds.setdefault(int(node_grid[seed[0] // block, seed[1] // block]), []).append(k)
    if seeds and len(at):
        node = node_grid[at[:, 0] // block, at[:, 1] // block]
        ok = np.flatnonzero(node >= 0)
        d = dijkstra(graph, directed=True, indices=list(seeds))
        for row, ks in zip(d, seeds.values()):
            out[np.ix_(ks, ok)] = row[node[ok]]
    return out


def distance_field(passable: np.ndarray, source_cell, resolution: float, *,
                   corner_cutting: bool = False) -> DistanceField:
    """8-connected Dijkstra from ``source_cell`` over ``passable`` (straight step = resolution,
    diagonal step = sqrt(2) * resolution), for the shortest collision-free paths of thesis Algorithm 7.

    A diagonal step needs both cells it squeezes between to be passable unless ``corner_cutting`` is
    True, so a path never slips through the corner where two blocked cells touch. If the source is not
    passable the search is seeded from the nearest passable cell.
    """
    passable = np.asarray(passable, dtype=bool)
    h, w = passable.shape
    n_cells = h * w
    dist = np.full((h, w), np.inf)
    pred = np.full((h, w), -1, dtype=np.int64)
    seed = nearest_true(passable, source_cell)
    if seed is None:
        return DistanceField(dist, pred, None)

    graph, node_grid, cells = _grid_graph(passable, resolution, corner_cutting)
    d, p = dijkstra(graph, directed=True, indices=int(node_grid[seed]), return_predecessors=True)
    dist.ravel()[cells] = d
    reached = p >= 0
    pflat = np.full(cells.size, -1, dtype=np.int64)
    pflat[reached] = cells[p[reached]]
    pred.ravel()[cells] = pflat
    return DistanceField(dist, pred, seed)


def coarse_path(cells, meta: GridMeta, spacing_m: float = 0.5) -> list[tuple[float, float]]:
    """World waypoints (cell centres) along a cell path, about every ``spacing_m`` metres of path
    length; the first and last cells are always included. Used to place relay poses (Algorithm 7)."""
    cells = np.asarray(cells, dtype=float).reshape(-1, 2)
    if cells.shape[0] == 0:
        return []
    xs, ys = cell_to_world(meta, cells[:, 0], cells[:, 1])
    xs, ys = np.atleast_1d(xs), np.atleast_1d(ys)
    steps = np.hypot(np.diff(xs), np.diff(ys))
    along = np.r_[0.0, np.cumsum(steps)]
    keep = [0]
    for i in range(1, len(along) - 1):
        if along[i] - along[keep[-1]] >= spacing_m - 1e-9:
            keep.append(i)
    last = len(along) - 1
    if last != keep[-1]:
        keep.append(last)
    return [(float(xs[i]), float(ys[i])) for i in keep]
