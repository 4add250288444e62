"""Sub-cell wall model of a map window, and the point-to-line finish on it (docs/slam.md, "Sub-cell finish").

The occupancy grid only says which 5 cm cell a wall passes through; a wall a few degrees off the grid
axes becomes a staircase, and the bilinear field's minimum pulls the heading toward the grid axes. The
tracker keeps, per cell, the mean of the lidar end points that fell into it. ``surfel_model`` turns the
face cells of a window into elements (that mean, and the normal of the line through its neighbours'
means), ``refine`` is point-to-line Gauss-Newton (ICP) against them, and ``robust_cost`` the robust cost
it descends, as a number the jump support test compares between poses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from agents.scan_gauss_newton import clipped_step
from mapcore.grid import GridMeta


@dataclass
class Surfels:
    """The elements of a map window. ``nearest[l, r, c]`` is the element nearest to cell (r, c) in layer
    l (-1: none within reach); ``mx, my`` the element means (m, in the grid's frame), ``nx, ny`` their
    unit normals (NaN at corners and clutter: point element)."""

    nearest: np.ndarray
    mx: np.ndarray
    my: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    meta: GridMeta


def surfel_model(masks: np.ndarray, off_x: np.ndarray, off_y: np.ndarray, meta: GridMeta, half: int = 2,
                 line_ratio: float = 0.15, reach_cells: float = 4.0) -> Surfels:
    """``Surfels`` of a window: ``masks`` (L, H, W) bool occupied cells per layer (``face_masks`` or the
    occupied cells as one layer), ``off_x, off_y`` (H, W) the mean end-point offset from each cell centre
    (m). Normals come from the element means in the (2 half + 1)^2 neighbourhood of the same layer; an
    element whose neighbourhood is not line-like (eigenvalue ratio above ``line_ratio``) is a point
    element. Cells farther than ``reach_cells`` from every element have none."""
    masks = np.asarray(masks, dtype=bool)
    if masks.ndim == 2:
        masks = masks[None]
    nl, h, w = masks.shape
    res = meta.resolution
    nearest = np.full((nl, h, w), -1, dtype=np.int32)
    mxs, mys, nxs, nys = [], [], [], []
    base = 0
    offs = [(dr, dc) for dr in range(-half, half + 1) for dc in range(-half, half + 1)]
    for q in range(nl):
        m = masks[q]
        flat = np.flatnonzero(m.ravel())
        k = flat.size
        if k == 0:
            continue
        r, c = np.divmod(flat, w)
        ox, oy = off_x[r, c].astype(np.float64), off_y[r, c].astype(np.float64)
        # Neighbour means relative to this element's cell centre: moments of the local patch.
        s0 = np.zeros(k)
        sx = np.zeros(k)
        sy = np.zeros(k)
        sxx = np.zeros(k)
        sxy = np.zeros(k)
        syy = np.zeros(k)
        for dr, dc in offs:
            rr, cc = r + dr, c + dc
            ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            rr, cc = np.where(ok, rr, 0), np.where(ok, cc, 0)
            ok &= m[rr, cc]
            px = np.where(ok, dc * res + off_x[rr, cc], 0.0)
            py = np.where(ok, dr * res + off_y[rr, cc], 0.0)
            s0 += ok
            sx += px
            sy += py
            sxx += px * px
            sxy += px * py
            syy += py * py
        mean_x, mean_y = sx / s0, sy / s0
        cxx = sxx / s0 - mean_x * mean_x
        cxy = sxy / s0 - mean_x * mean_y
        cyy = syy / s0 - mean_y * mean_y
        phi = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)  # direction of the line
        tr = cxx + cyy
        disc = np.sqrt((cxx - cyy) ** 2 + 4.0 * cxy * cxy)
        lmin, lmax = 0.5 * (tr - disc), 0.5 * (tr + disc)
        line = (s0 >= 3) & (lmax > 0) & (lmin <= line_ratio * lmax)
        nxs.append(np.where(line, -np.sin(phi), np.nan))
        nys.append(np.where(line, np.cos(phi), np.nan))
        mxs.append(meta.origin_x + (c + 0.5) * res + ox)
        mys.append(meta.origin_y + (r + 0.5) * res + oy)
        # Nearest element of every cell: labels of the distance transform (raster order of the zeros).
        d, lab = cv2.distanceTransformWithLabels((~m).astype(np.uint8), cv2.DIST_L2, 5,
                                                 labelType=cv2.DIST_LABEL_PIXEL)
        nearest[q] = np.where(d <= reach_cells, lab - 1 + base, -1)
        base += k
    cat = (lambda a: np.concatenate(a) if a else np.zeros(0))
    return Surfels(nearest, cat(mxs), cat(mys), cat(nxs), cat(nys), meta)


def nearest_elements(s: Surfels, pts, layer, pose):
    """Robot-frame ``pts`` at ``pose``: their rotated offsets (rx, ry), map positions (qx, qy), and the
    element nearest to each point's cell in its layer (-1: none, or off the window)."""
    meta = s.meta
    inv = 1.0 / meta.resolution
    _, h, w = s.nearest.shape
    x, y, th = (float(v) for v in pose)
    c, sn = math.cos(th), math.sin(th)
    px, py = pts[:, 0], pts[:, 1]
    rx = c * px - sn * py
    ry = sn * px + c * py
    qx, qy = x + rx, y + ry
    col = np.floor((qx - meta.origin_x) * inv).astype(np.int64)
    row = np.floor((qy - meta.origin_y) * inv).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    k = np.where(inside, s.nearest.ravel()[np.where(inside, layer * (h * w) + row * w + col, 0)], -1)
    return rx, ry, qx, qy, k


def refine(s: Surfels, pts, layer, pose, iters: int = 8, basis: np.ndarray | None = None, huber: float = 0.02,
           max_dist: float = 0.07, point_max_dist: float = 0.05):
    """Point-to-line Gauss-Newton (ICP) of robot-frame ``pts`` against the elements of ``s``; the pose.

    Each point is paired with the element nearest to the cell it falls in (layer ``layer[i]``); the
    residual is its distance to the element's line, or for a point element (a corner) its offset from
    the element's mean. Huber weights and a ``max_dist`` cut make it robust to unmapped objects. A point
    pairs with a point element only within ``point_max_dist``: a point farther from a corner is most often
    the continuation of a wall that is not mapped yet, and the corner would drag it back along the wall
    (docs/slam.md, "Team bench"). ``basis`` (3 x k) restricts the update to its column span.
    """
    meta = s.meta
    x, y, th = (float(v) for v in pose)
    for _ in range(iters):
        rx, ry, qx, qy, k = nearest_elements(s, pts, layer, (x, y, th))
        ok = k >= 0
        if not ok.any():
            break
        k = k[ok]
        vx, vy = qx[ok] - s.mx[k], qy[ok] - s.my[k]
        near = vx * vx + vy * vy <= max_dist * max_dist
        if near.sum() < 10:
            break
        k, vx, vy = k[near], vx[near], vy[near]
        ax, ay = rx[ok][near], ry[ok][near]
        nx, ny = s.nx[k], s.ny[k]
        ln = np.isfinite(nx)
        # Line elements: one residual along the normal. Point elements, when close: x and y residuals.
        pn = ~ln
        pn &= vx * vx + vy * vy <= point_max_dist * point_max_dist
        keep = ln | pn
        vx, vy, nx, ny, ln, pn, ax, ay = (a[keep] for a in (vx, vy, nx, ny, ln, pn, ax, ay))
        J = np.concatenate([
            np.column_stack([nx[ln], ny[ln], -nx[ln] * ay[ln] + ny[ln] * ax[ln]]),
            np.column_stack([np.ones(pn.sum()), np.zeros(pn.sum()), -ay[pn]]),
            np.column_stack([np.zeros(pn.sum()), np.ones(pn.sum()), ax[pn]]),
        ])
        r = np.concatenate([nx[ln] * vx[ln] + ny[ln] * vy[ln], vx[pn], vy[pn]])
        a = np.abs(r)
        wt = np.where(a <= huber, 1.0, huber / np.maximum(a, 1e-12))
        if basis is not None:
            J = J @ basis
        Jw = J * wt[:, None]
        sx, sy, st, n = clipped_step(Jw.T @ J, -(Jw.T @ r), basis, 1e-4, meta.resolution, 0.03)
        x, y, th = x + sx, y + sy, th + st
        if n < 2e-4 and abs(st) < 2e-4:
            break
    return (x, y, th)


def robust_cost(s: Surfels, pts, layer, pose, huber: float = 0.02, max_dist: float = 0.07,
                point_max_dist: float = 0.05) -> float:
    """The robust point-to-line cost that ``refine`` descends, as a number comparable between poses.

    Each point pairs as in ``refine`` (the element nearest to its cell in its layer; a line element within
    ``max_dist``, a point element within ``point_max_dist``) and costs the Huber loss of its residual; a
    point that pairs with nothing costs the loss at ``max_dist``, so that leaving the map is not a gain.
    Returns the sum over points divided by ``huber``^2: "points at the Huber width" (a point at residual
    ``huber`` costs 0.5).
    """
    _, _, qx, qy, k = nearest_elements(s, pts, layer, pose)
    r = np.full(len(pts), float(max_dist))
    ok = k >= 0
    kk = k[ok]
    vx, vy = qx[ok] - s.mx[kk], qy[ok] - s.my[kk]
    dist = np.hypot(vx, vy)
    line = np.isfinite(s.nx[kk])
    d = np.where(line, np.abs(s.nx[kk] * vx + s.ny[kk] * vy), dist)
    reach = np.where(line, max_dist, point_max_dist)
    r[ok] = np.where(dist <= reach, d, max_dist)
    rho = np.where(r <= huber, 0.5 * r * r, huber * (r - 0.5 * huber))
    return float(rho.sum()) / (huber * huber)
