"""The evaluation mask's ray casting (world/visibility.py) against the brute force it replaced."""
import math

import numpy as np
import pytest

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta
from mapcore.mapio import load_map
from mapcore.relay_graph import sample_positions
from mapcore.traversability import reachable_free, solid_mask
from world import visibility
from world.scenario import builtin_dir


def brute_force(grid, meta, reachable, range_max=3.5, stride_m=0.25, n_beams=360):
    """The evaluation mask as it was computed before issue 21: every ray marched to full range."""
    solid = solid_mask(grid)
    h, w = solid.shape
    seen = np.zeros((h, w), dtype=bool)
    pos = sample_positions(reachable, meta, stride_m)
    step = 0.5
    n_steps = int(math.ceil(range_max / meta.resolution / step)) + 1
    t = np.arange(n_steps) * step
    ang = np.arange(n_beams) * (2 * math.pi / n_beams)
    dr = np.sin(ang)[:, None] * t[None, :]
    dc = np.cos(ang)[:, None] * t[None, :]
    chunk = max(1, 3_000_000 // (n_beams * n_steps))
    for i in range(0, pos.shape[0], chunk):
        p = pos[i:i + chunk]
        fr = np.floor(p[:, 0, None, None] + 0.5 + dr[None]).astype(np.int32)
        fc = np.floor(p[:, 1, None, None] + 0.5 + dc[None]).astype(np.int32)
        inside = (fr >= 0) & (fr < h) & (fc >= 0) & (fc < w)
        frc, fcc = np.clip(fr, 0, h - 1), np.clip(fc, 0, w - 1)
        blocked = solid[frc, fcc] | ~inside
        before = np.cumsum(blocked, axis=2) - blocked == 0
        keep = before & inside
        seen[frc[keep], fcc[keep]] = True
    return seen


def test_templates_visit_each_cell_once_from_the_start():
    tpls = visibility.ray_templates(70.0, 360)
    assert len(tpls) == 360
    for t in tpls:
        assert tuple(t[0]) == (0, 0)
        assert (np.abs(np.diff(t, axis=0)) <= 1).all()          # neighbours: no cell skipped
        assert (np.diff(t, axis=0) != 0).any(axis=1).all()      # no cell twice in a row
        assert np.hypot(*t[-1]) == pytest.approx(70.0, abs=1.0)
    assert (tpls[0][:, 0] == 0).all() and tpls[0][-1, 1] == 70  # east
    assert (tpls[90][:, 1] == 0).all() and tpls[90][-1, 0] == 70  # north (rows grow with y)


def test_same_mask_as_brute_force_on_the_office():
    grid, meta = load_map(builtin_dir() / "office_map.yaml")
    reach = reachable_free(grid, meta, (11.0, 7.0), 0.2)
    # a coarser stride keeps the brute force to seconds; the casting is the same at any stride
    fast = visibility.visible_cells(grid, meta, reach, range_max=3.5, stride_m=1.0)
    assert fast.sum() > 50_000
    assert np.array_equal(fast, brute_force(grid, meta, reach, range_max=3.5, stride_m=1.0))


def test_same_mask_as_brute_force_near_the_grid_edge_and_in_clutter():
    rng = np.random.default_rng(3)
    g = np.full((90, 120), FREE, dtype=np.int8)   # free up to the grid edge: rays leave the grid
    g[rng.random(g.shape) < 0.03] = OCCUPIED
    g[40:50, 10:100] = UNKNOWN
    g[44:46, 60:64] = FREE
    meta = GridMeta(0.05, -1.0, 2.0)
    reach = ~solid_mask(g)
    for n_beams, rng_m in ((360, 3.5), (90, 1.2)):
        fast = visibility.visible_cells(g, meta, reach, range_max=rng_m, stride_m=0.25, n_beams=n_beams)
        assert np.array_equal(fast, brute_force(g, meta, reach, range_max=rng_m, stride_m=0.25, n_beams=n_beams))


def test_progress_and_empty_input():
    g = np.full((20, 20), FREE, dtype=np.int8)
    meta = GridMeta(0.05, 0.0, 0.0)
    calls = []
    visibility.visible_cells(g, meta, np.ones_like(g, bool), range_max=0.5, n_beams=8,
                             progress=lambda d, t: calls.append((d, t)))
    assert calls == [(i, 8) for i in range(1, 9)]
    assert not visibility.visible_cells(g, meta, np.zeros_like(g, bool)).any()
