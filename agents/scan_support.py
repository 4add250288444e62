"""The jump support test: does the map support moving the estimate from the prior to the match?
(docs/slam.md, "Method")

Along a weakly constrained direction the point-to-line finish can jump several centimetres on
millimetre map errors, and such a jump is not a better fit than staying put: on the office runs most
wrong jumps of 1.5 cm or more lower the robust cost by less than 10 "points" (or raise it) against the
best pose that keeps the prior's position along the jump, while the snaps that bring a drifted robot
back lower it by 12 to 170. This is a likelihood-ratio test of the correction's direction u: ``refine``
re-solves the pose with the translation along u pinned at the prior's (the perpendicular translation
and the heading free), and the support is ``robust_cost`` there minus at the match. The threshold
(``MatchParams.jump_min_support``, 50) was chosen in closed loop: 50 against 30 over sixteen runs gave the
same map quality and better ATE tails.
"""
from __future__ import annotations

import math

import numpy as np

from agents.scan_params import MatchParams
from agents.scan_surfels import Surfels, refine, robust_cost
from mapcore.poses import wrap_angle


def _pinned(s: Surfels, pts, layer, pose, along: float, u, p: MatchParams):
    """``refine`` from ``pose`` moved back by ``along`` on the unit direction ``u``, with the translation
    along ``u`` held there (the perpendicular translation and the heading free)."""
    basis = np.array([[-u[1], 0.0], [u[0], 0.0], [0.0, 1.0]])
    start = (pose[0] - along * u[0], pose[1] - along * u[1], pose[2])
    pinned = refine(s, pts, layer, start, p.refine_iters, basis=basis, huber=p.refine_huber_m,
                    max_dist=p.refine_max_m, point_max_dist=p.refine_point_max_m)
    return (pinned[0], pinned[1], wrap_angle(pinned[2]))


def jump_support(s: Surfels, pts, layer, pose, prior, p: MatchParams | None = None):
    """Returns ``(pose_to_use, support)``: ``pose`` itself when the translation correction from ``prior``
    is shorter than ``p.jump_min_m`` (support inf) or supported by at least ``p.jump_min_support``, else
    the pose pinned at the prior's position along the correction."""
    p = p or MatchParams()
    d = np.array(pose[:2], dtype=np.float64) - np.array(prior[:2], dtype=np.float64)
    n = float(np.hypot(d[0], d[1]))
    if n < p.jump_min_m:
        return tuple(pose), math.inf
    u = d / n
    pinned = _pinned(s, pts, layer, pose, n, u, p)
    kw = dict(huber=p.refine_huber_m, max_dist=p.refine_max_m, point_max_dist=p.refine_point_max_m)
    support = robust_cost(s, pts, layer, pinned, **kw) - robust_cost(s, pts, layer, pose, **kw)
    if support >= p.jump_min_support:
        return tuple(pose), support
    return pinned, support
