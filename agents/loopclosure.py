"""Loop closure for the per-robot pose graph: match the newest scan against a submap of old nodes.

When a robot comes back to a place it mapped long ago (many nodes back), the scan-to-map matcher snaps
to the map there, but the map between then and now keeps whatever drift it picked up in degenerate
stretches, and the two passes disagree. Here the newest scan is matched against a submap rendered only
from old nodes near the robot (``submap_nodes``), in the frame of the newest node; a confident,
non-degenerate match is a loop edge for ``agents.posegraph`` (Olson 2009's correlative matcher doubles as
the loop-closure front end, as in Cartographer's constraint builder, with a small window: this corrects
drift, it does not relocalise a lost robot).

Pure: no Zenoh, no time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agents import scanmatch
from agents.mapping import LogOddsGrid
from mapcore.poses import compose, relative

__all__ = ["LoopParams", "submap_nodes", "match_submap"]


@dataclass(frozen=True)
class LoopParams:
    min_gap: int = 60             # nodes between the newest one and any node of its submap
    radius_m: float = 2.5         # old nodes within this distance of the newest one make the submap
    max_nodes: int = 40
    search_xy: float = 0.3
    search_th: float = math.radians(8.0)
    min_score: float = 0.6
    every: int = 0                # also try at every k-th node (0: only after a snap)
    chain_sigma_m: float = 0.0005  # consecutive nodes both fully matched: their relative pose (matched to one map, no random walk)
    chain_sigma_deg: float = 0.02
    odom_sigma_m: float = 0.02    # per sqrt(m) of travel the matcher did not constrain (the odometry's)
    snap_m: float = 0.03          # a match moving the estimate this far from the prediction is a snap
    agree_m: float = 0.03         # after a snap, the loop match must agree with the snapped estimate
    agree_deg: float = 1.5
    max_move_per_snap: float = 1.5  # the optimisation may move no node farther than this times the snap
    max_turn_deg: float = 1.5
    loop_sigma_m: float = 0.02
    loop_sigma_deg: float = 0.5
    rerender_m: float = 0.02      # re-render the map when the optimisation moved a node this far


def submap_nodes(poses, newest: int, p: LoopParams) -> list[int]:
    """Old nodes (at least ``min_gap`` before ``newest``) within ``radius_m`` of it, nearest first,
    at most ``max_nodes``."""
    if newest < p.min_gap:
        return []
    old = np.array(poses[: newest - p.min_gap + 1], dtype=np.float64)
    x, y = poses[newest][0], poses[newest][1]
    d = np.hypot(old[:, 0] - x, old[:, 1] - y)
    idx = np.flatnonzero(d <= p.radius_m)
    return [int(i) for i in idx[np.argsort(d[idx])][: p.max_nodes]]


def match_submap(poses, scans, nodes, newest: int, tracker_factory, p: LoopParams, angle_increment=None):
    """Pose of node ``newest`` in the frame of the submap of ``nodes``, or None.

    The submap is rendered in the frame of the newest node's current estimate (so the prior is the
    identity) by a fresh tracker from ``tracker_factory(grid)`` (same field and sub-cell model as the
    online matcher). Returns ``(measured pose of newest, MatchResult)``: the measured pose is in the
    graph's frame, as the old nodes place it.
    """
    base = poses[newest]
    grid = LogOddsGrid(size_m=2.0 * (p.radius_m + 4.0))
    tr = tracker_factory(grid)
    for k in nodes:
        tr._pose = relative(base, poses[k])
        tr._insert(scans[k])
    ranges = np.asarray(scans[newest], dtype=np.float64)
    pts, _ = scanmatch.scan_points(ranges, tr._inc(ranges), tr.range_min, tr.range_max)
    levels, meta, occ = tr._field_for((0.0, 0.0, 0.0))
    if occ < tr.min_map_cells:
        return None
    res = scanmatch.match(levels, meta, pts, (0.0, 0.0, 0.0), p.search_xy, p.search_th, tr.params,
                          surfels=tr._field[4])
    if not res.accepted or res.score < p.min_score:
        return None
    return compose(base, res.pose), res
