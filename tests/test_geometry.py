
import numpy as np
import pytest

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta
from world.geometry import boundary_segments, rect_edges, solid_mask, walls_from_grid


def rasterise(rects, meta, shape):
    """Count how many rectangles cover each cell of the padded grid (shape + 2)."""
    res = meta.resolution
    cover = np.zeros((shape[0] + 2, shape[1] + 2), dtype=int)
    for xmin, ymin, xmax, ymax in rects:
        c0 = int(round((xmin - meta.origin_x) / res)) + 1
        c1 = int(round((xmax - meta.origin_x) / res)) + 1
        r0 = int(round((ymin - meta.origin_y) / res)) + 1
        r1 = int(round((ymax - meta.origin_y) / res)) + 1
        cover[r0:r1, c0:c1] += 1
    return cover


def assert_exact_cover(grid, meta, unknown_is_solid=True):
    rects = walls_from_grid(grid, meta, unknown_is_solid)
    assert rects.dtype == np.float64 and rects.shape[1] == 4
    assert np.all(rects[:, 2] > rects[:, 0]) and np.all(rects[:, 3] > rects[:, 1])
    cover = rasterise(rects, meta, grid.shape)
    np.testing.assert_array_equal(cover, solid_mask(grid, unknown_is_solid).astype(int))
    return rects


META = GridMeta(0.5, -1.0, 2.0)


def test_small_grid_exact_cover_and_border():
    g = np.zeros((4, 5), dtype=np.int8)
    g[1:3, 1:3] = OCCUPIED          # a 2x2 block: one rectangle
    g[3, 4] = UNKNOWN
    rects = assert_exact_cover(g, META)
    # 2x2 block + the unknown cell merged with the border or alone + 4 border pieces at most.
    assert len(rects) <= 7
    assert any(np.allclose(r, [-0.5, 2.5, 0.5, 3.5]) for r in rects)
    # The border lies one cell outside the grid on every side.
    assert rects[:, 0].min() == pytest.approx(-1.5) and rects[:, 2].max() == pytest.approx(2.0)
    assert rects[:, 1].min() == pytest.approx(1.5) and rects[:, 3].max() == pytest.approx(4.5)


def test_unknown_not_solid():
    g = np.full((3, 3), UNKNOWN, dtype=np.int8)
    g[1, 1] = OCCUPIED
    rects = assert_exact_cover(g, META, unknown_is_solid=False)
    assert any(np.allclose(r, [-0.5, 2.5, 0.0, 3.0]) for r in rects)
    all_solid = walls_from_grid(g, META, unknown_is_solid=True)
    assert len(all_solid) == 1  # the whole padded block is one rectangle
    np.testing.assert_allclose(all_solid[0], [-1.5, 1.5, 1.0, 4.0])


def test_empty_grid_is_only_border():
    rects = assert_exact_cover(np.zeros((6, 6), dtype=np.int8), META)
    assert len(rects) == 4


def test_vertical_merge_keeps_rects_few():
    g = np.zeros((50, 50), dtype=np.int8)
    g[5:45, 10:12] = OCCUPIED       # a tall wall: one rectangle, not 40
    g[20, 5:40] = OCCUPIED
    rects = assert_exact_cover(g, META)
    assert len(rects) <= 4 + 4


def test_random_grids_exact_cover():
    rng = np.random.default_rng(3)
    for _ in range(20):
        g = rng.choice(np.array([UNKNOWN, FREE, OCCUPIED], dtype=np.int8), size=rng.integers(1, 30, 2))
        assert_exact_cover(g, META, True)
        assert_exact_cover(g, META, False)


def test_real_map_cover(shared_map):
    # Timing of walls_from_grid on a 600 x 600 grid lives in bench/bench_algorithms.py.
    g, meta = shared_map("aws_small_house")
    rects = assert_exact_cover(g, meta)
    assert len(rects) < 1000


def test_rect_edges_ccw():
    edges = rect_edges(np.array([[0.0, 0.0, 2.0, 1.0], [5.0, 5.0, 6.0, 7.0]]))
    assert edges.shape == (8, 4)
    np.testing.assert_allclose(edges[:4], [[0, 0, 2, 0], [2, 0, 2, 1], [2, 1, 0, 1], [0, 1, 0, 0]])
    # Counter-clockwise: the centre is on the left of every edge.
    for k, centre in ((0, (1.0, 0.5)), (1, (5.5, 6.0))):
        e = edges[4 * k:4 * k + 4]
        cross = (e[:, 2] - e[:, 0]) * (centre[1] - e[:, 1]) - (e[:, 3] - e[:, 1]) * (centre[0] - e[:, 0])
        assert np.all(cross > 0)


def test_boundary_segments_solid_on_left():
    rng = np.random.default_rng(5)
    g = rng.choice(np.array([UNKNOWN, FREE, OCCUPIED], dtype=np.int8), size=(25, 30), p=[0.1, 0.7, 0.2])
    meta = GridMeta(0.1, 0.3, -0.2)
    segs = boundary_segments(g, meta)
    mask = solid_mask(g)

    def solid_at(x, y):
        r = int(np.floor((y - meta.origin_y) / meta.resolution)) + 1
        c = int(np.floor((x - meta.origin_x) / meta.resolution)) + 1
        return mask[r, c]

    eps = 0.25 * meta.resolution
    for x0, y0, x1, y1 in segs:
        length = np.hypot(x1 - x0, y1 - y0)
        assert length > 0
        nx, ny = -(y1 - y0) / length, (x1 - x0) / length   # left normal
        # Every cell along the segment has solid on the left and free on the right.
        n_cells = int(round(length / meta.resolution))
        for i in range(n_cells):
            f = (i + 0.5) / n_cells
            mx, my = x0 + f * (x1 - x0), y0 + f * (y1 - y0)
            assert solid_at(mx + eps * nx, my + eps * ny)
            assert not solid_at(mx - eps * nx, my - eps * ny)
    # Total length equals the number of solid/non-solid cell faces.
    faces = np.count_nonzero(mask[1:] != mask[:-1]) + np.count_nonzero(mask[:, 1:] != mask[:, :-1])
    total = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]).sum()
    assert total == pytest.approx(faces * meta.resolution)
