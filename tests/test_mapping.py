"""agents.mapping.LogOddsGrid: a robot in a square room maps its walls and inside."""
from __future__ import annotations

import math

import numpy as np

from agents.mapping import LogOddsGrid
from bench.common import room_scan
from mapcore.grid import FREE, OCCUPIED, UNKNOWN, cell_to_world, world_to_cell

HALF = 2.02  # room walls at x, y = +-HALF (off the cell boundaries of a 0.05 m grid)
INC = 2 * math.pi / 360


def cell_value(grid, meta, x, y):
    r, c = world_to_cell(meta, x, y)
    return grid[r, c]


def test_grid_is_centred_on_the_start():
    m = LogOddsGrid(size_m=10.0, resolution=0.05)
    assert m.logodds.shape == (200, 200) and m.logodds.dtype == np.float32
    assert world_to_cell(m.meta, 0.0, 0.0) == (100, 100)
    assert m.known_bbox() is None
    grid, _ = m.crop_known()
    assert grid.shape == (0, 0)
    assert (m.to_grid() == UNKNOWN).all()


def test_square_room_walls_occupied_inside_free():
    rng = np.random.default_rng(1)
    m = LogOddsGrid()
    for pose in [(0.0, 0.0, 0.0), (0.5, -0.4, 1.0), (-0.6, 0.5, 2.5), (0.3, 0.7, -1.2)]:
        for _ in range(3):
            m.update(pose, room_scan(pose, HALF, noise=0.01, rng=rng), INC)
    grid = m.to_grid()
    meta = m.meta
    ts = np.linspace(-1.8, 1.8, 37)
    for t in ts:  # every wall cell along the four walls
        for x, y in [(HALF, t), (-HALF, t), (t, HALF), (t, -HALF)]:
            assert cell_value(grid, meta, x, y) == OCCUPIED, (x, y)
    inside = [cell_value(grid, meta, x, y) for x in ts[2:-2] for y in ts[2:-2]]
    assert all(v == FREE for v in inside)
    for x, y in [(2.5, 0.0), (0.0, -2.6), (-3.0, 1.0)]:  # behind the walls: never seen
        assert cell_value(grid, meta, x, y) == UNKNOWN
    r0, r1, c0, c1 = m.known_bbox()
    x0, y0 = cell_to_world(meta, r0, c0)
    x1, y1 = cell_to_world(meta, r1, c1)
    assert abs(x0 + HALF) < 0.06 and abs(x1 - HALF) < 0.06
    assert abs(y0 + HALF) < 0.06 and abs(y1 - HALF) < 0.06


def test_crop_known_keeps_world_positions():
    m = LogOddsGrid()
    pose = (0.2, 0.1, 0.3)
    m.update(pose, room_scan(pose, HALF), INC)
    full = m.to_grid()
    crop, cmeta = m.crop_known(margin=3)
    r0, r1, c0, c1 = m.known_bbox()
    assert crop.shape == (r1 - r0 + 7, c1 - c0 + 7)
    assert (crop[3:-3, 3:-3] == full[r0 : r1 + 1, c0 : c1 + 1]).all()
    assert (crop[:3] == UNKNOWN).all()
    for x, y in [(HALF, 0.3), (0.5, 0.5), (-1.0, -HALF)]:
        assert cell_value(crop, cmeta, x, y) == cell_value(full, m.meta, x, y)


def test_inf_beams_clear_to_range_max_without_hits():
    m = LogOddsGrid()
    m.update((0.0, 0.0, 0.0), np.full(360, np.inf), INC, range_max=3.5)
    grid = m.to_grid()
    assert not (grid == OCCUPIED).any()
    assert cell_value(grid, m.meta, 3.3, 0.01) == FREE
    assert cell_value(grid, m.meta, 0.01, -3.3) == FREE
    assert cell_value(grid, m.meta, 3.7, 0.01) == UNKNOWN


def test_one_update_per_cell_per_beam_and_clamping():
    m = LogOddsGrid()
    ranges = np.full(360, np.nan)
    ranges[0] = 1.0  # a single beam along +x
    m.update((0.0, 0.0, 0.0), ranges, INC)
    row = m.logodds[world_to_cell(m.meta, 0.0, 0.01)[0]]
    vals = np.unique(row[row != 0])
    assert set(np.round(vals, 5)) == {np.float32(-0.4).round(5), np.float32(0.85).round(5)}
    assert (row == np.float32(0.85)).sum() == 1  # exactly the end cell
    for _ in range(20):
        m.update((0.0, 0.0, 0.0), ranges, INC)
    assert m.logodds.max() <= 4.0 + 1e-6 and m.logodds.min() >= -4.0 - 1e-6
    assert math.isclose(float(m.logodds.max()), 4.0, rel_tol=1e-6)
