"""Frontier extraction (Algorithm 5): hand-made cases with known answers, and the vectorised
``extract`` against the literal ``extract_reference`` on many small grids."""
import numpy as np

from mapcore.frontiers import Frontier, extract, extract_reference, frontier_mask, select_points
from mapcore.grid import FREE, OCCUPIED, UNKNOWN

U, F, O = UNKNOWN, FREE, OCCUPIED


def parse(text: str) -> np.ndarray:
    """'.' free, '#' occupied, '?' unknown. The first text line is the top row (highest row index)."""
    lut = {".": F, "#": O, "?": U}
    rows = [[lut[ch] for ch in line.strip()] for line in text.strip().splitlines()]
    return np.flipud(np.array(rows, np.int8))


def cellset(f: Frontier):
    return {tuple(map(int, rc)) for rc in f.cells}


def assert_same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.size == y.size == len(x.cells)
        assert np.array_equal(x.cells, y.cells)
        assert x.mean == y.mean
        assert x.point == y.point


def both(grid, src, min_size=1):
    ref = extract_reference(grid, src, min_size)
    fast = extract(grid, src, min_size)
    assert_same(fast, ref)
    return fast


# -------------------------------------------------------------------------------- hand-made cases

def test_single_free_cell_gives_its_four_neighbours():
    g = np.full((5, 5), U, np.int8)
    g[2, 2] = F
    fs = both(g, (2, 2))
    assert len(fs) == 1
    # Diagonal unknown cells have no FREE 4-neighbour, so they are not frontier cells, but the four
    # 4-neighbours are 8-connected to each other and form one frontier.
    assert cellset(fs[0]) == {(1, 2), (2, 1), (2, 3), (3, 2)}
    assert fs[0].size == 4
    assert fs[0].mean == (2.0, 2.0)
    # All four are at distance 1 from the mean: tie goes to the smallest flat index.
    assert fs[0].point == (1, 2)


def test_frontier_mask_uses_4_neighbours():
    g = np.full((3, 3), U, np.int8)
    g[1, 1] = F
    m = frontier_mask(g)
    assert m.sum() == 4 and not m[0, 0] and m[0, 1] and not m[1, 1]


def test_thin_wall_blocks_the_search():
    g = parse("""
        ?????????
        ?...#...?
        ?...#...?
        ?...#...?
        ?????????
    """)
    fs = both(g, (2, 1))
    cells = set().union(*map(cellset, fs))
    assert cells  # the left room's frontier is found
    assert all(c <= 4 for _, c in cells)
    # The right room's own frontier (its right side) is not reachable through the wall.
    assert (2, 8) not in cells and (0, 6) not in cells


def test_diagonal_gap_is_passable():
    # The free cells touch only diagonally through the wall: the 8-connected search goes through.
    g = parse("""
        ??????????
        ?....#...?
        ?....#...?
        ?...#....?
        ?...#....?
        ??????????
    """)
    fs = both(g, (1, 1))
    cells = set().union(*map(cellset, fs))
    assert (2, 9) in cells and (3, 9) in cells


def test_unreachable_island_is_ignored():
    g = parse("""
        ???????????
        ?...######?
        ?...#????#?
        ?...#?..?#?
        ?...#????#?
        ?...######?
        ???????????
    """)
    fs = both(g, (1, 1))
    cells = set().union(*map(cellset, fs))
    # The unknown cells around the island inside the box are frontier cells but not reachable.
    assert (3, 5) not in cells and (3, 8) not in cells and (4, 6) not in cells
    # From inside the island, those are exactly what is found.
    fs_island = both(g, (3, 6))
    assert set().union(*map(cellset, fs_island)) == {(3, 5), (3, 8), (2, 6), (2, 7), (4, 6), (4, 7)}


