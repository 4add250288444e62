"""Rigid registration of 2-D point sets: the least-squares transform of matched points (Kabsch) and a
trimmed Gauss-Newton alignment of points to a grid's distance field (``align_to_field``: point-to-line
ICP whose nearest walls are a table lookup).

Transforms are poses ``T = (x, y, theta)`` acting as ``p' = R(theta) p + (x, y)`` (mapcore.poses).
Used by central's feature merging to refine and verify map-to-map placements.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["transform_points", "kabsch", "DistanceField", "align_to_field", "align_many"]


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


class DistanceField:
    """Distance (m) from any point to the nearest marked cell centre of a grid, bilinear between cell
    centres, with its gradient: a nearest-neighbour stand-in for aligning points to a grid's walls.

    ``mask`` (H, W) marks the cells; ``res`` and ``origin`` place cell (row, col) at centre
    origin + ((col, row) + 0.5) res. Padded by ``pad`` cells so that points just off the grid still
    see the walls at its edge; beyond that the distance is infinite."""

    def __init__(self, mask, res: float, origin=(0.0, 0.0), pad: int = 6):
        h, w = mask.shape
        padded = np.zeros((h + 2 * pad, w + 2 * pad), np.uint8)
        padded[pad:pad + h, pad:pad + w] = mask
        d = cv2.distanceTransform((padded == 0).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        self.d = (d * np.float32(res)).ravel()     # float32: cached with each map, 4 MB a million cells
        self.shape = padded.shape
        self.res = float(res)
        # cell coordinate u of x: x = o + (u + 0.5) res, u counted in the padded grid
        self.o = (origin[0] - pad * res, origin[1] - pad * res)

    def sample(self, x: np.ndarray, y: np.ndarray):
        """(d, gx, gy) at the points (x, y); d is inf where a point's 2 x 2 cell block leaves the grid
        (and the gradient there is meaningless)."""
        H, W = self.shape
        u = (x - self.o[0]) * (1.0 / self.res) - 0.5
        v = (y - self.o[1]) * (1.0 / self.res) - 0.5
        c0, r0 = np.floor(u), np.floor(v)
        fu, fv = u - c0, v - r0
        inside = (c0 >= 0) & (c0 < W - 1) & (r0 >= 0) & (r0 < H - 1)
        # One float-to-index conversion, and take with clipped indices rather than np.clip and fancy
        # indexing: a call is a few dozen numpy operations on ~1500 points, each mostly overhead.
        k = (r0 * W + c0).astype(np.intp)
        dd = self.d
        d00, d01 = dd.take(k, mode="clip"), dd.take(k + 1, mode="clip")
        d10, d11 = dd.take(k + W, mode="clip"), dd.take(k + (W + 1), mode="clip")
        top = d00 + fu * (d01 - d00)
        bt = d10 + fu * (d11 - d10) - top                  # bottom - top
        d = top + fv * bt
        gx = (d01 - d00 + fv * (d11 - d10 - d01 + d00)) * (1.0 / self.res)
        gy = bt * (1.0 / self.res)
        d[~inside] = np.inf
        return d, gx, gy


def _solve_sym3(a, b, c, d, e, f, r0, r1, r2):
    """x solving [[a, b, c], [b, d, e], [c, e, f]] x = r (Cramer's rule, in floats: numpy's solve costs
    more than the rest of an alignment step), damped on the diagonal so that a direction the points do
    not constrain (a corridor's length) stays put."""
    k = 1e-9 + 1e-6 * (a + d + f)
    a, d, f = a + k, d + k, f + k
    m0, m1, m2 = d * f - e * e, c * e - b * f, b * e - c * d      # first row of the adjugate
    det = a * m0 + b * m1 + c * m2
    return ((m0 * r0 + m1 * r1 + m2 * r2) / det,
            (m1 * r0 + (a * f - c * c) * r1 + (b * c - a * e) * r2) / det,
            (m2 * r0 + (b * c - a * e) * r1 + (a * d - b * b) * r2) / det)


def align_to_field(T, src: np.ndarray, field: DistanceField, res: float, gates=(4.0, 2.0, 1.5),
                   iters: int = 8, max_points: int = 1500):
    """``src`` moved by T and refined onto ``field``'s walls: Gauss-Newton on the sum of squared wall
    distances (point-to-line ICP without the nearest-neighbour search), trimmed by a shrinking gate (in
    units of ``res``) so that only the overlap pulls. Point-to-point ICP creeps along a corridor, where
    only the few cross walls pull against the many side walls' zero; a Gauss-Newton step weighs each
    wall by its own direction and slides the whole way. Returns the refined T; T unchanged when fewer
    than 3 source points, or fewer than 10 within the gate."""
    return align_many([T], src, field, res, gates, iters, max_points)[0]


def align_many(Ts, src: np.ndarray, field: DistanceField, res: float, gates=(4.0, 2.0, 1.5),
               iters: int = 8, max_points: int = 1500):
    """``align_to_field`` of the same points from each start in ``Ts``, the same result for each as
    alone: the starts step together, so that moving and sampling the points is one set of numpy
    calls a step for all of them (at ~1500 points a call is mostly overhead); only each start's own
    sums are its own. Each start keeps its own gate and iteration count."""
    if field is None or len(src) < 3:
        return list(Ts)
    if len(src) > max_points:
        src = src[:: int(math.ceil(len(src) / max_points))]
    sx, sy = np.ascontiguousarray(src[:, 0]), np.ascontiguousarray(src[:, 1])
    poses = [(float(T[0]), float(T[1]), float(T[2])) for T in Ts]
    step = [(0, 0)] * len(Ts)                              # (gate index, iteration within it)
    active = [h for h in range(len(Ts)) if gates]
    while active:
        x = np.array([[poses[h][0]] for h in active])
        y = np.array([[poses[h][1]] for h in active])
        c = np.array([[math.cos(poses[h][2])] for h in active])
        s = np.array([[math.sin(poses[h][2])] for h in active])
        PX, PY = c * sx - s * sy + x, s * sx + c * sy + y
        D, GX, GY = (v.reshape(PX.shape) for v in field.sample(PX.ravel(), PY.ravel()))
        still = []
        for row, h in enumerate(active):
            x, y, th = poses[h]
            gi, it = step[h]
            ok = np.flatnonzero(D[row] <= gates[gi] * res)
            n = len(ok)
            if n < 10:
                continue                                   # stays where it is
            px, py, d, gx, gy = PX[row].take(ok), PY[row].take(ok), D[row].take(ok), GX[row].take(ok), GY[row].take(ok)
            # Linearised about the points' centroid (well conditioned far from the frame origin):
            # p -> R(a) (p - m) + m + t.
            mx, my = px.sum() / n, py.sum() / n
            ga = gy * (px - mx) - gx * (py - my)
            tx, ty, a = _solve_sym3(float(gx @ gx), float(gx @ gy), float(gx @ ga), float(gy @ gy),
                                    float(gy @ ga), float(ga @ ga), -float(gx @ d), -float(gy @ d), -float(ga @ d))
            ca, sa = math.cos(a), math.sin(a)
            # T <- (rotation a about m, then t) composed with T
            ox, oy = mx - (ca * mx - sa * my) + tx, my - (sa * mx + ca * my) + ty
            poses[h] = (ca * x - sa * y + ox, sa * x + ca * y + oy, th + a)
            it += 1
            if it == iters or (math.hypot(tx, ty) < 1e-2 * res and abs(a) < 1e-4):
                gi, it = gi + 1, 0                         # on to the next gate
            step[h] = (gi, it)
            if gi < len(gates):
                still.append(h)
        active = still
    return poses
