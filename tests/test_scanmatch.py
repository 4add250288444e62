"""agents.scanmatch: offset recovery, the quality gate, and robustness to a robot crossing the scan."""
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


def _tracker_field(grid, pose, scans, **tracker):
    """The tracker's own field and sub-cell model after inserting ``scans`` at ``pose``."""
    from agents.slam import PoseTracker
    tr = PoseTracker(grid, **tracker)
    tr._pose = pose
    for s in scans:
        tr._insert(s)
    levels, meta, _ = tr._field_for(pose)
    return levels, meta, tr._field[4]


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


def test_degenerate_match_can_take_the_full_solves_heading():
    # A corridor with a recess on one side: the along-corridor position stays at the prior, the heading
    # is the one the full solve found (re-solving it with the along position pinned at a wrong prior
    # would let the two trade off), the cross-corridor position is corrected.
    walls = [(-10.0, -0.6, 10.0, -0.6), (10.0, 0.6, 2.8, 0.6), (2.8, 0.6, 2.8, 0.9), (2.8, 0.9, 2.2, 0.9),
             (2.2, 0.9, 2.2, 0.6), (2.2, 0.6, -10.0, 0.6)]
    truth = (0.0, 0.1, 0.2)
    levels, meta, surf, pts = _corridor_field(walls, truth)
    for prior in [(0.25, 0.05, 0.2 + math.radians(1.0)), (-0.25, 0.15, 0.2 - math.radians(1.0))]:
        res = sm.match(levels, meta, pts, prior, params=sm.MatchParams(degenerate_full_heading=True), surfels=surf)
        assert res.reason == "degenerate"
        cx, cy, cth = res.constrained_pose
        assert cth == res.pose[2]
        assert abs(cx - prior[0]) < 0.01
        assert abs(cy - truth[1]) < 0.005 and abs(math.degrees(cth - truth[2])) < 0.1
        default = sm.match(levels, meta, pts, prior, surfels=surf)  # heading re-solved in the subspace
        assert abs(default.constrained_pose[0] - prior[0]) < 0.01  # both keep the along-corridor prior
        assert abs(math.degrees(default.constrained_pose[2] - truth[2])) < 0.1


def _corridor_surfels(walls, truth, seed=0):
    _, _, surf, pts = _corridor_field(walls, truth, seed)
    return surf, pts


CORRIDOR = [(-10.0, -0.6, 10.0, -0.6), (10.0, 0.6, -10.0, 0.6)]


def test_fuse_weak_weighs_an_end_wall_against_odometry():
    # A corridor closed 2.5 m ahead: the end wall says where the robot is along the corridor.
    walls = [(-10.0, -0.6, 2.5, -0.6), (2.5, -0.6, 2.5, 0.6), (2.5, 0.6, -10.0, 0.6)]
    truth = (0.0, 0.1, 0.2)
    surf, pts = _corridor_surfels(walls, truth)
    pose = (0.06, 0.1, 0.2)  # 6 cm of along-corridor odometry error
    fused, out = sm.fuse_weak(surf, pts, pose, (1.0, 0.0), prior_var=0.05 ** 2)
    assert out.used and not out.outlier
    assert abs(out.z + 0.06) < 0.02  # the measurement sees the error
    assert abs(fused[0] - truth[0]) < 0.03 and out.post_var < out.prior_var
    assert fused[1:] == pose[1:]  # only the weak direction moves
    # Odometry trusted far more than the floor of the measurement: the pose barely moves.
    near = (0.03, 0.1, 0.2)
    fused2, out2 = sm.fuse_weak(surf, pts, near, (1.0, 0.0), prior_var=0.002 ** 2)
    assert out2.used and abs(fused2[0] - near[0]) < 0.005


