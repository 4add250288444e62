"""The relay graph: where robots can stand, and which of those places a radio hop links.

Nodes are one reachable cell per ``stride`` x ``stride`` block (``sample_positions``), so the graph stays
coarse while no reachable strip narrower than the stride is skipped. Two nodes are linked when a radio
hop joins them (``linked``: the disk through walls, as the default radio, or a line-of-sight test). A
chain source -> p1 -> ... -> pk is a path in this graph whose first hop links the source; the fewest hops
to every node is a breadth-first search (``hop_levels``, ``RelayGraph.hops_from``). The reach bound
(world/reach_bound.py) runs that search on the true map; central's relay-tree policy
(mapcore/relay_tree.py) on the merged map. Beyond the thesis: Algorithms 6 and 7 put relays only on
frontier points or at a spacing of r along a path (docs/algorithms.md, "The relay-tree policy").
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from mapcore.grid import FREE, GridMeta

Linked = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (P, 2) endpoints a, b -> (P,) bools


def sample_positions(reachable: np.ndarray, meta: GridMeta, stride_m: float) -> np.ndarray:
    """One reachable cell per stride x stride block (the one nearest the block centre): (K, 2) rows, cols."""
    k = max(1, int(round(stride_m / meta.resolution)))
    rr, cc = np.nonzero(reachable)
    if rr.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    br, bc = rr // k, cc // k
    # A lattice alone would skip reachable strips narrower than the stride; per-block picks cannot.
    d = (rr - (br * k + (k - 1) / 2)) ** 2 + (cc - (bc * k + (k - 1) / 2)) ** 2
    block = br * (reachable.shape[1] // k + 1) + bc
    order = np.lexsort((d, block))
    first = np.ones(order.size, dtype=bool)
    first[1:] = block[order][1:] != block[order][:-1]
    pick = order[first]
    return np.stack([rr[pick], cc[pick]], axis=1)


def cell_centres(cells: np.ndarray, meta: GridMeta) -> np.ndarray:
    """World coordinates of the centres of ``cells`` ((K, 2) rows, cols)."""
    cells = np.asarray(cells).reshape(-1, 2)
    return np.column_stack([meta.origin_x + (cells[:, 1] + 0.5) * meta.resolution,
                            meta.origin_y + (cells[:, 0] + 0.5) * meta.resolution])


def disk(range_m: float) -> Linked:
    """The default radio: every pair within ``range_m``, through walls."""
    r2 = float(range_m) ** 2

    def linked(a, b):
        return ((np.asarray(a) - np.asarray(b)) ** 2).sum(axis=1) <= r2
    return linked


def line_of_sight(grid: np.ndarray, meta: GridMeta, range_m: float) -> Linked:
    """Within ``range_m`` and no cell on the segment other than FREE: the radio with ``occlusion`` on, on a
    map that may be incomplete (an unknown cell may hide a wall, so it blocks)."""
    within = disk(range_m)
    clear = np.asarray(grid) == FREE
    h, w = clear.shape

    def linked(a, b):
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        ok = within(a, b)
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            return ok
        n = int(np.ceil(np.sqrt(((a[idx] - b[idx]) ** 2).sum(axis=1)).max() / (0.5 * meta.resolution))) + 1
        s = np.linspace(0.0, 1.0, n)
        px = a[idx, 0, None] + (b[idx, 0] - a[idx, 0])[:, None] * s[None]
        py = a[idx, 1, None] + (b[idx, 1] - a[idx, 1])[:, None] * s[None]
        cc = np.clip(np.floor((px - meta.origin_x) / meta.resolution).astype(np.int64), 0, w - 1)
        rr = np.clip(np.floor((py - meta.origin_y) / meta.resolution).astype(np.int64), 0, h - 1)
        ok[idx] = clear[rr, cc].all(axis=1)
        return ok
    return linked


def _pairs(tree: cKDTree, xy: np.ndarray, among: np.ndarray, range_m: float):
    """Every (a, b) with a in ``among`` and b within ``range_m`` of it, as two index arrays."""
    lists = tree.query_ball_point(xy[among], range_m)
    a = np.repeat(among, [len(p) for p in lists])
    b = np.fromiter((j for p in lists for j in p), dtype=np.int64, count=len(a))
    return a, b


def _linked_chunked(linked: Linked, xy: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    good = np.zeros(len(a), dtype=bool)
    for i in range(0, len(a), 200_000):  # bounded memory for the wall tests
        good[i:i + 200_000] = linked(xy[a[i:i + 200_000]], xy[b[i:i + 200_000]])
    return good


def hop_levels(xy: np.ndarray, source_xy, range_m: float, linked: Linked, max_hops: int) -> np.ndarray:
    """For each point of ``xy``, the fewest chain hops from ``source_xy`` (each hop within ``range_m``
    and ``linked``), or 0 if more than ``max_hops`` are needed or none reaches it."""
    level = np.zeros(len(xy), dtype=np.int32)
    if len(xy) == 0 or max_hops < 1:
        return level
    tree = cKDTree(xy)
    src = np.asarray(source_xy, dtype=np.float64)
    near = np.asarray(tree.query_ball_point(src, range_m), dtype=np.int64)
    ok = near[linked(np.repeat(src[None], len(near), axis=0), xy[near])] if len(near) else near
    level[ok] = 1
    frontier = ok
    for hop in range(2, max_hops + 1):
        if len(frontier) == 0:
            break
        a, b = _pairs(tree, xy, frontier, range_m)
        fresh = level[b] == 0
        a, b = a[fresh], b[fresh]
        new = np.unique(b[_linked_chunked(linked, xy, a, b)])
        level[new] = hop
        frontier = new
    return level


@dataclass
class Hops:
    """A breadth-first search over the relay graph: ``hops[i]`` the fewest hops from the seeds to node i
    (-1: not reached), ``parent[i]`` the node before it on one such chain (-1: a seed, or hop 1 from the
    source)."""

    hops: np.ndarray
    parent: np.ndarray

    def chain(self, node: int) -> list[int]:
        """The nodes of the chain to ``node``, ``node`` first, toward the seeds (the seed left out)."""
        out = []
        while node >= 0 and self.hops[node] > 0:
            out.append(int(node))
            node = int(self.parent[node])
        return out


def _adjacency(tree: cKDTree, xy: np.ndarray, source, range_m: float, linked: Linked, chunk: int = 512):
    """The links as a symmetric CSR matrix over the nodes and the source (node ``len(xy)``), with each row's
    neighbours in ascending order, and the nodes the source links (sorted).

    Built a block of rows at a time, so only the matrix itself is ever held whole: on the campus's merged
    map (33 000 nodes, 21.8 million links) building it from every pair at once peaked at 1.26 GiB. Each
    pair is tested once per direction as ``linked(lower node, higher node)``, the order a pair list would
    test it in."""
    n = len(xy)
    near = np.asarray(tree.query_ball_point(source, range_m), dtype=np.int64)
    if near.size:
        near = near[linked(np.repeat(source[None], len(near), axis=0), xy[near])]
    near = np.sort(near)
    hears_source = np.zeros(n, dtype=bool)
    hears_source[near] = True
    blocks, counts = [], np.zeros(n + 1, dtype=np.int64)
    for s in range(0, n, chunk):
        e = min(s + chunk, n)
        found = cKDTree(xy[s:e]).sparse_distance_matrix(tree, range_m, output_type="ndarray")
        i = found["i"].astype(np.int64) + s
        j = found["j"].astype(np.int64)
        del found
        other = i != j
        i, j = i[other], j[other]
        lo, hi = np.minimum(i, j), np.maximum(i, j)
        ok = _linked_chunked(linked, xy, lo, hi)
        i, j = i[ok], j[ok]
        mine = np.flatnonzero(hears_source[s:e]) + s  # the source, node n, ends their rows
        i = np.concatenate([i, mine])
        j = np.concatenate([j, np.full(len(mine), n, dtype=np.int64)])
        order = np.lexsort((j, i))
        blocks.append(j[order].astype(np.int32))
        counts[s:e] = np.bincount(i - s, minlength=e - s)
    counts[n] = len(near)
    blocks.append(near.astype(np.int32))
    indptr = np.zeros(n + 2, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    indices = np.concatenate(blocks)
    del blocks
    # weights of 1 stored as float64, the dtype the search works in: it then copies nothing per search
    return csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n + 1, n + 1)), near


class RelayGraph:
    """Nodes where a robot can stand (world coordinates ``xy``) and the radio links between them; node
    ``len(xy)`` is the source."""

    def __init__(self, xy: np.ndarray, source_xy, range_m: float, linked: Linked):
        self.xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        self.source = np.asarray(source_xy, dtype=np.float64)
        self.range_m = float(range_m)
        n = len(self.xy)
        if n:
            self.adjacency, self.source_links = _adjacency(cKDTree(self.xy), self.xy, self.source, self.range_m,
                                                           linked)
        else:
            self.adjacency = csr_matrix((1, 1))
            self.source_links = np.zeros(0, dtype=np.int64)

    def __len__(self) -> int:
        return len(self.xy)

    def hops_from(self, seeds=()) -> Hops:
        """Fewest hops to every node from the source (hop 1: the nodes the source links) and from the
        ``seeds``, nodes already held (hop 0): the chain a new branch of a relay tree needs."""
        n = len(self.xy)
        start = np.asarray(sorted({n, *(int(s) for s in seeds)}), dtype=np.int64)
        # the adjacency is symmetric: as directed it is searched as it is, without a transposed copy
        # every weight is 1: a weighted search is the hop count, without the copy of the weights that
        # unweighted=True makes (174 MB on the campus)
        dist, pred, _ = dijkstra(self.adjacency, directed=True, indices=start,
                                 return_predecessors=True, min_only=True)
        hops = np.where(np.isfinite(dist[:n]), dist[:n], -1).astype(np.int64)
        parent = pred[:n].astype(np.int64)
        parent[(parent == n) | (parent < 0)] = -1
        return Hops(hops, parent)
