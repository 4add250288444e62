"""Robot coordination: choosing a frontier point (thesis Algorithm 6) and the backup choice (Algorithm 7).

Robot k of the hierarchy receives (FrontierList, PassDownPathList) from robot k-1, calls ``choose`` and
passes the returned ``Choice.frontiers`` and ``Choice.passdown`` to robot k+1. Radio hops are Euclidean
distances (the thesis's radio reaches through walls); only the backup choice uses the collision-free
path that central computed for each frontier point.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["FrontierPoint", "Choice", "choose", "backup", "relay_poses"]

# A PassDownPathList pose names a frontier point; poses travel as floats through messages and frame
# transforms, so they are matched within a small distance rather than exactly.
MATCH_TOL = 0.05
_EPS = 1e-9


@dataclass
class FrontierPoint:
    """A frontier point in the common frame (Algorithm 5 output, ranked by its position in the list).

    ``path`` is central's coarse collision-free path from the point to the source, ``geo_dist`` its
    length in metres; both are None/empty when central could not compute them.
    """

    x: float
    y: float
    size: int
    geo_dist: float | None = None
    path: list[tuple[float, float]] = field(default_factory=list)


@dataclass
class Choice:
    """A robot's decision and the lists it hands to the next robot of the hierarchy.

    kind: 'passdown' (took the first PassDownPathList pose), 'direct' (a frontier point in radio range
    of the source), 'relay' (a frontier point reached through a chain of frontier points that the robots
    below will occupy), 'backup' (Algorithm 7 fireline) or 'start' (nothing qualified: go back to the
    start pose). chosen_index is the chosen point's index in the FrontierList this robot received.
    """

    pose: tuple[float, float]
    kind: str
    frontiers: list[FrontierPoint]
    passdown: list[tuple[float, float]]
    chosen_index: int | None = None
    passdown_kinds: list[str] = field(default_factory=list)  # what each pass-down pose is, if planned centrally


def _xy(p) -> tuple[float, float]:
    return float(p[0]), float(p[1])


def _match(frontiers: list[FrontierPoint], pose, tol: float = MATCH_TOL) -> int | None:
    """Index of the frontier point nearest to pose if it lies within tol, else None."""
    best, best_d = None, tol + _EPS
    for i, f in enumerate(frontiers):
        d = math.hypot(f.x - pose[0], f.y - pose[1])
        if d <= best_d:
            best, best_d = i, d
    return best


def choose(
    frontiers,
    passdown,
    source,
    r: float,
    robots_below: int,
    start_pose,
    w_r: float = 1.0,
    w_n: float = 1.0,
    passdown_kinds=(),
) -> Choice:
    """Algorithm 6 (Choose Frontier Point). The inputs are not modified.

    1. If PassDownPathList is not empty, take (dequeue) its first pose, erase that pose from the
       FrontierList when it is one of its points, and return.
    2. Else a point is valid if a chain of frontier points leads from it to the source with every hop
       <= r and at most ``robots_below`` relay points (the neighbours of a point are the other frontier
       points within r). The first valid point in list order is chosen. Its PassDownPathList is the
       optimal chain, minimising g = sum over the chain's points (candidate and relays) of
       w_r * rank + w_n * 1 with rank = index in the FrontierList: high-ranked relays, few robots.
       The relays are ordered from the candidate toward the source, so the next robot takes the relay
       next to the candidate.
    3. If no point is valid, fall back to Algorithm 7 (``backup``).
    """
    frontiers = list(frontiers)
    passdown = [_xy(p) for p in passdown]
    kinds = [str(k) for k in passdown_kinds]
    if passdown:
        pose = passdown[0]
        idx = _match(frontiers, pose)
        if idx is not None:
            del frontiers[idx]
        # a centrally planned post (the relay tree, greedy) keeps the kind central gave it
        return Choice(pose, kinds[0] if kinds else "passdown", frontiers, passdown[1:], idx, kinds[1:])

    n = len(frontiers)
    max_relays = max(0, int(robots_below))
    if n == 0 or r <= 0:
        return backup(frontiers, source, r, robots_below, start_pose)
    src = np.asarray(_xy(source))
    pts = np.array([(f.x, f.y) for f in frontiers], dtype=float)
    adj = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1]) <= r + _EPS
    np.fill_diagonal(adj, False)
    weight = w_r * np.arange(n, dtype=float) + w_n

    # Hop-limited Bellman-Ford toward the source. best[h][j] = least summed weight of the relay points
    # on a chain from j to the source with at most h relays (j's own weight is left out: it is the same
    # for every chain of candidate j, so it cannot change which chain is optimal).
    best = [np.where(np.hypot(pts[:, 0] - src[0], pts[:, 1] - src[1]) <= r + _EPS, 0.0, np.inf)]
    via = [np.full(n, -1)]
    for _ in range(max_relays):
        prev = best[-1]
        through = np.where(adj, weight[None, :] + prev[None, :], np.inf)
        k = np.argmin(through, axis=1)  # ties go to the lowest index, the higher-ranked relay
        val = through[np.arange(n), k]
        better = val < prev  # strict, so a chain with fewer relays wins a tie
        best.append(np.where(better, val, prev))
        via.append(np.where(better, k, -1))
        if not better.any():
            break  # no chain got cheaper; more hops cannot help either

    final = best[-1]
    valid = np.flatnonzero(np.isfinite(final))
    if valid.size == 0:
        return backup(frontiers, source, r, robots_below, start_pose)

    i = int(valid[0])
    relays: list[int] = []
    j, h = i, len(best) - 1
    while h > 0:
        if via[h][j] < 0:  # level h did not improve on level h-1 for j
            h -= 1
            continue
        j = int(via[h][j])
        relays.append(j)
        h -= 1
    chosen = frontiers[i]
    rest = frontiers[:i] + frontiers[i + 1 :]
    pd = [(float(pts[k, 0]), float(pts[k, 1])) for k in relays]
    return Choice((float(chosen.x), float(chosen.y)), "relay" if relays else "direct", rest, pd, i)


def relay_poses(path, r: float) -> list[tuple[float, float]]:
    """Relay poses along a polyline so that every hop is at most r (Algorithm 7, "find relay poses").

    With L the path length, m = ceil(L / r) - 1 poses sit at equal arc-length spacing L / (m + 1)
    measured from the path's first point (the chosen frontier point) toward its last (the source), and
    are returned in that order. A hop's straight-line length never exceeds its arc length, so hops are
    <= r. Uses the fewest robots the spacing allows.
    """
    if r <= 0:
        raise ValueError("radio range r must be positive")
    pts = np.asarray([_xy(p) for p in path], dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return []
    seg = np.hypot(np.diff(pts[:, 0]), np.diff(pts[:, 1]))
    along = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(along[-1])
    m = max(0, math.ceil(total / r - 1e-9) - 1)
    if m == 0:
        return []
    s = np.arange(1, m + 1) * (total / (m + 1))
    xs = np.interp(s, along, pts[:, 0])
    ys = np.interp(s, along, pts[:, 1])
    return [(float(x), float(y)) for x, y in zip(xs, ys)]


def backup(frontiers, source, r: float, robots_below: int, start_pose) -> Choice:
    """Algorithm 7 (Backup Choice, the "fireline"). The inputs are not modified.

    Frontier points are taken in list order. A point qualifies when its collision-free path length
    ``geo_dist`` is known and < (robots_below + 1) * r: this robot plus the robots below can span that
    many hops. The first that qualifies is chosen and erased from the FrontierList, and relay poses
    along its path (``relay_poses``, point first, source last) become the PassDownPathList, ordered from
    the point toward the source. A point without a stored path uses the straight line to the source.
    If none qualifies, the pose is ``start_pose`` and the PassDownPathList is empty (kind 'start').
    """
    frontiers = list(frontiers)
    limit = (max(0, int(robots_below)) + 1) * r
    if r > 0:
        for i, f in enumerate(frontiers):
            if f.geo_dist is None or not f.geo_dist < limit:
                continue
            path = f.path if len(f.path) >= 2 else [(f.x, f.y), _xy(source)]
            relays = relay_poses(path, r)
            if len(relays) > robots_below:
                # The stored path is longer than geo_dist claims; the robots below could not cover it.
                continue
            rest = frontiers[:i] + frontiers[i + 1 :]
            return Choice((float(f.x), float(f.y)), "backup", rest, relays, i)
    return Choice(_xy(start_pose), "start", frontiers, [], None)
