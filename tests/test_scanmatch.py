"""agents.scanmatch: offset recovery, the quality gate, and robustness to a robot crossing the scan.

The matcher runs with the robots' tuning (``MatchParams()``), and the sub-cell model comes from the
robots' tracker (``PoseTracker(grid)``), unless a test says which setting it changes and why.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from agents import scanmatch as sm
from agents.mapping import LogOddsGrid
from mapcore.grid import GridMeta
from world.lidar import Lidar


def rect(x0, y0, x1, y1):
    """A closed box outline as wall segments."""
    return [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]


ROOM = rect(-2.5, -1.8, 3.1, 2.2) + rect(0.8, 0.5, 1.4, 1.0)  # a room with a box in it
TRUE = (0.1, -0.2, 0.3)


def mapped(segments, pose, scans=2, seed=0):
    """A LogOddsGrid built from ``scans`` noisy scans at ``pose``, plus a fresh scan and the lidar."""
    lidar = Lidar(segments)
    rng = np.random.default_rng(seed)
    grid = LogOddsGrid(size_m=24.0)
    for _ in range(scans):
        grid.update(pose, lidar.scan(pose, rng=rng))
    return grid, lidar, rng


def pyramid(grid, side_aware):
    if side_aware:
        f = sm.directional_fields(grid.logodds, grid.resolution, 0.05, grid.occ_threshold, grid.free_threshold)
    else:
        f = sm.likelihood_field(grid.logodds, grid.resolution, 0.05, grid.occ_threshold)
    return sm.build_pyramid(f, 3)


def err(pose, truth):
    dth = math.remainder(pose[2] - truth[2], 2 * math.pi)
    return math.hypot(pose[0] - truth[0], pose[1] - truth[1]), abs(math.degrees(dth))


@pytest.mark.parametrize("side_aware", [False, True])
@pytest.mark.parametrize("off", [(0.3, 0.0, 10.0), (0.0, -0.3, -10.0), (-0.21, 0.21, 10.0)])
def test_recovers_known_offset(side_aware, off):
    grid, lidar, rng = mapped(ROOM, TRUE)
    pts, _ = sm.scan_points(lidar.scan(TRUE, rng=rng))
    prior = (TRUE[0] + off[0], TRUE[1] + off[1], TRUE[2] + math.radians(off[2]))
    res = sm.match(pyramid(grid, side_aware), grid.meta, pts, prior)
    assert res.accepted and res.reason == "ok"
    e_xy, e_deg = err(res.pose, TRUE)
    assert e_xy < 0.02 and e_deg < 0.5, (e_xy, e_deg)
    assert res.score > 0.6 and res.n_points > 300
    assert np.all(np.isfinite(res.covariance)) and np.all(np.linalg.eigvalsh(res.hessian) > 0)


def test_pyramid_levels_bound_the_finer_blocks():
    rng = np.random.default_rng(3)
    f = rng.random((37, 41)).astype(np.float32)
    levels = sm.build_pyramid(f, 3)
    for lv, p in enumerate(levels):
        s = 1 << lv
        for r, c in [(0, 0), (5, 7), (30, 36), (36, 40)]:
            assert p[r, c] == f[r:r + s, c:c + s].max()


def test_gate_refuses_a_degenerate_corridor():
    walls = [(-10.0, -0.6, 10.0, -0.6), (10.0, 0.6, -10.0, 0.6)]  # 20 m long, no end within 3.5 m
    truth = (0.0, 0.1, 0.2)
    grid, lidar, rng = mapped(walls, truth, scans=3)
    pts, _ = sm.scan_points(lidar.scan(truth, rng=rng))
    prior = (0.2, 0.05, 0.25)  # off along the corridor, across it and in heading
    res = sm.match(pyramid(grid, True), grid.meta, pts, prior)
    assert not res.accepted and res.reason == "degenerate"
    free = res.free_dirs[:, 0] / np.linalg.norm(res.free_dirs[:, 0])
    assert abs(free[0]) > 0.99  # the unconstrained direction is along the corridor (x)
    # The constrained pose keeps the prior along the corridor and corrects across it and in heading.
    cx, cy, cth = res.constrained_pose
    assert abs(cx - prior[0]) < 0.01
    assert abs(cy - truth[1]) < 0.01 and abs(math.degrees(cth - truth[2])) < 0.5


def test_gate_refuses_few_points_and_low_score():
    grid, lidar, rng = mapped(ROOM, TRUE)
    pts, _ = sm.scan_points(lidar.scan(TRUE, rng=rng))
    pyr = pyramid(grid, True)
    few = sm.match(pyr, grid.meta, pts[:20], TRUE)
    assert not few.accepted and few.reason == "few_points" and few.constrained_pose == TRUE
    # A scan from a different room shape matches nothing here.
    other = Lidar(rect(-1.0, -4.0, 1.0, 4.0)).scan(TRUE, rng=rng)
    p2, _ = sm.scan_points(other)
    low = sm.match(pyr, grid.meta, p2, TRUE)
    assert not low.accepted and low.reason == "low_score"
    empty = sm.build_pyramid(np.zeros((50, 50), np.float32), 3)
    assert sm.match(empty, grid.meta, pts, TRUE).reason == "no_map"


def test_robot_crossing_the_scan_does_not_break_the_match():
    grid, lidar, rng = mapped(ROOM, TRUE)
    # Two robots (0.2 m discs) right in front of the lidar, hiding a good share of the beams.
    others = [(TRUE[0] + 0.6 * math.cos(TRUE[2]), TRUE[1] + 0.6 * math.sin(TRUE[2]), 0.2),
              (TRUE[0] - 0.7, TRUE[1] + 0.5, 0.2)]
    scan = lidar.scan(TRUE, others, rng=rng)
    clean = lidar.ranges(TRUE)
    assert np.sum(np.abs(scan - clean) > 0.1) > 40
    pts, _ = sm.scan_points(scan)
    prior = (TRUE[0] + 0.25, TRUE[1] - 0.15, TRUE[2] - math.radians(8))
    res = sm.match(pyramid(grid, True), grid.meta, pts, prior)
    assert res.accepted, res.reason
    e_xy, e_deg = err(res.pose, TRUE)
    assert e_xy < 0.02 and e_deg < 0.5, (e_xy, e_deg)


def test_scan_points_drop_nan_inf_and_short():
    r = np.full(360, np.inf, dtype=np.float32)
    r[0], r[90], r[180], r[270] = 1.0, np.nan, 0.05, 2.0
    pts, idx = sm.scan_points(r)
    assert idx.tolist() == [0, 270]
    assert np.allclose(pts, [[1.0, 0.0], [0.0, -2.0]], atol=1e-6)


def test_normals_of_a_straight_wall():
    x = np.linspace(-1, 1, 41)
    pts = np.column_stack([x, np.full_like(x, 1.5)])
    n = sm.scan_normals(pts)
    ok = np.isfinite(n[:, 0])
    assert ok[3:-3].all()
    assert np.allclose(np.abs(n[ok, 1]), 1.0, atol=1e-6)


def _tracker_field(grid, pose, scans):
    """The tracker's own field and sub-cell model after inserting ``scans`` at ``pose``."""
    from agents.slam import PoseTracker
    tr = PoseTracker(grid)
    tr._pose = pose
    for s in scans:
        tr._insert(s)
    levels, meta, _, surfels = tr._field_for(pose)
    return levels, meta, surfels


