"""Map merging with known start poses: votes, extents, and round trips through robot frames."""
import math

import numpy as np
import pytest

from central.merge import merge_known
from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta


def robot_map(world, wmeta, crop, pose, res, origin_shift=(0.0, 0.0)):
    """What a robot whose start pose is ``pose`` (world frame) would hold for the world cells in
    ``crop`` = (r0, r1, c0, c1): a grid in its own frame at ``res``, origin shifted off-lattice."""
    r0, r1, c0, c1 = crop
    tx, ty, th = pose
    c, s = math.cos(th), math.sin(th)
    xw = wmeta.origin_x + np.array([c0, c1, c0, c1]) * wmeta.resolution
    yw = wmeta.origin_y + np.array([r0, r0, r1, r1]) * wmeta.resolution
    # World -> robot frame: p_r = R^T (p_w - t).
    xr = c * (xw - tx) + s * (yw - ty)
    yr = -s * (xw - tx) + c * (yw - ty)
    ox = math.floor(xr.min() / res) * res - 2 * res + origin_shift[0] * res
    oy = math.floor(yr.min() / res) * res - 2 * res + origin_shift[1] * res
    w = int(math.ceil((xr.max() - ox) / res)) + 3
    h = int(math.ceil((yr.max() - oy) / res)) + 3
    meta = GridMeta(res, ox, oy)
    cc, rr = np.meshgrid(np.arange(w), np.arange(h))
    px = ox + (cc + 0.5) * res
    py = oy + (rr + 0.5) * res
    wx = c * px - s * py + tx
    wy = s * px + c * py + ty
    wc = np.floor((wx - wmeta.origin_x) / wmeta.resolution).astype(int)
    wr = np.floor((wy - wmeta.origin_y) / wmeta.resolution).astype(int)
    inside = (wr >= r0) & (wr < r1) & (wc >= c0) & (wc < c1)
    g = np.full((h, w), UNKNOWN, np.int8)
    g[inside] = world[wr[inside], wc[inside]]
    return g, meta


def to_world_grid(merged, mmeta, wmeta, shape):
    """Re-index a merged map (same resolution, lattice-aligned) onto the world map's cells."""
    dc = round((mmeta.origin_x - wmeta.origin_x) / wmeta.resolution)
    dr = round((mmeta.origin_y - wmeta.origin_y) / wmeta.resolution)
    assert math.isclose(mmeta.origin_x, wmeta.origin_x + dc * wmeta.resolution, abs_tol=1e-6)
    assert math.isclose(mmeta.origin_y, wmeta.origin_y + dr * wmeta.resolution, abs_tol=1e-6)
    out = np.full(shape, UNKNOWN, np.int8)
    h, w = merged.shape
    r0, c0 = max(0, dr), max(0, dc)
    r1, c1 = min(shape[0], dr + h), min(shape[1], dc + w)
    out[r0:r1, c0:c1] = merged[r0 - dr:r1 - dr, c0 - dc:c1 - dc]
    # Nothing known may fall outside the world map.
    inner = np.zeros(merged.shape, bool)
    inner[r0 - dr:r1 - dr, c0 - dc:c1 - dc] = True
    assert (merged[~inner] == UNKNOWN).all()
    return out


def known_crop_mask(shape, *crops):
    m = np.zeros(shape, bool)
    for r0, r1, c0, c1 in crops:
        m[r0:r1, c0:c1] = True
    return m


def test_two_rotated_crops_reproduce_the_house_exactly(shared_map):
    world, wmeta = shared_map("aws_small_house")
    rows = np.flatnonzero((world != UNKNOWN).any(1))
    cols = np.flatnonzero((world != UNKNOWN).any(0))
    rm, cm = (rows[0] + rows[-1]) // 2, (cols[0] + cols[-1]) // 2
    crop_a = (rows[0], rm + 20, cols[0], cols[-1] + 1)          # lower part, overlapping
    crop_b = (rm - 20, rows[-1] + 1, cols[0] + 15, cols[-1] + 1)  # upper part, overlapping
    # A: same resolution, rotated a quarter turn, off-lattice origin. B: finer, rotated 0.7 rad,
    # different origin. Both robot frames differ from the world frame.
    pose_a = (1.3, -2.1, math.pi / 2)
    pose_b = (-3.7, 0.9, 0.7)
    ga, ma = robot_map(world, wmeta, crop_a, pose_a, 0.05, origin_shift=(0.3, 0.6))
    gb, mb = robot_map(world, wmeta, crop_b, pose_b, 0.025, origin_shift=(0.45, 0.2))
    assert ma.resolution == 0.05 and mb.resolution == 0.025
    merged, mmeta = merge_known([(ga, ma, pose_a), (gb, mb, pose_b)])
    assert merged.dtype == np.int8
    assert mmeta.resolution == 0.05                              # the first map's resolution
    back = to_world_grid(merged, mmeta, wmeta, world.shape)
    covered = known_crop_mask(world.shape, crop_a, crop_b)
    assert np.array_equal(back[covered], world[covered])
    assert (back[~covered] == UNKNOWN).all()
    # The merged grid covers the known extent with only a small margin.
    kr = np.flatnonzero((merged != UNKNOWN).any(1))
    kc = np.flatnonzero((merged != UNKNOWN).any(0))
    assert kr[0] <= 4 and merged.shape[0] - 1 - kr[-1] <= 4
    assert kc[0] <= 4 and merged.shape[1] - 1 - kc[-1] <= 4


