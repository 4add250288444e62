"""The degeneracy gate: which directions does a scan constrain? (docs/slam.md, "Gate")

The test uses the point-to-line normal matrix A = sum J^T J, J = [n, (R p) x n], over the inliers whose
scan normal is defined (line-like patches). The rotation column is scaled by the points' rms range so
that all entries are metres of point displacement. A direction is weak when its eigenvalue is below
``degen_ratio`` x the largest or below ``min_constraint`` ("points fully constraining" it).

The heading is pinned by any straight wall, so it always stays free: the weak directions are sought
among translations, in the Schur complement of the heading block (the translation information left once
the heading is re-solved), and a degenerate match may correct the heading and the strong translations.
A weak direction that mixes heading and translation (a near-degenerate room) would otherwise keep the
odometry heading, whose error then goes into the map.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agents.scan_params import MatchParams


@dataclass
class Constraint:
    """What the scan constrains at a pose."""

    ratio: float  # smallest / largest eigenvalue of the scaled normal matrix
    degenerate: bool  # some direction is weak
    free_dirs: np.ndarray = field(default_factory=lambda: np.zeros((3, 0)))  # (3, k) the weak directions
    # (3, m) the subspace a degenerate match may correct (m == 3: only the heading-translation coupling was
    # weak, the full pose may be taken); None: nothing is constrained, the prior stays
    basis: np.ndarray | None = None


def normal_matrix(pts, normals, pose, inlier_mask):
    """Point-to-line Gauss-Newton matrix sum J^T J with J = [n, (R p) x n] over inliers with a normal,
    and how many points went into it."""
    ok = inlier_mask & np.isfinite(normals[:, 0])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    px, py = pts[ok, 0], pts[ok, 1]
    nx = c * normals[ok, 0] - s * normals[ok, 1]
    ny = s * normals[ok, 0] + c * normals[ok, 1]
    rx, ry = c * px - s * py, s * px + c * py
    J = np.column_stack([nx, ny, rx * ny - ry * nx])
    return J.T @ J, int(ok.sum())


def constraint(H: np.ndarray, pts, p: MatchParams) -> Constraint:
    """The gate's reading of the normal matrix ``H`` of robot-frame ``pts``."""
    L = max(float(np.sqrt(np.mean(np.sum(pts * pts, axis=1)))), 0.1)
    S = np.diag([1.0, 1.0, 1.0 / L])
    Hs = S @ H @ S
    ev, evec = np.linalg.eigh(Hs)
    lmax = max(float(ev[-1]), 1e-12)
    ratio = float(ev[0]) / lmax
    strong = (ev >= p.degen_ratio * lmax) & (ev >= p.min_constraint)
    if strong.all():
        return Constraint(ratio, False)
    out = Constraint(ratio, True, S @ evec[:, ~strong])
    if Hs[2, 2] >= p.min_constraint:
        A = Hs[:2, :2] - np.outer(Hs[:2, 2], Hs[2, :2]) / Hs[2, 2]
        ev2, evec2 = np.linalg.eigh(A)
        strong2 = (ev2 >= p.degen_ratio * lmax) & (ev2 >= p.min_constraint)
        cols = [np.array([evec2[0, i], evec2[1, i], 0.0]) for i in np.flatnonzero(strong2)]
        out.basis = np.column_stack(cols + [np.array([0.0, 0.0, 1.0])])
        out.free_dirs = np.array([[evec2[0, i], evec2[1, i], 0.0] for i in np.flatnonzero(~strong2)]).T.reshape(3, -1)
    elif strong.any():
        out.basis = S @ evec[:, strong]
    return out
