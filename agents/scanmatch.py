"""Scan-to-map matching: correlative search on a max-pooled likelihood pyramid, then Gauss-Newton.

Method (docs/slam.md), one module per part, run in this order by ``match``:

1. ``scan_fields``: the likelihood field ``exp(-d^2 / 2 sigma^2)`` of the distance ``d`` to the nearest
   occupied cell, split into four side-aware fields by beam direction, and its max-pooled pyramid:
   level ``l`` holds the max of level 0 over the ``2^l x 2^l`` block whose lower-left cell it is, so a
   level-``l`` score bounds the score of every finer translation in that block (Olson 2009).
2. ``scan_search``: every rotation in the window is scored at the coarsest level over all block
   translations, and the best candidates are split level by level down to single cells.
3. ``scan_gauss_newton``: the pose refined on the bilinearly interpolated field (Kohlbrecher et al.
   2011, Hector SLAM).
4. ``scan_surfels``: the sub-cell wall model and the point-to-line finish on it, which removes the pull
   of a staircase-shaped wall toward the grid axes.
5. ``scan_gate``: a match is rejected (``accepted=False`` with a ``reason``) when there are too few
   points, when the score is low, or when the geometry is degenerate (a corridor: the scan's surface
   normals leave one direction unconstrained). For the degenerate case ``constrained_pose`` holds the
   prior corrected only along the well-constrained directions.
6. ``scan_support``: a correction of 1.5 cm or more that is no better a fit than the prior's position
   along it (a likelihood-ratio test on ``robust_cost``) keeps that position (``jump_refused``).

``scan_geometry`` turns a scan into points and normals, ``scan_params`` holds the tuning and the result.
This module is the pipeline, and the matcher's public API (``__all__``). All functions are pure; grids
follow docs/design.md (``field[row, col]``, row = y, cell (0, 0) lower-left).
"""
from __future__ import annotations

import math

import numpy as np

from agents.scan_fields import (beam_quadrant, build_pyramid, directional_fields, face_masks, likelihood_field,
                                point_layers)
from agents.scan_gate import constraint, normal_matrix
from agents.scan_gauss_newton import gauss_newton
from agents.scan_geometry import scan_normals, scan_points
from agents.scan_params import MatchParams, MatchResult
from agents.scan_search import correlative_search
from agents.scan_support import jump_support
from agents.scan_surfels import Surfels, nearest_elements, refine, robust_cost, surfel_model
from mapcore.grid import GridMeta
from mapcore.poses import wrap_angle

__all__ = [
    "MatchParams",
    "MatchResult",
    "likelihood_field",
    "directional_fields",
    "face_masks",
    "Surfels",
    "surfel_model",
    "nearest_elements",
    "refine",
    "robust_cost",
    "jump_support",
    "beam_quadrant",
    "point_layers",
    "build_pyramid",
    "scan_points",
    "scan_normals",
    "match",
]


def _subcell_finish(surfels: Surfels, pts, layer, pose, p: MatchParams, basis=None):
    """``refine`` with the MatchParams' sub-cell settings; returns the pose."""
    return refine(surfels, pts, layer, pose, p.refine_iters, basis=basis, huber=p.refine_huber_m,
                  max_dist=p.refine_max_m, point_max_dist=p.refine_point_max_m)


