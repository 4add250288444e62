"""The matcher's tuning (``MatchParams``) and outcome (``MatchResult``).

The defaults are what every robot runs; docs/slam.md reports the figures they were chosen by.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class MatchParams:
    """Tuning of ``match``."""

    n_levels: int = 3  # pyramid levels used by the search: blocks of 1, 2, 4 cells
    beam: int = 24  # candidates kept per level of the coarse-to-fine search
    coarse_points: int = 120  # points used by the correlative search (Gauss-Newton uses all)
    gn_iters: int = 10  # Gauss-Newton iterations on the bilinear field, before the sub-cell finish
    min_points: int = 40  # gate: fewer valid points than this -> "few_points"
    min_score: float = 0.35  # gate: mean field value at the refined pose below this -> "low_score"
    inlier_field: float = 0.3  # a point is an inlier when the field at it is at least this
    degen_ratio: float = 0.18  # gate: smallest / largest eigenvalue of the normal matrix below this
    min_constraint: float = 6.0  # gate: smallest eigenvalue (in "points fully constraining") below this
    range_sigma: float = 0.02  # m, per-point residual std for the reported covariance
    refine_iters: int = 8  # point-to-line iterations of the sub-cell finish
    refine_point_max_m: float = 0.05  # sub-cell finish: pair points with corner elements only this close
    refine_max_m: float = 0.07  # sub-cell finish: points farther than this from every element are unmapped objects
    refine_huber_m: float = 0.02  # sub-cell finish: Huber width of the point-to-line residuals
    # Jump support (``jump_support``): a translation correction of at least jump_min_m must lower the robust
    # point-to-line cost by jump_min_support ("points at the Huber width") against the best pose that keeps
    # the prior along the correction; otherwise the prior's position along it is kept.
    jump_min_m: float = 0.015
    jump_min_support: float = 50.0


@dataclass
class MatchResult:
    """Outcome of ``match``.

    pose: refined full 3-DOF pose (x, y, theta). score: mean likelihood-field value (0..1) of the
    scan points at ``pose``. hessian: Gauss-Newton normal matrix of the point-to-line residuals at
    ``pose`` (3x3, order x, y, theta). covariance: ``range_sigma^2 * inverse(hessian)``, inf where
    singular. n_points: valid scan points. accepted / reason: the gate ("ok", "few_points", "no_map",
    "low_score", "degenerate"). constrained_pose: the prior moved only along well-constrained
    directions (equal to ``pose`` when accepted, to the prior for the other rejections).
    """

    pose: tuple
    score: float
    hessian: np.ndarray
    covariance: np.ndarray
    n_points: int
    accepted: bool
    reason: str
    constrained_pose: tuple
    prior: tuple = (0.0, 0.0, 0.0)
    inliers: int = 0
    eig_ratio: float = 0.0
    free_dirs: np.ndarray = field(default_factory=lambda: np.zeros((3, 0)))
    support: float = math.inf  # jump support of the correction (``jump_support``); inf when not tested
    jump_refused: bool = False  # the correction lacked support: pose / constrained_pose keep the prior along it
    proposed: tuple | None = None  # the correction the support test judged (before a refusal); None if untested
