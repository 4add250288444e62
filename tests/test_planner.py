"""agents.costmap and agents.planner: inflation, coarse costs, A* and plan()."""
from __future__ import annotations

import math

import numpy as np

from agents.costmap import coarse_costs
from mapcore.traversability import inflate
from agents.planner import astar, plan
from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta, cell_to_world, world_to_cell

RES = 0.05
RADIUS = 0.2


def room(w_m=6.0, h_m=4.0, value=FREE):
    """A walled rectangle centred on the origin: (grid, meta)."""
    h, w = int(round(h_m / RES)), int(round(w_m / RES))
    g = np.full((h, w), value, dtype=np.int8)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = OCCUPIED
    return g, GridMeta(RES, -w_m / 2, -h_m / 2)


def wall(g, meta, x0, y0, x1, y1):
    """Mark the axis-aligned box [x0, x1] x [y0, y1] occupied."""
    r0, c0 = world_to_cell(meta, x0, y0)
    r1, c1 = world_to_cell(meta, x1, y1)
    g[r0 : r1 + 1, c0 : c1 + 1] = OCCUPIED


def clearance(path, grid, meta):
    """Smallest distance from a path waypoint to an occupied cell centre."""
    rr, cc = np.nonzero(grid == OCCUPIED)
    ox, oy = cell_to_world(meta, rr, cc)
    return min(float(np.min(np.hypot(ox - x, oy - y))) for x, y in path)


def length(path):
    return sum(math.dist(a, b) for a, b in zip(path, path[1:]))


# ------------------------------------------------------------------ costmap
def test_inflate_marks_cells_within_radius():
    g = np.zeros((21, 21), dtype=np.int8)
    g[10, 10] = OCCUPIED
    lethal = inflate(g, 0.1, 0.3)
    assert lethal[10, 13] and lethal[13, 10] and not lethal[10, 14]
    assert lethal[12, 12] and not lethal[13, 13]  # sqrt(8)*0.1 < 0.3 < sqrt(18)*0.1
    assert not inflate(np.zeros((5, 5), np.int8), 0.1, 0.3).any()


def test_coarse_costs_downsample_and_cost_levels():
    g = np.full((40, 40), UNKNOWN, dtype=np.int8)  # 2 x 2 m at 0.05
    g[:, :20] = FREE
    g[5, 5] = OCCUPIED  # a single fine obstacle cell survives downsampling
    g[30, 21] = FREE  # one free fine cell makes its coarse cell free
    cost, cmeta = coarse_costs(g, GridMeta(RES, 0.0, 0.0), robot_radius=0.2, coarse_res=0.1, unknown_cost=3.0)
    assert cost.shape == (20, 20) and cost.dtype == np.float32 and cmeta.resolution == 0.1
    assert np.isinf(cost[2, 2]) and np.isinf(cost[2, 4]) and np.isfinite(cost[2, 5])
    assert cost[2, 5] > 1.0  # in the soft band next to the lethal zone
    assert cost[15, 5] == 1.0 and cost[15, 15] == 3.0
    assert cost[15, 10] == 1.0  # fine cells (30..31, 20..21): one free, three unknown -> free
    assert cost[14, 10] == 3.0 and cost[15, 11] == 3.0  # all-unknown neighbours


# --------------------------------------------------------------------- A*
def test_astar_straight_and_diagonal_optimal():
    cost = np.ones((10, 10), dtype=np.float32)
    p = astar(cost, (0, 0), (0, 9))
    assert p[0] == (0, 0) and p[-1] == (0, 9) and len(p) == 10
    p = astar(cost, (0, 0), (9, 9))
    assert len(p) == 10  # pure diagonal
    assert astar(cost, (3, 3), (3, 3)) == [(3, 3)]


def test_astar_no_corner_cutting_past_lethal_cells():
    cost = np.ones((3, 3), dtype=np.float32)
    cost[0, 1] = cost[1, 0] = np.inf
    assert astar(cost, (0, 0), (1, 1)) is None
    cost[1, 0] = 1.0
    assert astar(cost, (0, 0), (1, 1)) == [(0, 0), (1, 0), (1, 1)]


def test_astar_avoids_expensive_cells_when_detour_is_cheaper():
    cost = np.ones((7, 21), dtype=np.float32)
    cost[1:6, 5:16] = 10.0  # expensive block between start and goal
    p = astar(cost, (3, 0), (3, 20))
    assert all(cost[r, c] == 1.0 for r, c in p)
    cost[1:6, 5:16] = 1.2
    p = astar(cost, (3, 0), (3, 20))
    assert any(cost[r, c] > 1.0 for r, c in p)  # now crossing is cheaper than the detour


def test_astar_rejects_lethal_endpoints():
    cost = np.ones((5, 5), dtype=np.float32)
    cost[4, 4] = np.inf
    assert astar(cost, (0, 0), (4, 4)) is None
    assert astar(cost, (4, 4), (0, 0)) is None
    assert astar(cost, (0, 0), (9, 9)) is None


