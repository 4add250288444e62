"""A lidar scan as matcher input: its end points in the robot frame and their surface normals."""
from __future__ import annotations

import math

import numpy as np


def scan_points(ranges, angle_increment: float | None = None, range_min: float = 0.12,
                range_max: float = 3.5):
    """Robot-frame end points (N, 2) of the finite beams within [range_min, range_max], and their beam
    indices. NaN (masked) and inf (no return) beams are dropped."""
    r = np.asarray(ranges, dtype=np.float64).ravel()
    if angle_increment is None:
        angle_increment = 2.0 * math.pi / max(1, r.size)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r >= range_min) & (r <= range_max)
    idx = np.flatnonzero(ok)
    a = idx * float(angle_increment)
    rr = r[idx]
    return np.column_stack([rr * np.cos(a), rr * np.sin(a)]), idx


def scan_normals(points: np.ndarray, k: int = 3, max_gap: float = 0.25, line_ratio: float = 0.15):
    """Unit surface normals (N, 2) of ordered scan points by PCA over the 2k+1 neighbours in scan
    order; NaN where fewer than 3 neighbours lie within ``max_gap`` or the patch is not line-like
    (corners, clutter): their eigenvalue ratio exceeds ``line_ratio``."""
    n = len(points)
    out = np.full((n, 2), np.nan)
    if n < 3:
        return out
    offs = np.arange(-k, k + 1)
    nb = points[(np.arange(n)[:, None] + offs[None, :]) % n]  # (N, 2k+1, 2), wraps round the scan
    d = nb - points[:, None, :]
    w = (np.einsum("nki,nki->nk", d, d) <= max_gap * max_gap).astype(np.float64)
    cnt = w.sum(axis=1)
    mean = (nb * w[..., None]).sum(axis=1) / cnt[:, None]
    c = (nb - mean[:, None, :]) * w[..., None]
    sxx = (c[..., 0] ** 2).sum(axis=1)
    syy = (c[..., 1] ** 2).sum(axis=1)
    sxy = (c[..., 0] * c[..., 1]).sum(axis=1)
    # Closed-form 2x2 eigen decomposition: phi is the direction of the line, the normal is its perpendicular.
    phi = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    tr = sxx + syy
    disc = np.sqrt((sxx - syy) ** 2 + 4.0 * sxy * sxy)
    lmin, lmax = 0.5 * (tr - disc), 0.5 * (tr + disc)
    good = (cnt >= 3) & (lmax > 0) & (lmin <= line_ratio * lmax)
    out[good, 0] = -np.sin(phi[good])
    out[good, 1] = np.cos(phi[good])
    return out