def test_fuse_weak_leaves_a_featureless_corridor_and_refuses_outliers():
    truth = (0.0, 0.1, 0.2)
    surf, pts = _corridor_surfels(CORRIDOR, truth)
    pose = (0.06, 0.1, 0.2)
    fused, out = sm.fuse_weak(surf, pts, pose, (1.0, 0.0), prior_var=0.05 ** 2)
    assert not out.used and fused == pose  # nothing along the corridor to measure
    walls = [(-10.0, -0.6, 2.5, -0.6), (2.5, -0.6, 2.5, 0.6), (2.5, 0.6, -10.0, 0.6)]
    surf, pts = _corridor_surfels(walls, truth)
    far = (0.08, 0.1, 0.2)  # 8 cm off while odometry claims 5 mm: taken for an aliased pairing
    fused, out = sm.fuse_weak(surf, pts, far, (1.0, 0.0), prior_var=0.005 ** 2)
    assert fused == far and out.outlier and not out.used


def test_refine_pairs_points_with_a_corner_element_only_when_close():
    # One point element (a corner) at the origin, on a 1 m window. Points 8 cm from it are most likely
    # the unmapped continuation of a wall, not the corner: with point_max_dist they do not pull.
    meta = GridMeta(0.05, -0.5, -0.5)
    surf = sm.Surfels(np.zeros((1, 20, 20), np.int32), np.array([0.0]), np.array([0.0]),
                      np.array([np.nan]), np.array([np.nan]), meta)
    layer = np.zeros(20, np.int64)
    far = np.column_stack([np.full(20, 0.08), np.linspace(-0.004, 0.004, 20)])
    pose, _, _ = sm.refine(surf, far, layer, (0.0, 0.0, 0.0))
    assert pose[0] < -0.07  # the default pairing pulls them onto the corner
    pose, _, _ = sm.refine(surf, far, layer, (0.0, 0.0, 0.0), point_max_dist=0.05)
    assert abs(pose[0]) < 1e-6 and abs(pose[1]) < 1e-6
    near = far - np.array([0.06, 0.0])  # 2 cm away: a corner the points really hit
    pose, _, _ = sm.refine(surf, near, layer, (0.0, 0.0, 0.0), point_max_dist=0.05)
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


def test_refine_anchor_holds_a_weakly_constrained_direction_at_its_start():
    # Two walls along x (y = -0.5 and y = +0.5, one line element per cell) and one corner element: the
    # walls fix y and the heading, only the corner says anything about x. A single point 4 cm from the
    # corner pulls the whole pose 4 cm along x without the anchor; with it, x stays near where the search
    # put it, while the 2 cm y offset the forty wall points agree on is still recovered.
    meta = GridMeta(0.05, -1.0, -1.0)
    cx = -1.0 + 0.05 * (np.arange(40) + 0.5)
    mx = np.concatenate([cx, cx, [0.3]])
    my = np.concatenate([np.full(40, -0.5), np.full(40, 0.5), [0.0]])
    nx = np.concatenate([np.zeros(80), [np.nan]])
    ny = np.concatenate([np.ones(80), [np.nan]])
    nearest = np.full((1, 40, 40), -1, np.int32)
    nearest[0, 7:13, :] = np.arange(40)        # rows around y = -0.5: that column's lower element
    nearest[0, 27:33, :] = 40 + np.arange(40)  # around y = +0.5: the upper one
    nearest[0, 18:22, 24:30] = 80              # around (0.3, 0.0): the corner
    surf = sm.Surfels(nearest, mx, my, nx, ny, meta)
    xs = np.linspace(-0.8, 0.8, 20)
    pts = np.vstack([np.column_stack([xs, np.full(20, -0.52)]), np.column_stack([xs, np.full(20, 0.48)]),
                     [[0.34, -0.02]]])  # seen from a pose 2 cm off in y, and the corner 4 cm off in x
    layer = np.zeros(len(pts), np.int64)
    free, _, _ = sm.refine(surf, pts, layer, (0.0, 0.0, 0.0), iters=20)
    assert free[0] < -0.03 and abs(free[1] - 0.02) < 0.002
    held, _, _ = sm.refine(surf, pts, layer, (0.0, 0.0, 0.0), iters=20, anchor=5.0)
    assert abs(held[0]) < 0.01
    assert abs(held[1] - 0.02) < 0.003 and abs(held[2]) < 1e-3