# ------------------------------------------------------------------- plan
def test_plan_goes_around_a_wall():
    g, meta = room()
    wall(g, meta, -0.05, -2.0, 0.05, 1.0)  # wall from the bottom, gap of 1 m at the top
    start, goal = (-2.0, -1.0), (2.0, -1.0)
    p = plan(g, meta, start, goal, RADIUS)
    assert p is not None
    assert p[0] == start and p[-1] == goal
    assert max(y for _, y in p) > 1.0  # went through the gap
    assert clearance(p[1:-1], g, meta) >= RADIUS  # waypoints stay out of the inflated walls
    assert length(p) > 6.0  # the straight line would be 4 m
    assert all(math.dist(a, b) <= 0.1 * math.sqrt(2) + 1e-6 for a, b in zip(p[1:-2], p[2:-1]))


def test_plan_none_when_goal_enclosed():
    g, meta = room()
    wall(g, meta, 1.0, -0.5, 2.0, -0.45)
    wall(g, meta, 1.0, 0.45, 2.0, 0.5)
    wall(g, meta, 1.0, -0.5, 1.05, 0.5)
    wall(g, meta, 1.95, -0.5, 2.0, 0.5)
    assert plan(g, meta, (-2.0, 0.0), (1.5, 0.0), RADIUS) is None
    assert plan(g, meta, (1.5, 0.0), (-2.0, 0.0), RADIUS) is None  # start enclosed too
    r, c = world_to_cell(meta, 1.0, 0.0)
    g[r - 8 : r + 8, c - 1 : c + 2] = FREE  # open a 0.8 m door in the west side of the box
    assert plan(g, meta, (-2.0, 0.0), (1.5, 0.0), RADIUS) is not None


def test_plan_through_unknown_space_and_past_the_map_edge():
    g, meta = room(value=UNKNOWN)
    g[1:-1, 1:-1] = UNKNOWN
    g[:, -1] = UNKNOWN  # the east wall was never seen
    g[20:60, 5:20] = FREE  # a known patch around the start
    p = plan(g, meta, (-2.3, 0.0), (4.5, 0.0), RADIUS)  # goal 1.5 m beyond the map
    assert p is not None and p[-1] == (4.5, 0.0)
    assert abs(length(p) - 6.8) < 0.3  # straight through unknown


def test_plan_prefers_known_free_over_unknown_at_a_cost():
    g, meta = room(8.0, 4.0)
    r0, r1 = 1, world_to_cell(meta, 0, 1.0)[0]
    _, c0 = world_to_cell(meta, -1.0, 0)
    _, c1 = world_to_cell(meta, 1.0, 0)
    g[r0:r1, c0:c1] = UNKNOWN  # unknown block from the south wall up, free corridor above it
    start, goal = (-3.0, -0.5), (3.0, -0.5)
    around = plan(g, meta, start, goal, RADIUS, unknown_cost=20.0)
    assert max(y for _, y in around) > 1.0
    through = plan(g, meta, start, goal, RADIUS, unknown_cost=1.0)
    assert max(y for _, y in through) < 0.5


def test_plan_snaps_goal_next_to_a_wall():
    g, meta = room()
    goal = (2.95, 0.0)  # 0.05 m from the east wall: lethal
    p = plan(g, meta, (0.0, 0.0), goal, RADIUS)
    assert p is not None and p[-1] != goal
    assert math.dist(p[-1], goal) <= 0.5
    assert clearance([p[-1]], g, meta) >= RADIUS
    g2, meta2 = room()
    wall(g2, meta2, 1.8, -2.0, 3.0, 2.0)  # goal buried 1 m deep inside a wall block
    assert plan(g2, meta2, (0.0, 0.0), (2.8, 0.0), RADIUS) is None


def test_plan_snaps_goal_to_the_reachable_side_of_a_wall():
    g, meta = room()
    wall(g, meta, 0.95, -2.0, 1.0, 2.0)  # thin full-height wall, x in [0.95, 1.0]
    # Goal on the wall; the nearest non-lethal cell could be on either side: must be the start's side.
    p = plan(g, meta, (-2.0, 0.0), (1.0, 0.0), RADIUS)
    assert p is not None and p[-1][0] < 0.95


def test_plan_drives_out_of_inflated_start():
    g, meta = room()
    start = (-2.85, 0.0)  # 0.1 m from the west wall, inside its inflation
    p = plan(g, meta, start, (1.0, 0.0), RADIUS)
    assert p is not None and p[0] == start and p[-1] == (1.0, 0.0)


def house():
    """A 15 x 11 m fully known floor with rooms and doors (like the TurtleBot3 house footprint)."""
    h, w = int(11 / RES), int(15 / RES)
    g = np.zeros((h, w), np.int8)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = OCCUPIED
    for x in (3, 6, 9, 12):
        c = int(x / RES)
        g[:, c] = OCCUPIED
        d = int((2 if x % 6 else 8) / RES)
        g[d : d + 16, c] = FREE
    for y in (4, 7.5):
        r = int(y / RES)
        g[r, :] = OCCUPIED
        for x0 in (1.5, 4.5, 7.5, 10.5, 13.5):
            c = int(x0 / RES)
            g[r, c : c + 16] = FREE
    return g, GridMeta(RES, -7.5, -5.5)


def test_plan_on_a_house_sized_map():
    # Timing of plan() on a house-sized map lives in bench/bench_algorithms.py.
    g, meta = house()
    for start, goal in [((-7.0, -5.0), (7.0, 5.0)), ((-7.0, 5.0), (7.0, -5.0)), ((0.0, 0.0), (-7.0, -5.0))]:
        p = plan(g, meta, start, goal, RADIUS)
        assert p is not None and clearance(p[1:-1], g, meta) >= RADIUS
