"""Getting out of a teammate's way.

Robots share a 1 m corridor badly: a robot parked as a relay blocks whoever must pass. Each moving robot
beacons the next few metres of its path; an idle robot that stands on a teammate's upcoming path moves to
the nearest refuge clear of it, waits until the way is clear, and goes back to its post.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mapcore.grid import FREE, GridMeta, cell_to_world, world_to_cell
from mapcore.traversability import components8, inflate

CONFLICT_M = 0.6  # standing this close to a teammate's upcoming path blocks it
REFUGE_CLEAR_M = 0.75  # a refuge keeps at least this far from every upcoming path
SEARCH_M = 4.0


@dataclass
class Mate:
    """A teammate as heard in its beacon, in this robot's frame."""

    id: int
    x: float
    y: float
    moving: bool
    path: list = field(default_factory=list)  # upcoming waypoints [(x, y), ...]
    speed: float = 0.0   # m/s, from its beacon
    drift_m: float = 0.0  # its travel since its last full scan match, from its beacon
    t_est: float = 0.0    # sim time of the beaconed estimate
    heading: float = 0.0  # its beaconed direction of travel, this robot's frame


def in_the_way(xy, mates: list[Mate], conflict_m: float = CONFLICT_M) -> bool:
    """True if ``xy`` lies on (within ``conflict_m`` of) a moving teammate's upcoming path."""
    for m in mates:
        if not m.moving:
            continue
        for px, py in m.path:
            if math.hypot(px - xy[0], py - xy[1]) < conflict_m:
                return True
    return False


def within(wx: np.ndarray, wy: np.ndarray, points, radius: float, res: float, inclusive: bool = False) -> np.ndarray:
    """Which cells of a window (cell centres ``wx``, ``wy``, a regular grid of spacing ``res``) lie
    closer than ``radius`` to any of ``points`` (``inclusive``: or at exactly ``radius``). Each point
    only looks at the block of cells around it, not at the whole window."""
    out = np.zeros(wx.shape, bool)
    if not points or wx.size == 0:
        return out
    x0, y0 = float(wx[0, 0]), float(wy[0, 0])
    n = int(math.ceil(radius / res)) + 1
    h, w = wx.shape
    for px, py in points:
        c, r = int(round((px - x0) / res)), int(round((py - y0) / res))
        ra, rb, ca, cb = max(r - n, 0), min(r + n + 1, h), max(c - n, 0), min(c + n + 1, w)
        if ra >= rb or ca >= cb:
            continue
        d = np.hypot(wx[ra:rb, ca:cb] - px, wy[ra:rb, ca:cb] - py)
        out[ra:rb, ca:cb] |= (d <= radius) if inclusive else (d < radius)
    return out


def near(mates: list[Mate], xy, reach_m: float) -> list[Mate]:
    """The teammates that stand, or will drive, within ``reach_m`` of ``xy``: the only ones a refuge
    search around ``xy`` must keep clear of (checking every teammate grew with the team)."""
    out = []
    for m in mates:
        if math.hypot(m.x - xy[0], m.y - xy[1]) < reach_m or any(
                math.hypot(px - xy[0], py - xy[1]) < reach_m for px, py in m.path):
            out.append(m)
    return out


def refuge(grid: np.ndarray, meta: GridMeta, xy, mates: list[Mate], robot_radius: float,
           clear_m: float = REFUGE_CLEAR_M, search_m: float = SEARCH_M):
    """The nearest known-free cell reachable from ``xy`` that keeps ``clear_m`` from every moving
    teammate's path and from every teammate; None if there is none within ``search_m``."""
    mates = near(mates, xy, search_m * math.sqrt(2) + clear_m)
    res = meta.resolution
    r, c = world_to_cell(meta, xy[0], xy[1])
    n = int(search_m / res)
    r0, r1 = max(r - n, 0), min(r + n + 1, grid.shape[0])
    c0, c1 = max(c - n, 0), min(c + n + 1, grid.shape[1])
    if not (r0 <= r < r1 and c0 <= c < c1):
        return None
    win = grid[r0:r1, c0:c1]
    ok = (win == FREE) & ~inflate(win, res, robot_radius + 0.02)
    # teammates' bodies block the way: a refuge behind the one we yield to is out of reach
    wr, wc = np.mgrid[r0:r1, c0:c1]
    wx_all, wy_all = cell_to_world(meta, wr, wc)
    body = 2 * robot_radius + 0.05
    ok &= ~within(wx_all, wy_all, [(m.x, m.y) for m in mates], body, res, inclusive=True)
    ok[r - r0, c - c0] = True  # the robot stands here, even if the map says it is tight
    labels = components8(ok)
    reach = labels == labels[r - r0, c - c0]
    rows, cols = np.nonzero(reach)
    if rows.size == 0:
        return None
    wx, wy = wx_all[rows, cols], wy_all[rows, cols]
    points = [(m.x, m.y) for m in mates] + [pt for m in mates if m.moving for pt in m.path]
    keep = ~within(wx_all, wy_all, points, clear_m, res)[rows, cols]
    if not keep.any():
        return None
    d = np.hypot(wx - xy[0], wy - xy[1])
    d[~keep] = np.inf
    i = int(np.argmin(d))
    return (float(wx[i]), float(wy[i]))


def upcoming(path, pose, ahead_m: float = 2.5, step: int = 3) -> list:
    """The waypoints of ``path`` within ``ahead_m`` beyond the one nearest ``pose`` (every ``step``-th)."""
    if not path:
        return []
    pts = np.asarray(path, dtype=float)
    i = int(np.argmin(np.hypot(pts[:, 0] - pose[0], pts[:, 1] - pose[1])))
    out, run = [tuple(pts[i])], 0.0
    for j in range(i + 1, len(pts)):
        run += float(np.hypot(*(pts[j] - pts[j - 1])))
        if run > ahead_m:
            break
        if (j - i) % step == 0 or j == len(pts) - 1:
            out.append(tuple(pts[j]))
    return out