def _corridor_field(walls, truth, seed=0):
    """The tracker's field and sub-cell model from 3 scans at ``truth``, and a fresh scan's points."""
    lidar = Lidar(walls)
    rng = np.random.default_rng(seed)
    grid = LogOddsGrid(size_m=24.0)
    levels, meta, surf = _tracker_field(grid, truth, [lidar.scan(truth, rng=rng) for _ in range(3)])
    pts, _ = sm.scan_points(lidar.scan(truth, rng=rng))
    return levels, meta, surf, pts


def test_subcell_refinement_removes_the_grid_alignment_bias():
    # A room 2.4 deg off the grid axes maps as a staircase; the bilinear field alone pulls the heading
    # and position toward the grid. The sub-cell point-to-line finish recovers the true pose.
    tilt = math.radians(2.4)
    c, s = math.cos(tilt), math.sin(tilt)

    def rot(seg):
        x0, y0, x1, y1 = seg
        return (c * x0 - s * y0, s * x0 + c * y0, c * x1 - s * y1, s * x1 + c * y1)

    walls = [rot(w) for w in rect(-1.2, -1.4, 3.3, 1.1) + rect(1.5, 0.2, 1.9, 0.5)]
    lidar = Lidar(walls)
    rng = np.random.default_rng(5)
    pose0 = (0.0, 0.0, 0.0)
    grid = LogOddsGrid(size_m=24.0)
    levels, meta, surf = _tracker_field(grid, pose0, [lidar.scan(pose0, rng=rng) for _ in range(2)])
    assert surf is not None
    worst_plain, worst_sub = 0.0, 0.0
    for truth in [(0.37, 0.21, 0.4), (-0.33, -0.41, -0.9), (1.13, 0.52, 2.0)]:
        pts, _ = sm.scan_points(lidar.scan(truth, rng=rng))
        plain = sm.match(levels, meta, pts, truth)
        sub = sm.match(levels, meta, pts, truth, surfels=surf)
        worst_plain = max(worst_plain, err(plain.pose, truth)[0])
        worst_sub = max(worst_sub, err(sub.pose, truth)[0])
        assert err(sub.pose, truth)[0] < 0.006 and err(sub.pose, truth)[1] < 0.15, err(sub.pose, truth)
    assert worst_sub < worst_plain