def match(field_pyramid, meta: GridMeta, scan_points_robot_frame, prior_pose, search_xy: float = 0.35,
          search_th: float = math.radians(12.0), params: MatchParams | None = None,
          normals: np.ndarray | None = None, surfels: Surfels | None = None) -> MatchResult:
    """Match robot-frame scan points against the map's likelihood pyramid, starting from ``prior_pose``.

    Correlative coarse-to-fine search over +-search_xy (m) and +-search_th (rad) on the max-pooled
    levels (Olson 2009), then Gauss-Newton on the bilinear level-0 field (Hector). ``meta`` is the
    GridMeta of the pyramid arrays. ``normals`` are the points' robot-frame normals (``scan_normals``,
    computed here when omitted; they need the points in scan order). ``surfels``, the window's sub-cell
    model (the tracker always has one), adds the point-to-line finish and the jump support test. A
    rejected match still reports its pose, but the caller should keep the prior.
    """
    p = params or MatchParams()
    prior = tuple(float(v) for v in prior_pose)
    pts = np.asarray(scan_points_robot_frame, dtype=np.float64).reshape(-1, 2)
    n = len(pts)
    nan3 = np.full((3, 3), np.inf)
    if n < p.min_points:
        return MatchResult(prior, 0.0, np.zeros((3, 3)), nan3, n, False, "few_points", prior, prior)
    levels = [lv if lv.ndim == 3 else lv[None] for lv in field_pyramid]
    if not float(levels[-1].max(initial=0.0)) > 0.0:
        return MatchResult(prior, 0.0, np.zeros((3, 3)), nan3, n, False, "no_map", prior, prior)
    if normals is None:
        normals = scan_normals(pts)

    # The search only needs a spread-out subset; every point goes into Gauss-Newton.
    # Side-aware fields: each point reads the layer of its world beam direction at the prior heading
    # (a +-12 deg rotation keeps the face it hits in the neighbouring quadrant's layer too).
    layer = point_layers(pts, prior[2], len(levels[0]))
    sel = np.arange(n) if n <= p.coarse_points else np.linspace(0, n - 1, p.coarse_points).astype(np.int64)
    start, _ = correlative_search(levels, meta, pts[sel], layer[sel], prior, search_xy, search_th, p)
    pose, val = gauss_newton(levels[0], meta, pts, layer, start, p.gn_iters)
    if surfels is not None:
        # Sub-cell finish: the bilinear field snaps toward cell centres and grid-aligned headings.
        pose = _subcell_finish(surfels, pts, layer, pose, p)
        _, val = gauss_newton(levels[0], meta, pts, layer, pose, 0)
    pose = (pose[0], pose[1], wrap_angle(pose[2]))
    score = float(val.mean())
    H, n_in = normal_matrix(pts, normals, pose, val >= p.inlier_field)
    with np.errstate(all="ignore"):
        try:
            cov = p.range_sigma ** 2 * np.linalg.inv(H)
        except np.linalg.LinAlgError:
            cov = nan3
    gate = constraint(H, pts, p)
    res = MatchResult(pose, score, H, cov, n, True, "ok", pose, prior, n_in, gate.ratio)
    if score < p.min_score:
        res.accepted, res.reason, res.constrained_pose = False, "low_score", prior
        return res
    if gate.degenerate:
        res.accepted, res.reason, res.free_dirs = False, "degenerate", gate.free_dirs
        B = gate.basis
        if B is None:
            res.constrained_pose = prior
        elif B.shape[1] == 3:
            res.constrained_pose = pose  # only the heading-translation coupling was weak
        else:
            # Keep the correction only along the constrained directions: project the full result onto
            # them, then let Gauss-Newton and the sub-cell finish settle within that subspace.
            Bn = B / np.linalg.norm(B, axis=0)
            d = np.array(pose) - np.array(prior)
            d[2] = wrap_angle(d[2])
            P = B @ np.linalg.pinv(B)
            start = tuple(np.array(prior) + P @ d)
            cpose, _ = gauss_newton(levels[0], meta, pts, layer, start, 4, basis=Bn)
            if surfels is not None:
                cpose = _subcell_finish(surfels, pts, layer, cpose, p, basis=Bn)
            res.constrained_pose = (cpose[0], cpose[1], wrap_angle(cpose[2]))
    if surfels is not None and res.reason in ("ok", "degenerate"):
        res.proposed = tuple(res.constrained_pose)
        used, res.support = jump_support(surfels, pts, layer, res.constrained_pose, prior, p)
        if used != tuple(res.constrained_pose):
            res.jump_refused = True
            res.constrained_pose = used
            if res.accepted:
                res.pose = used
    return res
