"""Traversability, 8-connected Dijkstra distance fields, paths and coarse waypoints."""
import heapq
import math

import numpy as np

from bench.common import doored_walls_grid
from mapcore.geodesic import DistanceField, coarse_path, distance_field
from mapcore.traversability import traversable
from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta, cell_to_world

SQ2 = math.sqrt(2)


def plain_dijkstra(passable, src, res, corner_cutting=False):
    """Independent heap Dijkstra for checking."""
    h, w = passable.shape
    dist = np.full((h, w), np.inf)
    dist[src] = 0.0
    heap = [(0.0, src)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if not (dr or dc):
                    continue
                rr, cc = r + dr, c + dc
                if not (0 <= rr < h and 0 <= cc < w) or not passable[rr, cc]:
                    continue
                if dr and dc and not corner_cutting and not (passable[r + dr, c] and passable[r, c + dc]):
                    continue
                nd = d + res * (SQ2 if dr and dc else 1.0)
                if nd < dist[rr, cc] - 1e-12:
                    dist[rr, cc] = nd
                    heapq.heappush(heap, (nd, (rr, cc)))
    return dist


def test_traversable_clearance_and_unknown():
    g = np.full((11, 11), FREE, np.int8)
    g[5, 5] = OCCUPIED
    g[0, :] = UNKNOWN
    t = traversable(g, 0.05, 0.1)
    assert not t[0].any()                      # unknown is never traversable
    assert not t[5, 5]
    assert not t[5, 7]                         # exactly 0.1 m away: not farther than the radius
    assert not t[6, 6]                         # 0.0707 m
    assert t[5, 8] and t[7, 7]                 # 0.15 m, 0.1414 m
    assert t[1, 1]
    # Radius in metres, not cells: at a coarser resolution the same radius blocks fewer cells.
    t2 = traversable(g, 0.1, 0.1)
    assert not t2[5, 6] and t2[5, 7] and t2[6, 6]


def test_traversable_without_obstacles_is_free_space():
    g = np.full((4, 5), FREE, np.int8)
    g[0, 0] = UNKNOWN
    assert np.array_equal(traversable(g, 0.05, 0.3), g == FREE)


def test_open_grid_distances_are_octile():
    p = np.ones((30, 40), bool)
    f = distance_field(p, (3, 4), 0.05)
    rr, cc = np.mgrid[0:30, 0:40]
    dr, dc = np.abs(rr - 3), np.abs(cc - 4)
    expect = 0.05 * (np.maximum(dr, dc) - np.minimum(dr, dc) + SQ2 * np.minimum(dr, dc))
    assert np.allclose(f.dist, expect)
    assert f.source == (3, 4) and f.dist[3, 4] == 0.0


def test_matches_plain_dijkstra_on_random_grids():
    rng = np.random.default_rng(3)
    for trial in range(40):
        h, w = (int(v) for v in rng.integers(2, 18, 2))
        p = rng.random((h, w)) > rng.uniform(0.1, 0.5)
        src = (int(rng.integers(h)), int(rng.integers(w)))
        p[src] = True
        cut = bool(trial % 2)
        f = distance_field(p, src, 0.1, corner_cutting=cut)
        ref = plain_dijkstra(p, src, 0.1, corner_cutting=cut)
        assert np.array_equal(np.isinf(f.dist), np.isinf(ref))
        fin = np.isfinite(ref)
        assert np.allclose(f.dist[fin], ref[fin])


def test_wall_detour_and_unreachable():
    p = np.ones((10, 10), bool)
    p[5, :9] = False                           # wall with a gap at column 9
    p[8:, 0:2] = False
    p[9, 0] = True                             # enclosed pocket: (9,0) touches only blocked cells
    f = distance_field(p, (0, 0), 1.0)
    assert math.isinf(f.dist[9, 0])
    assert f.path_to_source((9, 0)) == []
    # Going around the wall is longer than straight through.
    assert f.dist[9, 5] > 9.0
    path = f.path_to_source((9, 5))
    assert path[0] == (9, 5) and path[-1] == (0, 0)
    for (r0, c0), (r1, c1) in zip(path, path[1:]):
        assert max(abs(r0 - r1), abs(c0 - c1)) == 1
        assert p[r1, c1]
    assert (5, 9) in path
    steps = sum(SQ2 if (a[0] != b[0] and a[1] != b[1]) else 1.0 for a, b in zip(path, path[1:]))
    assert math.isclose(steps, f.dist[9, 5])


def test_no_corner_cutting_by_default():
    p = np.ones((3, 3), bool)
    p[0, 1] = p[1, 0] = False                  # (0,0) reaches (1,1) only by squeezing past a corner
    p[2, :] = False
    p[:, 2] = False
    f = distance_field(p, (0, 0), 1.0)
    assert math.isinf(f.dist[1, 1])
    f2 = distance_field(p, (0, 0), 1.0, corner_cutting=True)
    assert math.isclose(f2.dist[1, 1], SQ2)


def test_unpassable_source_seeds_from_nearest_passable():
    p = np.zeros((5, 5), bool)
    p[4, 4] = p[4, 3] = True
    f = distance_field(p, (0, 0), 0.5)
    assert f.source == (4, 3)
    assert f.dist[4, 3] == 0.0 and math.isclose(f.dist[4, 4], 0.5)
    empty = distance_field(np.zeros((3, 3), bool), (1, 1), 0.5)
    assert empty.source is None and np.isinf(empty.dist).all()
    assert empty.path_to_source((1, 1)) == []


def test_path_to_source_of_source_is_itself():
    f = distance_field(np.ones((4, 4), bool), (2, 1), 0.1)
    assert f.path_to_source((2, 1)) == [(2, 1)]
    assert isinstance(f, DistanceField)


def test_400x300_field_reaches_most_cells():
    # Timing of this case lives in bench/bench_algorithms.py.
    g = doored_walls_grid()
    trav = traversable(g, 0.05, 0.0)
    f = distance_field(trav, (150, 200), 0.05)
    assert np.isfinite(f.dist).sum() > 0.8 * trav.sum()


def test_coarse_path_spacing_and_ends():
    meta = GridMeta(0.05, -1.0, 2.0)
    cells = [(0, c) for c in range(21)]        # 1.0 m straight along +x
    wp = coarse_path(cells, meta, spacing_m=0.5)
    xs = [x for x, _ in wp]
    assert np.allclose(xs, [-0.975, -0.475, 0.025])
    assert wp[0] == cell_to_world(meta, 0, 0) and wp[-1] == cell_to_world(meta, 0, 20)
    # Ends always included, even when the last step is short.
    wp2 = coarse_path(cells[:13], meta, spacing_m=0.5)
    assert wp2[0] == cell_to_world(meta, 0, 0) and wp2[-1] == cell_to_world(meta, 0, 12)
    assert len(wp2) == 3
    assert coarse_path([], meta) == []
    assert coarse_path([(3, 4)], meta) == [cell_to_world(meta, 3, 4)]


def test_coarse_path_follows_a_real_path():
    p = np.ones((40, 40), bool)
    p[20, :35] = False
    f = distance_field(p, (0, 0), 0.1)
    path = f.path_to_source((39, 0))
    wp = coarse_path(path, GridMeta(0.1, 0.0, 0.0), spacing_m=0.5)
    assert wp[0] == (0.05, 3.95) and wp[-1] == (0.05, 0.05)
    gaps = [math.dist(a, b) for a, b in zip(wp, wp[1:])]
    assert max(gaps) <= 0.5 + 0.15
    # Spacing overshoots by at most one diagonal step, so the count is bounded below too.
    assert len(wp) >= f.dist[39, 0] / (0.5 + 0.1 * SQ2)


def test_coarse_distances_reach_the_same_cells_and_stay_within_a_block_of_the_exact_drive():
    """The relay tree's travel costs (mapcore/geodesic.py coarse_distances_at) on the house: the same
    cells reachable as the exact search, each drive within two blocks' diagonal of the exact one."""
    from mapcore.geodesic import coarse_distances_at, distances_from
    from world.scenario import load_scenario
    sc = load_scenario("house")
    passable = traversable(sc.grid, sc.meta.resolution, 0.2)
    rr, cc = np.nonzero(passable)
    rng = np.random.default_rng(3)
    starts = [(rr[i], cc[i]) for i in rng.choice(rr.size, 4, replace=False)]
    at = np.column_stack([rr, cc])[rng.choice(rr.size, 3000, replace=False)]
    blocked = np.argwhere(~passable)[:50]  # not passable: never a finite drive
    exact = distances_from(passable, starts, sc.meta.resolution)[:, at[:, 0], at[:, 1]]
    coarse = coarse_distances_at(passable, starts, sc.meta.resolution, np.vstack([at, blocked]))
    assert np.array_equal(np.isfinite(exact), np.isfinite(coarse[:, :len(at)]))
    assert np.isinf(coarse[:, len(at):]).all()
    ok = np.isfinite(exact)
    err = np.abs(coarse[:, :len(at)][ok] - exact[ok])
    assert err.max() <= 2 * 2 * SQ2 * sc.meta.resolution + 1e-9  # 0.28 m; measured 0.15 m
    assert np.median(err) < 0.05