def test_frontier_touching_an_island_is_taken_whole():
    # One strip of unknown cells borders the reachable room (left) and an unreachable island (right).
    # The inner search follows frontier cells, not free space, so it collects the island's side too.
    g = parse("""
        #######
        #..?..#
        #..?..#
        #..?..#
        #######
    """)
    fs = both(g, (2, 1))
    assert len(fs) == 1
    assert cellset(fs[0]) == {(1, 3), (2, 3), (3, 3)}
    g2 = parse("""
        #########
        #..?#?..#
        #..?#?..#
        #..?#?..#
        #########
    """)
    fs2 = both(g2, (2, 1))
    # With a wall column between them the strips are two cells apart: only the left one is found.
    assert [cellset(f) for f in fs2] == [{(1, 3), (2, 3), (3, 3)}]
    g3 = parse("""
        ########
        #..??..#
        #..??..#
        #..??..#
        ########
    """)
    fs3 = both(g3, (2, 1))
    # Two-wide strip: both columns are frontier cells, 8-connected, and the right one borders the
    # unreachable island only.
    assert [cellset(f) for f in fs3] == [{(r, c) for r in (1, 2, 3) for c in (3, 4)}]


def test_wide_unknown_band_separates_frontiers():
    g = parse("""
        #########
        #..???..#
        #..???..#
        #########
    """)
    fs = both(g, (1, 1))
    # Column 4 is unknown with no FREE 4-neighbour, so the two frontier strips are not connected.
    assert [cellset(f) for f in fs] == [{(1, 3), (2, 3)}]


def test_min_size_and_sort_order():
    g = parse("""
        ?????????????
        ?...........?
        ?.#########.?
        ?.#??#????#.?
        ?.#..#....#.?
        ?.#..#....#.?
        ?.#.##.####.?
        ?...........?
        ?????????????
    """)
    fs = both(g, (1, 1), min_size=1)
    sizes = [f.size for f in fs]
    assert sizes == sorted(sizes, reverse=True)
    assert len(fs) == 3
    # Outer ring (all around), then the 4-cell room frontier, then the 2-cell one.
    assert fs[1].size == 4 and cellset(fs[1]) == {(5, 6), (5, 7), (5, 8), (5, 9)}
    assert fs[2].size == 2 and cellset(fs[2]) == {(5, 3), (5, 4)}
    fs3 = both(g, (1, 1), min_size=3)
    assert [f.size for f in fs3] == sizes[:2]
    assert both(g, (1, 1), min_size=10**6) == []


def test_equal_sizes_tie_broken_by_smallest_flat_index():
    g = parse("""
        #######
        #?...?#
        #######
    """)
    fs = both(g, (1, 3))
    assert [f.size for f in fs] == [1, 1]
    assert [f.point for f in fs] == [(1, 1), (1, 5)]


def test_source_not_free_uses_nearest_free_cell():
    g = parse("""
        ##########
        #..?#...?#
        ##########
    """)
    # (1, 4) is a wall; (1, 3) is unknown, so the nearest free cell is (1, 5) in the right room.
    fs = both(g, (1, 4))
    assert [cellset(f) for f in fs] == [{(1, 8)}]
    # Source outside the grid, on the left.
    fs = both(g, (1, -3))
    assert [cellset(f) for f in fs] == [{(1, 3)}]


def test_no_free_cell_returns_empty():
    g = np.full((4, 4), U, np.int8)
    g[0, 0] = O
    assert extract(g, (1, 1), 1) == [] and extract_reference(g, (1, 1), 1) == []


def test_curved_frontier_point_is_a_frontier_cell():
    # An L-shaped frontier: its mean is not a frontier cell, the point must be.
    g = parse("""
        ??????
        ?.....
        ?.....
        ?.....
    """)
    fs = both(g, (0, 3))
    assert len(fs) == 1
    f = fs[0]
    pts = cellset(f)
    assert f.point in pts
    mr, mc = f.mean
    d = [(r - mr) ** 2 + (c - mc) ** 2 for r, c in pts]
    assert (f.point[0] - mr) ** 2 + (f.point[1] - mc) ** 2 == min(d)


# -------------------------------------------------------------------------------- equivalence

def random_grid(rng, h, w):
    kind = rng.integers(3)
    if kind == 0:
        p = rng.dirichlet([1, 1, 1])
        return rng.choice(np.array([U, F, O], np.int8), size=(h, w), p=p)
    g = np.full((h, w), F, np.int8)
    if kind == 1:
        # Rooms: walls on random rows/columns with random gaps, then unknown blotches.
        for _ in range(rng.integers(1, 5)):
            if rng.random() < 0.5:
                g[rng.integers(h), :] = O
            else:
                g[:, rng.integers(w)] = O
        holes = rng.random((h, w)) < 0.15
        g[holes & (g == O)] = F
        for _ in range(rng.integers(1, 6)):
            r, c = rng.integers(0, h), rng.integers(0, w)
            g[r:r + rng.integers(1, 6), c:c + rng.integers(1, 6)] = U
    else:
        # Mostly unknown with scattered free blobs (many islands) and walls.
        g[:] = U
        for _ in range(rng.integers(1, 8)):
            r, c = rng.integers(0, h), rng.integers(0, w)
            g[r:r + rng.integers(1, 7), c:c + rng.integers(1, 7)] = F
        g[rng.random((h, w)) < 0.1] = O
    return g