def test_corner_lines_model_corners_ends_and_lone_cells_by_faces():
    # One layer, 5 cm cells: a wall along x (row 10, columns 5..15) meeting a wall along y (column 15,
    # rows 10..20) in a corner at cell (10, 15), plus a lone cell far from both. End points at the cell
    # centres. With corner_lines the corner becomes the two walls' lines, the free end of the x wall
    # (column 5) the x wall's line, and the lone cell is never paired.
    meta = GridMeta(0.05, 0.0, 0.0)
    m = np.zeros((1, 30, 30), bool)
    m[0, 10, 5:16] = True
    m[0, 10:21, 15] = True
    m[0, 25, 3] = True
    z = np.zeros((30, 30))
    plain = sm.surfel_model(m, z, z, meta)
    model = sm.surfel_model(m, z, z, meta, corner_lines=True)
    r, c = np.nonzero(m[0])
    at = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(r, c))}
    corner, end, lone = at[(10, 15)], at[(10, 5)], at[(25, 3)]
    assert not np.isfinite(plain.nx[corner]) and not np.isfinite(plain.nx[lone])
    # The corner: one line per wall, normals along y and along x.
    n1 = np.array([model.nx[corner], model.ny[corner]])
    n2 = np.array([model.nx2[corner], model.ny2[corner]])
    assert sorted([abs(n1[0]), abs(n2[0])]) == pytest.approx([0.0, 1.0], abs=0.05)
    # The end of the x wall: its wall's line (normal along y), no second line.
    assert abs(model.ny[end]) == pytest.approx(1.0, abs=0.05) and not np.isfinite(model.nx2[end])
    assert np.isnan(model.mx[lone])
    # A point on the y wall 3 cm from the corner is measured against the y wall's line, so a pose
    # offset along that wall is not pulled back toward the corner's cell.
    layer = np.zeros(12, np.int64)
    on_y = np.column_stack([np.full(6, 0.775), 0.525 + 0.03 + 0.01 * np.arange(6)])
    on_x = np.column_stack([0.55 + 0.03 * np.arange(6), np.full(6, 0.525)])
    pts = np.vstack([on_y, on_x])
    pose, _, _ = sm.refine(model, pts, layer, (0.0, 0.0, 0.0))
    assert np.hypot(pose[0], pose[1]) < 1e-3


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
    p = sm.MatchParams(jump_min_support=10.0)
    used, support = sm.jump_support(surf, pts, layer, slid, truth, p)
    assert support < 0.0
    assert abs(used[0] - truth[0]) < 0.002 and abs(used[1] - truth[1]) < 0.005
    assert abs(used[2] - truth[2]) < math.radians(0.2)


def test_jump_support_keeps_a_snap_the_walls_confirm_and_ignores_small_corrections():
    # Back in a mapped room 5 cm off: the walls clearly prefer the corrected pose.
    surf, pts = _corridor_surfels(ROOM, TRUE)
    layer = _layers(surf, pts, TRUE[2])
    prior = (TRUE[0] + 0.04, TRUE[1] - 0.03, TRUE[2])
    p = sm.MatchParams(jump_min_support=10.0)
    used, support = sm.jump_support(surf, pts, layer, TRUE, prior, p)
    assert used == TRUE and support > 50.0
    # A correction shorter than jump_min_m is not tested.
    near = (TRUE[0] + 0.01, TRUE[1], TRUE[2])
    assert sm.jump_support(surf, pts, layer, TRUE, near, p) == (TRUE, math.inf)
    # With the test off (jump_min_support 0) nothing is tested either.
    assert sm.jump_support(surf, pts, layer, TRUE, prior, sm.MatchParams(jump_min_support=0.0))[1] == math.inf


