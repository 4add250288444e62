"""Global path planning: A* over a coarse costmap (the move_base global planner of the thesis set-up)."""
from __future__ import annotations

import heapq
import math
from array import array

import numpy as np

from agents.costmap import coarse_costs_with_grid
from mapcore.grid import OCCUPIED, UNKNOWN, GridMeta, cell_to_world, world_to_cell
from mapcore.traversability import components8

__all__ = ["astar", "plan"]

_SQRT2 = math.sqrt(2.0)
_OCTILE = _SQRT2 - 1.0


def astar(cost: np.ndarray, start, goal):
    """8-connected A* on a cost grid; returns the cell path ``[(r, c), ...]`` from start to goal or None.

    A step between neighbours a and b costs ``(cost[a] + cost[b]) / 2 * length`` (length 1 or sqrt 2
    cells), non-finite cells are lethal, and a diagonal step is allowed only when both cells it cuts
    past are non-lethal (no corner cutting through walls). The heuristic is the octile distance times
    the smallest cell cost, which keeps it admissible for any positive costs.
    """
    cost = np.asarray(cost)  # the costmap's float32 as it is: a float64 copy would only add to the peak
    h, w = cost.shape
    sr, sc = int(start[0]), int(start[1])
    gr, gc = int(goal[0]), int(goal[1])
    if not (0 <= sr < h and 0 <= sc < w and 0 <= gr < h and 0 <= gc < w):
        return None
    if not (math.isfinite(cost[sr, sc]) and math.isfinite(cost[gr, gc])):
        return None
    if (sr, sc) == (gr, gc):
        return [(sr, sc)]

    # A lethal border means neighbour indices never leave the array, so the inner loop needs no bounds
    # checks; flat Python lists index far faster than numpy scalars.
    w2 = w + 2
    # A costmap holds a few distinct values (13 on the campus), so every cell of the list points at one
    # of a few shared floats rather than a float of its own, and the codes are made from the float32
    # costmap without a padded float copy: a plan across the campus peaked at 21 MiB, 8 of them this list.
    values = np.unique(cost)
    codes = np.full((h + 2, w2), len(values), dtype=np.intp)   # the border: one past the last value
    codes[1:-1, 1:-1] = np.searchsorted(values, cost)
    c = np.array(values.tolist() + [math.inf], dtype=object)[codes.ravel()].tolist()
    del codes
    finite = np.isfinite(cost)
    hmin = float(cost[finite].min()) if finite.any() else 1.0
    hmin = max(hmin, 1e-9)
    hdiag = hmin * _OCTILE

    start_i = (sr + 1) * w2 + (sc + 1)
    goal_i = (gr + 1) * w2 + (gc + 1)
    grow, gcol = gr + 1, gc + 1
    orth = ((1, 1.0), (-1, 1.0), (w2, 1.0), (-w2, 1.0))
    # (offset, length, the two orthogonal cells the diagonal passes between)
    diag = (
        (w2 + 1, _SQRT2, w2, 1),
        (w2 - 1, _SQRT2, w2, -1),
        (-w2 + 1, _SQRT2, -w2, 1),
        (-w2 - 1, _SQRT2, -w2, -1),
    )
    inf = math.inf
    isfinite = math.isfinite
    # Flat arrays rather than dicts: 12 bytes a cell at most, where a search over the whole map would
    # hold a dict entry and a float object per visited cell (about 100 bytes).
    n = len(c)
    g = array("d", [inf]) * n
    g[start_i] = 0.0
    parent = array("i", [-1]) * n
    closed = bytearray(n)
    heap = [(0.0, 0.0, start_i)]
    push, pop = heapq.heappush, heapq.heappop

    def heur(i: int) -> float:
        dr = abs(i // w2 - grow)
        dc = abs(i % w2 - gcol)
        return hmin * (dr if dr > dc else dc) + hdiag * (dc if dr > dc else dr)

    while heap:
        _, gi, i = pop(heap)
        if closed[i]:
            continue
        if i == goal_i:
            break
        closed[i] = 1
        ci = c[i]
        for off, length in orth:
            j = i + off
            cj = c[j]
            if closed[j] or not isfinite(cj):
                continue
            ng = gi + 0.5 * (ci + cj) * length
            if ng < g[j]:
                g[j] = ng
                parent[j] = i
                push(heap, (ng + heur(j), ng, j))
        for off, length, o1, o2 in diag:
            j = i + off
            cj = c[j]
            if closed[j] or not isfinite(cj) or not isfinite(c[i + o1]) or not isfinite(c[i + o2]):
                continue
            ng = gi + 0.5 * (ci + cj) * length
            if ng < g[j]:
                g[j] = ng
                parent[j] = i
                push(heap, (ng + heur(j), ng, j))
    else:
        return None

    path = []
    i = goal_i
    while i != -1:
        path.append((i // w2 - 1, i % w2 - 1))
        i = parent[i]
    path.reverse()
    return path


def _window(grid: np.ndarray, meta: GridMeta, points, margin_m: float, factor: int):
    """Fine-grid window covering the known cells, the given points and a margin, padded with UNKNOWN.

    The window may extend past the map, because unknown space is traversable (allow_unknown); its
    corner is aligned to whole coarse cells of the map so coarse cells never straddle the map origin.
    """
    res = meta.resolution
    xs = [p[0] for p in points]
    ys = [p[1] for p in points]
    if grid.size:
        known = grid != UNKNOWN
        rows = np.flatnonzero(known.any(axis=1))
        if rows.size:
            cols = np.flatnonzero(known.any(axis=0))
            xs += [meta.origin_x + cols[0] * res, meta.origin_x + (cols[-1] + 1) * res]
            ys += [meta.origin_y + rows[0] * res, meta.origin_y + (rows[-1] + 1) * res]
    c0 = math.floor((min(xs) - margin_m - meta.origin_x) / res)
    c1 = math.ceil((max(xs) + margin_m - meta.origin_x) / res)
    r0 = math.floor((min(ys) - margin_m - meta.origin_y) / res)
    r1 = math.ceil((max(ys) + margin_m - meta.origin_y) / res)
    c0 -= c0 % factor
    r0 -= r0 % factor
    win = np.full((r1 - r0, c1 - c0), UNKNOWN, dtype=np.int8)
    h, w = grid.shape
    sr0, sr1 = max(r0, 0), min(r1, h)
    sc0, sc1 = max(c0, 0), min(c1, w)
    if sr1 > sr0 and sc1 > sc0:
        win[sr0 - r0 : sr1 - r0, sc0 - c0 : sc1 - c0] = grid[sr0:sr1, sc0:sc1]
    wmeta = GridMeta(res, meta.origin_x + c0 * res, meta.origin_y + r0 * res)
    return win, wmeta


def _disc(shape, meta: GridMeta, x: float, y: float, radius: float):
    """Row/col index arrays and distances (m) of the cells whose centres lie within radius of (x, y)."""
    res = meta.resolution
    r, c = world_to_cell(meta, x, y)
    k = int(math.ceil(radius / res)) + 1
    rr, cc = np.mgrid[max(0, r - k) : min(shape[0], r + k + 1), max(0, c - k) : min(shape[1], c + k + 1)]
    wx, wy = cell_to_world(meta, rr, cc)
    d = np.hypot(wx - x, wy - y)
    keep = d <= radius + 1e-9
    return rr[keep], cc[keep], d[keep]


def plan(
    grid: np.ndarray,
    meta: GridMeta,
    start_xy,
    goal_xy,
    robot_radius: float,
    window_margin_m: float = 3.0,
    coarse_res: float = 0.1,
    unknown_cost: float = 3.0,
    snap_radius: float = 0.5,
    escape_cost: float = 5.0,
):
    """Plan a collision-free path on a ternary grid; world waypoints ``[(x, y), ...]`` or None.

    Builds the coarse costmap (agents.costmap) on a window over the known area, the start, the goal and
    ``window_margin_m``, so unknown space is traversable at ``unknown_cost`` like move_base with
    allow_unknown. If the robot stands in inflated space (it drifted near a wall), those inflated cells
    within robot_radius of it get ``escape_cost`` so it can drive out; real obstacle cells stay lethal.
    If the goal cell is lethal, or cannot be reached from the start, the goal snaps to the nearest
    reachable non-lethal cell within ``snap_radius`` (frontier points often sit next to walls). The
    first waypoint is start_xy; the last is goal_xy, or the snapped cell's centre.
    """
    grid = np.asarray(grid)
    sx, sy = float(start_xy[0]), float(start_xy[1])
    gx, gy = float(goal_xy[0]), float(goal_xy[1])
    factor = max(1, int(round(coarse_res / meta.resolution)))
    margin = max(window_margin_m, snap_radius + robot_radius)
    win, wmeta = _window(grid, meta, [(sx, sy), (gx, gy)], margin, factor)
    cost, cmeta, coarse = coarse_costs_with_grid(win, wmeta, robot_radius, coarse_res, unknown_cost)

    s = world_to_cell(cmeta, sx, sy)
    if not math.isfinite(cost[s]):
        rr, cc, _ = _disc(cost.shape, cmeta, sx, sy, robot_radius)
        esc = ~np.isfinite(cost[rr, cc]) & (coarse[rr, cc] != OCCUPIED)
        cost[rr[esc], cc[esc]] = escape_cost
        # The robot's own cell must be usable even if the map put an obstacle under it (noise).
        cost[s] = escape_cost

    # Connected components of traversable space (8-connectivity is a superset of the A* moves, since
    # A* forbids corner cutting), so an enclosed goal is rejected without a full A* search.
    labels = components8(np.isfinite(cost))
    start_label = labels[s]

    g = world_to_cell(cmeta, gx, gy)
    snapped = False
    if labels[g] != start_label:
        rr, cc, d = _disc(cost.shape, cmeta, gx, gy, snap_radius)
        ok = labels[rr, cc] == start_label
        if not ok.any():
            return None
        k = int(np.argmin(np.where(ok, d, np.inf)))
        g = (int(rr[k]), int(cc[k]))
        snapped = True

    cells = astar(cost, s, g)
    if cells is None:
        return None
    rows = np.array([p[0] for p in cells])
    cols = np.array([p[1] for p in cells])
    xs, ys = cell_to_world(cmeta, rows, cols)
    pts = [(float(x), float(y)) for x, y in zip(np.atleast_1d(xs), np.atleast_1d(ys))]
    pts[0] = (sx, sy)
    end = pts[-1] if snapped else (gx, gy)
    if len(pts) == 1:
        pts.append(end)
    else:
        pts[-1] = end
    return pts
