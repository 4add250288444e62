"""Correlative coarse-to-fine search on a max-pooled likelihood pyramid (Olson 2009).

Every rotation in the window is scored at the coarsest level over all block translations; the best
``MatchParams.beam`` candidates are split into their four children and re-scored one level down, down
to single cells. A level-l score bounds every finer offset in its block (``scan_fields.build_pyramid``), so
this is a beam search on the bounds. Scores are flat gathers of precomputed rotated point indices.
"""
from __future__ import annotations

import math

import numpy as np

from agents.scan_params import MatchParams
from mapcore.grid import GridMeta


def correlative_search(levels, meta: GridMeta, pts, layer, prior, search_xy, search_th, p: MatchParams):
    """The best cell-level candidate (x, y, theta) within +-search_xy (m) and +-search_th (rad) of
    ``prior``, and its score."""
    res = meta.resolution
    _, h, w = levels[0].shape
    top = min(p.n_levels, len(levels)) - 1
    # Rotation step: a point at the scan's far range moves about one cell per step (Olson 2009).
    far = float(np.quantile(np.hypot(pts[:, 0], pts[:, 1]), 0.9))
    dth = min(math.radians(2.0), res / max(far, res))
    nth = int(math.ceil(search_th / dth))
    thetas = prior[2] + np.arange(-nth, nth + 1) * dth
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
    wx = prior[0] + c * pts[None, :, 0] - s * pts[None, :, 1]
    wy = prior[1] + s * pts[None, :, 0] + c * pts[None, :, 1]
    ix = np.floor((wx - meta.origin_x) / res).astype(np.int64)  # (R, N) cell of each rotated point
    iy = np.floor((wy - meta.origin_y) / res).astype(np.int64)
    wcell = int(math.ceil(search_xy / res))
    # Points that could leave the array at some candidate are dropped once here, so the inner loop is a
    # plain flat gather with no bounds tests.
    ok = ((ix.min(axis=0) - wcell >= 0) & (ix.max(axis=0) + wcell < w)
          & (iy.min(axis=0) - wcell >= 0) & (iy.max(axis=0) + wcell < h))
    if not ok.any():
        return prior, 0.0
    base = layer[ok] * (h * w) + iy[:, ok] * w + ix[:, ok]  # (R, N') flat index per rotation
    flat = [lv.ravel() for lv in levels]
    n_all = float(len(pts))  # points off the array score zero, as if unmapped

    step = 1 << top
    t0 = np.arange(-wcell, wcell + 1, step)
    tx, ty = np.meshgrid(t0, t0, indexing="ij")
    cand_r = np.repeat(np.arange(len(thetas)), tx.size)
    cand_x = np.tile(tx.ravel(), len(thetas))
    cand_y = np.tile(ty.ravel(), len(thetas))

    for level in range(top, -1, -1):
        idx = base[cand_r] + (cand_y * w + cand_x)[:, None]
        sc = flat[level][idx].sum(axis=1) / n_all
        if level == 0:
            break
        if sc.size > p.beam:
            keep = np.argpartition(-sc, p.beam - 1)[: p.beam]
        else:
            keep = np.arange(sc.size)
        half = 1 << (level - 1)
        # Each kept block splits into its four half-size children (lower-left anchored).
        kr, kx, ky = cand_r[keep], cand_x[keep], cand_y[keep]
        cand_r = np.repeat(kr, 4)
        cand_x = (kx[:, None] + np.array([0, half, 0, half])[None, :]).ravel()
        cand_y = (ky[:, None] + np.array([0, 0, half, half])[None, :]).ravel()
        inwin = (np.abs(cand_x) <= wcell) & (np.abs(cand_y) <= wcell)
        cand_r, cand_x, cand_y = cand_r[inwin], cand_x[inwin], cand_y[inwin]
    b = int(np.argmax(sc))
    return (prior[0] + cand_x[b] * res, prior[1] + cand_y[b] * res, float(thetas[cand_r[b]])), float(sc[b])