def test_degenerate_corridor_keeps_the_heading_free():
    # In a corridor the constrained pose corrects the heading and the cross-corridor position with the
    # sub-cell model too, and leaves the along-corridor position at the prior.
    walls = [(-10.0, -0.6, 10.0, -0.6), (10.0, 0.6, -10.0, 0.6)]
    truth = (0.0, 0.1, 0.2)
    levels, meta, surf, pts = _corridor_field(walls, truth)
    prior = (0.2, 0.05, 0.25)
    res = sm.match(levels, meta, pts, prior, surfels=surf)
    assert res.reason == "degenerate"
    cx, cy, cth = res.constrained_pose
    assert abs(cx - prior[0]) < 0.01
    assert abs(cy - truth[1]) < 0.005 and abs(math.degrees(cth - truth[2])) < 0.2


def test_degenerate_match_re_solves_the_heading_in_the_constrained_subspace():
    # A corridor with a recess on one side: the along-corridor position stays at the prior, the heading
    # and the cross-corridor position are re-solved with it pinned there, and still land on the truth.
    walls = [(-10.0, -0.6, 10.0, -0.6), (10.0, 0.6, 2.8, 0.6), (2.8, 0.6, 2.8, 0.9), (2.8, 0.9, 2.2, 0.9),
             (2.2, 0.9, 2.2, 0.6), (2.2, 0.6, -10.0, 0.6)]
    truth = (0.0, 0.1, 0.2)
    levels, meta, surf, pts = _corridor_field(walls, truth)
    for prior in [(0.25, 0.05, 0.2 + math.radians(1.0)), (-0.25, 0.15, 0.2 - math.radians(1.0))]:
        res = sm.match(levels, meta, pts, prior, surfels=surf)
        assert res.reason == "degenerate"
        cx, cy, cth = res.constrained_pose
        assert abs(cx - prior[0]) < 0.01
        assert abs(cy - truth[1]) < 0.005 and abs(math.degrees(cth - truth[2])) < 0.1


def _corridor_surfels(walls, truth, seed=0):
    _, _, surf, pts = _corridor_field(walls, truth, seed)
    return surf, pts


CORRIDOR = [(-10.0, -0.6, 10.0, -0.6), (10.0, 0.6, -10.0, 0.6)]


