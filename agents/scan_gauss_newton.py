"""Gauss-Newton on the bilinearly interpolated likelihood field (Kohlbrecher et al. 2011, Hector SLAM).

``gauss_newton`` minimises sum (1 - F(T(pose) p))^2 over the scan points; ``clipped_step`` is the damped,
clipped step it shares with the point-to-line finish (``scan_surfels.refine``).
"""
from __future__ import annotations

import math

import numpy as np

from mapcore.grid import GridMeta


def bilinear(f: np.ndarray, u: np.ndarray, v: np.ndarray, layer: np.ndarray):
    """Field value and gradient (per cell) at continuous cell-centre coordinates (u = col, v = row) of
    the (L, H, W) stack ``f``, point i reading layer ``layer[i]``. Outside the array the field is zero."""
    _, h, w = f.shape
    flat = f.ravel()
    u0 = np.floor(u).astype(np.int64)
    v0 = np.floor(v).astype(np.int64)
    inside = (u0 >= 0) & (v0 >= 0) & (u0 < w - 1) & (v0 < h - 1)
    u0c = np.where(inside, u0, 0)
    v0c = np.where(inside, v0, 0)
    a = u - u0c
    b = v - v0c
    i = layer * (h * w) + v0c * w + u0c
    f00 = flat[i]
    f01 = flat[i + 1]
    f10 = flat[i + w]
    f11 = flat[i + w + 1]
    val = (f00 * (1 - a) + f01 * a) * (1 - b) + (f10 * (1 - a) + f11 * a) * b
    du = (f01 - f00) * (1 - b) + (f11 - f10) * b
    dv = (f10 - f00) * (1 - a) + (f11 - f01) * a
    z = ~inside
    val[z] = 0.0
    du[z] = 0.0
    dv[z] = 0.0
    return val, du, dv


def clipped_step(H: np.ndarray, g: np.ndarray, basis, damping: float, max_m: float, max_rad: float):
    """Gauss-Newton step ``H^-1 g`` (in the span of ``basis`` when given) as (dx, dy, dtheta, |dx, dy|)
    before clipping. Small Levenberg damping (``damping`` x mean diagonal) keeps it finite where a
    direction has no gradient at all; a step beyond ``max_m`` or ``max_rad`` means the linearisation is
    off, so it is clipped and the iteration goes on."""
    H = H.copy()
    H[np.diag_indices_from(H)] += 1e-6 + damping * np.trace(H) / len(H)
    step = np.linalg.solve(H, g)
    if basis is not None:
        step = basis @ step
    sx, sy, st = step
    n = math.hypot(sx, sy)
    if n > max_m:
        sx, sy = sx * max_m / n, sy * max_m / n
    return sx, sy, max(-max_rad, min(max_rad, st)), n


def gauss_newton(f, meta: GridMeta, pts, layer, pose, iters: int, basis: np.ndarray | None = None):
    """Hector-style Gauss-Newton: minimise sum (1 - F(T(pose) p))^2 on the bilinear field F.

    ``basis`` (3 x k) restricts the update to its column span (used for the constrained pose).
    Returns the pose and the field values at it.
    """
    inv = 1.0 / meta.resolution
    x, y, th = (float(v) for v in pose)
    px, py = pts[:, 0], pts[:, 1]
    for _ in range(iters):
        c, s = math.cos(th), math.sin(th)
        rx = c * px - s * py
        ry = s * px + c * py
        # Cell-centre coordinates: the value stored at [r, c] belongs to the centre (c + 0.5, r + 0.5).
        val, du, dv = bilinear(f, (x + rx - meta.origin_x) * inv - 0.5, (y + ry - meta.origin_y) * inv - 0.5,
                               layer)
        gx, gy = du * inv, dv * inv
        J = np.column_stack([gx, gy, -gx * ry + gy * rx])
        r = 1.0 - val
        if basis is not None:
            J = J @ basis
        sx, sy, st, n = clipped_step(J.T @ J, J.T @ r, basis, 1e-3, meta.resolution, 0.05)
        x, y, th = x + sx, y + sy, th + st
        if n < 1e-4 and abs(st) < 1e-4:
            break
    c, s = math.cos(th), math.sin(th)
    val, _, _ = bilinear(f, (x + c * px - s * py - meta.origin_x) * inv - 0.5,
                         (y + s * px + c * py - meta.origin_y) * inv - 0.5, layer)
    return (x, y, th), val
