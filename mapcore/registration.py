"""Rigid registration of 2-D point sets: the least-squares transform of matched points (Kabsch) and a
trimmed point-to-point ICP.

Transforms are poses ``T = (x, y, theta)`` acting as ``p' = R(theta) p + (x, y)`` (mapcore.poses).
Used by central's feature merging to refine and verify map-to-map placements.
"""
from __future__ import annotations

import math

import numpy as np

from mapcore.poses import compose, invert

__all__ = ["transform_points", "kabsch", "icp"]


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


def icp(T, src: np.ndarray, tree, dst: np.ndarray, res: float, gates=(4.0, 2.0, 1.5), iters: int = 8,
        max_points: int = 1500):
    """Point-to-point ICP of ``src`` onto ``dst`` (indexed by the cKDTree ``tree``) from T, trimmed by a
    shrinking distance gate (in units of ``res``) so that only the overlap pulls. Returns the refined T;
    T unchanged when fewer than 3 source points, or fewer than 10 within the gate. An iteration that
    finds the same correspondences as the last ends its gate: Kabsch would return the same T."""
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
                break
            last = idx
            T_new = kabsch(src[ok], dst[idx[ok]])
            step = compose(T_new, invert(T))
            T = T_new
            if math.hypot(step[0], step[1]) < 1e-2 * res and abs(step[2]) < 1e-4:
                break
    return T