def test_same_resolution_generic_rotation_within_boundary_tolerance(shared_map):
    world, wmeta = shared_map("aws_small_house")
    crop = (150, 330, 140, 360)
    pose = (0.37, -1.21, -2.3)
    g, m = robot_map(world, wmeta, crop, pose, 0.05, origin_shift=(0.5, 0.1))
    merged, mmeta = merge_known([(g, m, pose)])
    back = to_world_grid(merged, mmeta, wmeta, world.shape)
    # Two nearest-neighbour resamplings at one resolution can shift a class boundary by a cell, so a
    # mismatch is allowed only where the original has the merged value within two cells.
    inner = np.zeros(world.shape, bool)
    inner[crop[0] + 2:crop[1] - 2, crop[2] + 2:crop[3] - 2] = True
    bad = inner & (back != world)
    assert bad.sum() < 0.05 * inner.sum()
    for r, c in zip(*np.nonzero(bad)):
        window = world[r - 2:r + 3, c - 2:c + 3]
        assert (window == back[r, c]).any()
    # Far from the crop everything is unknown.
    outer = ~known_crop_mask(world.shape, (crop[0] - 3, crop[1] + 3, crop[2] - 3, crop[3] + 3))
    assert (back[outer] == UNKNOWN).all()


def test_coarse_map_with_own_origin_upsampled(shared_map):
    world, wmeta = shared_map("aws_small_house")
    # A robot map at 0.1 m, made by taking every other world cell, in a frame shifted by whole
    # world cells and a half turn. Merged at 0.05 m, each output cell must show its coarse cell.
    coarse = world[200:300:2, 180:320:2].copy()
    cmeta = GridMeta(0.1, 4.0, -6.0)
    pose = (0.55, 0.25, math.pi)
    merged, mmeta = merge_known([(coarse, cmeta, pose)], resolution=0.05)
    assert mmeta.resolution == 0.05
    # Expected: output centre (x, y) -> robot point p = R^T ((x, y) - t) -> coarse cell.
    h, w = merged.shape
    cc, rr = np.meshgrid(np.arange(w), np.arange(h))
    x = mmeta.origin_x + (cc + 0.5) * 0.05
    y = mmeta.origin_y + (rr + 0.5) * 0.05
    px, py = -(x - pose[0]), -(y - pose[1])
    col = np.floor((px - cmeta.origin_x) / 0.1).astype(int)
    row = np.floor((py - cmeta.origin_y) / 0.1).astype(int)
    ok = (row >= 0) & (row < coarse.shape[0]) & (col >= 0) & (col < coarse.shape[1])
    expect = np.full(merged.shape, UNKNOWN, np.int8)
    expect[ok] = coarse[row[ok], col[ok]]
    assert np.array_equal(merged, expect)
    # The known area is 2x2 output cells per coarse known cell.
    assert (merged != UNKNOWN).sum() == 4 * (coarse != UNKNOWN).sum()
    # Where it landed: the robot-frame box [4, 11] x [-6, -1] turned by pi and moved by t.
    xs = x[merged != UNKNOWN]
    assert xs.min() > pose[0] - 11.0 - 0.05 and xs.max() < pose[0] - 4.0 + 0.05


def test_votes():
    meta = GridMeta(1.0, 0.0, 0.0)
    ident = (0.0, 0.0, 0.0)

    def one(*values):
        maps = [(np.array([[v, FREE]], np.int8), meta, ident) for v in values]
        merged, mm = merge_known(maps)
        # The map's second cell is FREE in every map, so the extent always spans both cells.
        r, c = int(round((0.5 - mm.origin_y) - 0.5)), int(round((0.5 - mm.origin_x) - 0.5))
        return merged[r, c]

    assert one(OCCUPIED, FREE) == OCCUPIED                  # tie goes to occupied
    assert one(FREE, FREE, OCCUPIED) == FREE
    assert one(OCCUPIED, OCCUPIED, FREE) == OCCUPIED
    assert one(UNKNOWN, OCCUPIED) == OCCUPIED
    assert one(UNKNOWN, FREE) == FREE
    assert one(UNKNOWN, UNKNOWN) == UNKNOWN


def test_translation_and_extent():
    meta = GridMeta(0.5, -1.0, -1.0)
    g = np.full((4, 4), UNKNOWN, np.int8)
    g[1, 2] = OCCUPIED                         # robot-frame cell centre (0.25, -0.25)
    merged, mm = merge_known([(g, meta, (10.0, 20.0, 0.0))])
    assert mm.resolution == 0.5
    # Only the known cell spans the extent: [10, 10.5] x [19.5, 20] plus the margin.
    assert merged.shape == (5, 5)
    assert math.isclose(mm.origin_x, 9.0) and math.isclose(mm.origin_y, 18.5)
    assert (merged == OCCUPIED).sum() == 1 and merged[2, 2] == OCCUPIED
    assert (merged == FREE).sum() == 0


def test_empty_inputs():
    meta = GridMeta(0.05, 0.0, 0.0)
    merged, mm = merge_known([(np.full((3, 3), UNKNOWN, np.int8), meta, (1.0, 2.0, 0.3))])
    assert merged.shape == (0, 0) and mm.resolution == 0.05
    merged, mm = merge_known([], resolution=0.1)
    assert merged.shape == (0, 0) and mm.resolution == 0.1
    with pytest.raises(ValueError):
        merge_known([])