def test_jump_support_judges_a_slide_of_small_steps_from_the_anchor():
    # A corridor mapped at the truth. The estimate has slid 3 cm along it in small steps, and this scan's
    # match adds 1 cm more: too short to test against the prior, but from the anchor (the pose
    # dead-reckoned from a few scans back, here the truth) it is a 4 cm slide that the map does not
    # support. This step is refused (the prior's position along the corridor is kept); the earlier 3 cm
    # stay, so the estimate does not jump back.
    truth = (0.0, 0.1, 0.2)
    surf, pts = _corridor_surfels(CORRIDOR, truth)
    layer = _layers(surf, pts, truth[2])
    prior = (truth[0] + 0.03, truth[1], truth[2])
    slid = (truth[0] + 0.04, truth[1], truth[2])
    p = sm.MatchParams(jump_min_support=10.0)
    assert sm.jump_support(surf, pts, layer, slid, prior, p) == (slid, math.inf)
    used, support = sm.jump_support(surf, pts, layer, slid, prior, p, anchor=truth)
    assert support < 0.0
    assert abs(used[0] - prior[0]) < 0.002 and abs(used[1] - truth[1]) < 0.005
    # A step back toward the anchor is not refused: it adds nothing to the slide.
    back = (truth[0] + 0.025, truth[1], truth[2])
    assert sm.jump_support(surf, pts, layer, back, prior, p, anchor=truth)[0] == back


def test_jump_support_keeps_a_slide_of_small_steps_the_walls_confirm():
    # In a room the same small steps toward the truth are confirmed by the walls: the estimate keeps them.
    surf, pts = _corridor_surfels(ROOM, TRUE)
    layer = _layers(surf, pts, TRUE[2])
    prior = (TRUE[0] + 0.01, TRUE[1], TRUE[2])
    anchor = (TRUE[0] + 0.04, TRUE[1] - 0.02, TRUE[2])
    used, support = sm.jump_support(surf, pts, layer, TRUE, prior, sm.MatchParams(), anchor=anchor)
    assert used == TRUE and support > 50.0


def test_facing_pairs_a_beam_only_with_the_face_it_can_reach():
    # A 15 cm wall at 45 degrees to the grid, mapped from one side only. A scan from the other side, placed
    # a wall's thickness too far toward the mapped side, lands on the mapped face. The beam-quadrant layers
    # let it pair there (the face has free neighbours on two grid sides), so the jump support test sees a
    # fit; with the facing test those beams come from the wall's inside and pair with nothing.
    u = np.array([1.0, 1.0]) / math.sqrt(2.0)
    n = np.array([-1.0, 1.0]) / math.sqrt(2.0)
    corners = [3.0 * u + 0.075 * n, -3.0 * u + 0.075 * n, -3.0 * u - 0.075 * n, 3.0 * u - 0.075 * n]
    wall = [(*corners[i], *corners[(i + 1) % 4]) for i in range(4)]
    lidar = Lidar(wall)
    rng = np.random.default_rng(0)
    side_a = (*(0.8 * n), 0.3)
    side_b = (*(-0.8 * n), 0.3)
    scans = [lidar.scan(side_a, rng=rng) for _ in range(3)]
    pts, _ = sm.scan_points(lidar.scan(side_b, rng=rng))
    through = (side_b[0] + 0.15 * n[0], side_b[1] + 0.15 * n[1], side_b[2])
    paired = {}
    for facing in (False, True):
        _, _, surf = _tracker_field(LogOddsGrid(size_m=24.0), side_a, scans, facing=facing)
        layer = _layers(surf, pts, through[2])
        k = sm._nearest_elements(surf, pts, layer, through)[4]
        paired[facing] = float(np.mean(k >= 0))
    assert paired[False] > 0.3
    assert paired[True] < 0.05
