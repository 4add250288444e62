"""Rigid registration of 2-D point sets: the least-squares transform of matched points (Kabsch) and a
trimmed point-to-point ICP.

Transforms are poses ``T = (x, y, theta)`` acting as ``p' = R(theta) p + (x, y)`` (mapcore.poses).
Used by central's feature merging to refine and verify map-to-map placements.
"""
from __future__ import annotations

import math

import numpy as np

from mapcore.poses import compose, invert

from scipy import ndimage

__all__ = ["GridNN", "transform_points", "kabsch", "icp"]


def transform_points(T, pts: np.ndarray) -> np.ndarray:
    """``pts`` (N, 2) moved by T."""
    c, s = math.cos(T[2]), math.sin(T[2])
    return np.column_stack((c * pts[:, 0] - s * pts[:, 1] + T[0], s * pts[:, 0] + c * pts[:, 1] + T[1]))


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[float, float, float]:
    """Rigid (x, y, theta) minimising sum |R src + t - dst|^2 over matched rows."""
    n = len(src)
    ms, md = src.sum(0) / n, dst.sum(0) / n
    # H = sum (src - ms)^T (dst - md), without the centred copies: this runs once per ICP iteration.
    H = src.T @ dst - n * np.outer(ms, md)
    th = math.atan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1])
    c, s = math.cos(th), math.sin(th)
    return (md[0] - (c * ms[0] - s * ms[1]), md[1] - (s * ms[0] + c * ms[1]), th)


class GridNN:
    """Nearest neighbour of 2-D points among fixed points ``pts`` by table look-up: ``pts`` are put on a
    lattice of cell ``res`` (padded by ``reach`` metres) and the exact Euclidean distance transform
    (``scipy.ndimage.distance_transform_edt`` with indices) gives every cell its nearest occupied cell.
    A query is then one gather per point, against a k-d tree's log-time descent per point: ICP on map
    walls queries the same target a few hundred times, and this is what it spends its time on.

    Approximate: the neighbour returned is the nearest to the query's cell, not to the point itself, so
    it may be up to one cell diagonal farther than the true nearest; the distance returned is the exact
    one to that neighbour. Queries farther than ``reach`` outside the points' box find none.
    ``query`` has cKDTree's contract for k=1: (distances, indices), inf and len(pts) where none is
    within ``distance_upper_bound``."""

    def __init__(self, pts: np.ndarray, res: float, reach: float):
        self.pts = np.asarray(pts, np.float64)
        self.n = len(self.pts)
        self.res = float(res)
        pad = int(math.ceil(reach / res)) + 1
        lo = self.pts.min(0) if self.n else np.zeros(2)
        # Half a cell off, so that points on a lattice of the same cell (a map's cell centres) fall at
        # cell centres, not on the cell boundaries where rounding would split them.
        self.origin = lo - (pad + 0.5) * res
        cell = np.floor((self.pts - self.origin) / res).astype(np.int64)
        shape = (int(cell[:, 1].max()) + pad + 1, int(cell[:, 0].max()) + pad + 1) if self.n else (1, 1)
        owner = np.full(shape, -1, np.int64)
        owner[cell[:, 1], cell[:, 0]] = np.arange(self.n)          # a cell keeps one of its points
        if self.n:
            _, (ir, ic) = ndimage.distance_transform_edt(owner < 0, return_indices=True)
            self.nearest = owner[ir, ic]
        else:
            self.nearest = owner
        self.shape = shape

    def query(self, q: np.ndarray, distance_upper_bound: float = np.inf):
        q = np.asarray(q, np.float64)
        d = np.full(len(q), np.inf)
        idx = np.full(len(q), self.n, np.int64)
        if not self.n or not len(q):
            return d, idx
        c = np.floor((q - self.origin) / self.res).astype(np.int64)
        inside = (c[:, 0] >= 0) & (c[:, 1] >= 0) & (c[:, 0] < self.shape[1]) & (c[:, 1] < self.shape[0])
        k = self.nearest[c[inside, 1], c[inside, 0]]
        dd = np.hypot(*(self.pts[k] - q[inside]).T)
        ok = dd <= distance_upper_bound
        sel = np.flatnonzero(inside)[ok]
        d[sel] = dd[ok]
        idx[sel] = k[ok]
        return d, idx


def icp(T, src: np.ndarray, tree, dst: np.ndarray, res: float, gates=(4.0, 2.0, 1.5), iters: int = 8,
        max_points: int = 1500):
    """Point-to-point ICP of ``src`` onto ``dst`` (indexed by ``tree``: a cKDTree or a GridNN) from T,
    trimmed by a shrinking distance gate (in units of ``res``) so that only the overlap pulls. Returns the refined T;
    T unchanged when fewer than 3 source points, or fewer than 10 within the gate."""
    if tree is None or len(src) < 3:
        return T
    if len(src) > max_points:
        src = src[:: int(math.ceil(len(src) / max_points))]
    for gate in gates:
        last = None
        for _ in range(iters):
            d, idx = tree.query(transform_points(T, src), distance_upper_bound=gate * res)
            ok = np.isfinite(d)
            if ok.sum() < 10:
                return T
            if last is not None and np.array_equal(idx, last):
                break                      # the same correspondences: Kabsch would return the same T
            last = idx
            T_new = kabsch(src[ok], dst[idx[ok]])
            step = compose(T_new, invert(T))
            T = T_new
            if math.hypot(step[0], step[1]) < 1e-2 * res and abs(step[2]) < 1e-4:
                break
    return T