def test_refine_pairs_points_with_a_corner_element_only_when_close():
    # One point element (a corner) at the origin, on a 1 m window. Points 6 cm from it are most likely
    # the unmapped continuation of a wall, not the corner: with the robots' 5 cm corner reach they do not
    # pull (with a 10 cm reach they did).
    meta = GridMeta(0.05, -0.5, -0.5)
    surf = sm.Surfels(np.zeros((1, 20, 20), np.int32), np.array([0.0]), np.array([0.0]),
                      np.array([np.nan]), np.array([np.nan]), meta)
    layer = np.zeros(20, np.int64)
    far = np.column_stack([np.full(20, 0.06), np.linspace(-0.004, 0.004, 20)])
    pose = sm.refine(surf, far, layer, (0.0, 0.0, 0.0), max_dist=0.1, point_max_dist=0.1)
    assert pose[0] < -0.05  # a 10 cm corner reach pulls them onto the corner
    pose = sm.refine(surf, far, layer, (0.0, 0.0, 0.0))
    assert abs(pose[0]) < 1e-6 and abs(pose[1]) < 1e-6
    near = far - np.array([0.04, 0.0])  # 2 cm away: a corner the points really hit
    pose = sm.refine(surf, near, layer, (0.0, 0.0, 0.0))
    assert abs(pose[0] + 0.02) < 0.002


def test_face_masks_reach_says_how_far_the_free_space_may_be():
    # A wall 3 cells thick, free space on its +x side only: with reach 1 only the cells touching the free
    # space face +x; with reach 2 the cells behind them count too.
    g = np.full((5, 7), -1, np.int8)
    g[:, 1:4] = 100
    g[:, 4:] = 0

    def px_faces(m):  # +x faces are what beams of quadrants (-, +) and (-, -) see (layers 1 and 2)
        return m[1] & m[2]

    one = sm.face_masks(g, reach=1)
    two = sm.face_masks(g, reach=2)
    assert np.array_equal(np.flatnonzero(px_faces(one)[2]), [3])
    assert np.array_equal(np.flatnonzero(px_faces(two)[2]), [2, 3])


def _layers(surf, pts, heading):
    return sm.point_layers(pts, heading, surf.nearest.shape[0])


def test_robust_cost_is_lowest_at_the_true_pose_and_charges_points_off_the_map():
    surf, pts = _corridor_surfels(ROOM, TRUE)
    layer = _layers(surf, pts, TRUE[2])
    at_truth = sm.robust_cost(surf, pts, layer, TRUE)
    for dx, dy, dth in ((0.03, 0, 0), (0, -0.03, 0), (0, 0, math.radians(1.0))):
        off = (TRUE[0] + dx, TRUE[1] + dy, TRUE[2] + dth)
        assert sm.robust_cost(surf, pts, layer, off) > at_truth + 20
    # Far off the map every point costs the loss at the cut, none is free.
    far = sm.robust_cost(surf, pts, layer, (TRUE[0] + 30.0, TRUE[1], TRUE[2]))
    cut = (0.02 * (0.07 - 0.01)) / 0.02 ** 2
    assert far == pytest.approx(cut * len(pts))


def test_jump_support_refuses_a_slide_along_a_featureless_corridor():
    # Along a corridor nothing says where the robot is: a match that moved 5 cm along it is no better a
    # fit than the prior (worse, even: the mapped stretch ends 3.5 m away on both sides), so the prior's
    # position along the corridor is kept.
    truth = (0.0, 0.1, 0.2)
    surf, pts = _corridor_surfels(CORRIDOR, truth)
    layer = _layers(surf, pts, truth[2])
    slid = (truth[0] + 0.05, truth[1], truth[2])
    used, support = sm.jump_support(surf, pts, layer, slid, truth, sm.MatchParams())
    assert support < 0.0
    assert abs(used[0] - truth[0]) < 0.002 and abs(used[1] - truth[1]) < 0.005
    assert abs(used[2] - truth[2]) < math.radians(0.2)


def test_jump_support_keeps_a_snap_the_walls_confirm_and_ignores_small_corrections():
    # Back in a mapped room 5 cm off: the walls clearly prefer the corrected pose.
    surf, pts = _corridor_surfels(ROOM, TRUE)
    layer = _layers(surf, pts, TRUE[2])
    prior = (TRUE[0] + 0.04, TRUE[1] - 0.03, TRUE[2])
    p = sm.MatchParams()
    used, support = sm.jump_support(surf, pts, layer, TRUE, prior, p)
    assert used == TRUE and support > p.jump_min_support
    # A correction shorter than jump_min_m (1.5 cm) is not tested.
    near = (TRUE[0] + 0.01, TRUE[1], TRUE[2])
    assert sm.jump_support(surf, pts, layer, TRUE, near, p) == (TRUE, math.inf)