def test_extract_matches_reference_on_random_grids():
    rng = np.random.default_rng(12345)
    n_nonempty = 0
    for _ in range(600):
        h, w = (int(v) for v in rng.integers(1, 25, 2))
        g = random_grid(rng, h, w)
        src = (int(rng.integers(-2, h + 2)), int(rng.integers(-2, w + 2)))
        ms = int(rng.integers(0, 5))
        ref = extract_reference(g, src, ms)
        fast = extract(g, src, ms)
        assert_same(fast, ref)
        n_nonempty += bool(ref)
        # No cell in two frontiers, every cell is a frontier cell.
        allc = np.concatenate([f.cells for f in fast]) if fast else np.zeros((0, 2), int)
        assert len({tuple(c) for c in allc}) == len(allc)
        if len(allc):
            assert frontier_mask(g)[allc[:, 0], allc[:, 1]].all()
    assert n_nonempty > 300  # the cases are not trivially empty


def test_extract_matches_reference_on_a_larger_map():
    rng = np.random.default_rng(7)
    g = np.full((120, 160), F, np.int8)
    g[::20, :] = O
    g[:, ::25] = O
    for r in range(0, 120, 20):
        for c in range(0, 160, 25):
            g[r, c + 5:c + 12] = F
            g[r + 6:r + 12, c] = F
    for _ in range(40):
        r, c = rng.integers(0, 120), rng.integers(0, 160)
        g[r:r + rng.integers(2, 15), c:c + rng.integers(2, 15)] = U
    fast = both(g, (10, 12), min_size=3)
    assert len(fast) > 10


def test_outputs_are_well_formed():
    g = parse("""
        ?????
        ?...?
        ?????
    """)
    (f,) = extract(g, (1, 2), 1)
    assert f.cells.dtype.kind == "i" and f.cells.shape == (f.size, 2)
    assert isinstance(f.point[0], int) and isinstance(f.mean[0], float)


# -------------------------------------------------------------------------------- select_points

def test_select_points_repicks_reachable_cell_and_drops_unreachable():
    g = parse("""
        ???????
        ?.....?
        ?.....?
        ?.....?
        ???????
    """)
    (f,) = extract(g, (2, 3), 1)
    assert f.point in cellset(f)
    trav = np.zeros(g.shape, bool)
    trav[1, 5] = True  # only the lower-right corner region of the room is traversable
    (s,) = select_points([f], trav)
    # Candidates: the frontier cells 8-adjacent to (1, 5); (0, 6) is not a frontier cell (its only
    # free neighbour is diagonal).
    cand = [c for c in cellset(f) if max(abs(c[0] - 1), abs(c[1] - 5)) <= 1]
    assert set(cand) == {(0, 4), (0, 5), (1, 6), (2, 6)}
    # Mean is (2, 3): (0, 4) is at d2 = 5, (0, 5) at 8, (1, 6) at 10, (2, 6) at 9.
    assert f.mean == (2.0, 3.0)
    assert s.point == (0, 4)
    # Pure: the input frontier keeps its point; cells, size and mean are carried over.
    assert f.point == (0, 3)
    assert s.size == f.size and s.mean == f.mean
    assert np.array_equal(s.cells, f.cells)
    assert select_points([f], np.zeros(g.shape, bool)) == []


def test_select_points_keeps_order_and_point_when_already_reachable():
    g = parse("""
        #########
        #?.....?#
        #?.....?#
        #########
    """)
    fs = extract(g, (1, 4), 1)
    trav = g == F
    out = select_points(fs, trav)
    assert [f.point for f in out] == [f.point for f in fs]
    assert [cellset(f) for f in out] == [cellset(f) for f in fs]
