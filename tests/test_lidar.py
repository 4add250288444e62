import math

import numpy as np
import pymunk
import pytest

from mapcore.grid import FREE, cell_to_world
from world.geometry import boundary_segments, rect_edges, walls_from_grid
from world.lidar import Lidar


def box_space(rects, circles=()):
    space = pymunk.Space()
    for r in rects:
        space.add(pymunk.Poly.create_box_bb(space.static_body, pymunk.BB(*r)))
    for x, y, rad in circles:
        space.add(pymunk.Circle(space.static_body, rad, (x, y)))
    return space


def pymunk_ranges(space, pose, n_beams, range_max):
    x, y, th = pose
    out = np.full(n_beams, np.inf)
    for i in range(n_beams):
        a = th + i * 2 * math.pi / n_beams
        q = space.segment_query_first((x, y), (x + range_max * math.cos(a), y + range_max * math.sin(a)),
                                      0, pymunk.ShapeFilter())
        if q is not None:
            out[i] = q.alpha * range_max
    return out


def assert_agree(ours, ref, range_max, tol=1e-4):
    ours = np.where(ours <= range_max, ours, np.inf)
    # Skip the few beams whose hit sits right at range_max, where either side may round out.
    edge = np.abs(np.where(np.isfinite(ref), ref, np.inf) - range_max) < tol
    edge |= np.abs(np.where(np.isfinite(ours), ours, np.inf) - range_max) < tol
    ok = ~edge
    np.testing.assert_array_equal(np.isinf(ours[ok]), np.isinf(ref[ok]))
    fin = ok & np.isfinite(ref)
    assert np.abs(ours[fin] - ref[fin]).max() < tol
    return int(fin.sum())


def free_poses(grid, meta, n, seed):
    rng = np.random.default_rng(seed)
    free = np.argwhere(grid == FREE)
    pick = free[rng.choice(len(free), n)]
    # Jitter inside the cell so poses are not all on cell centres.
    xs, ys = cell_to_world(meta, pick[:, 0], pick[:, 1])
    j = rng.uniform(-0.45, 0.45, (n, 2)) * meta.resolution
    return list(zip(xs + j[:, 0], ys + j[:, 1], rng.uniform(-math.pi, math.pi, n)))


@pytest.fixture(scope="module")
def house(shared_map):
    grid, meta = shared_map("aws_small_house")
    rects = walls_from_grid(grid, meta)
    return grid, meta, rects, box_space(rects)


def test_square_room_analytic():
    # 4 x 4 room, robot at the centre facing +x.
    rects = [[-2.1, -2.1, 2.1, -2.0], [-2.1, 2.0, 2.1, 2.1], [-2.1, -2.0, -2.0, 2.0], [2.0, -2.0, 2.1, 2.0]]
    lid = Lidar(rect_edges(rects), n_beams=8, range_max=5.0, sigma=0.0)
    r = lid.scan((0.0, 0.0, 0.0))
    assert r.dtype == np.float32 and r.shape == (8,)
    d = 2.0 * math.sqrt(2.0)
    np.testing.assert_allclose(r, [2, d, 2, d, 2, d, 2, d], atol=1e-6)
    # Rotating the robot rotates the scan: beam 0 now looks along +y from off-centre.
    r = lid.scan((0.5, 0.0, math.pi / 2))
    np.testing.assert_allclose(r[[0, 2, 4, 6]], [2.0, 2.5, 2.0, 1.5], atol=1e-6)


def test_out_of_range_and_too_close_read_inf():
    rects = [[1.0, -5.0, 1.1, 5.0]]       # one wall 1 m ahead
    lid = Lidar(rect_edges(rects), n_beams=4, range_min=0.12, range_max=3.5)
    r = lid.scan((0.0, 0.0, 0.0))
    assert r[0] == pytest.approx(1.0)
    assert np.all(np.isinf(r[1:]))
    assert np.all(np.isinf(lid.scan((-3.0, 0.0, 0.0))))      # wall 4 m away: beyond range_max
    assert np.isinf(lid.scan((0.95, 0.0, 0.0))[0])           # 5 cm: closer than range_min
    assert np.all(np.isinf(Lidar(np.zeros((0, 4))).scan((0, 0, 0))))


def test_agrees_with_pymunk_on_real_map(house):
    grid, meta, rects, space = house
    checked = 0
    for segs, one_sided in ((rect_edges(rects), False), (rect_edges(rects), True),
                            (boundary_segments(grid, meta), False), (boundary_segments(grid, meta), True)):
        lid = Lidar(segs, sigma=0.0, one_sided=one_sided)
        for pose in free_poses(grid, meta, 25, seed=int(one_sided) + 2 * len(segs)):
            ref = pymunk_ranges(space, pose, 360, 3.5)
            checked += assert_agree(lid.ranges(pose), ref, 3.5)
    assert checked > 20000


def test_sandbox_map_and_other_robots_agree_with_pymunk(shared_map):
    grid, meta = shared_map("tb3_sandbox")
    rects = walls_from_grid(grid, meta)
    lid = Lidar(boundary_segments(grid, meta), sigma=0.0, one_sided=True)
    rng = np.random.default_rng(11)
    checked = 0
    for pose in free_poses(grid, meta, 30, seed=4):
        # Two robots near this one (they may overlap walls; the ray cast does not care).
        others = [(pose[0] + d * math.cos(a), pose[1] + d * math.sin(a), 0.2)
                  for d, a in zip(rng.uniform(0.5, 2.0, 2), rng.uniform(-math.pi, math.pi, 2))]
        ref = pymunk_ranges(box_space(rects, others), pose, 360, 3.5)
        checked += assert_agree(lid.ranges(pose, others), ref, 3.5)
    assert checked > 5000


def test_robot_disc_hits():
    lid = Lidar(np.zeros((0, 4)), n_beams=4, range_max=3.5)
    r = lid.scan((0.0, 0.0, 0.0), others=[(1.0, 0.0, 0.2), (0.0, -2.0, 0.3)])
    assert r[0] == pytest.approx(0.8)
    assert r[3] == pytest.approx(1.7)
    assert np.isinf(r[1]) and np.isinf(r[2])
    # The nearer of a wall and a robot wins.
    lid = Lidar(rect_edges([[0.5, -1, 0.6, 1]]), n_beams=1)
    assert lid.scan((0, 0, 0), others=[(1.0, 0.0, 0.2)])[0] == pytest.approx(0.5)
    assert lid.scan((0, 0, 0), others=[(0.3, 0.0, 0.1)])[0] == pytest.approx(0.2)


def test_noise_is_seeded_and_sigma_sized(house):
    grid, meta, rects, _ = house
    lid = Lidar(boundary_segments(grid, meta), sigma=0.01)
    pose = free_poses(grid, meta, 1, seed=9)[0]
    exact = lid.scan(pose)
    np.testing.assert_array_equal(lid.scan(pose), exact)                 # no rng: no noise
    a = lid.scan(pose, rng=np.random.default_rng(1))
    b = lid.scan(pose, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, lid.scan(pose, rng=np.random.default_rng(2)))
    np.testing.assert_array_equal(np.isinf(a), np.isinf(exact))          # noise never invents returns
    hit = np.isfinite(exact)
    errs = np.concatenate([lid.scan(pose, rng=np.random.default_rng(s))[hit] - exact[hit] for s in range(20)])
    assert abs(errs.mean()) < 0.002 and errs.std() == pytest.approx(0.01, rel=0.1)


def test_candidates_cover_everything_in_range(house):
    grid, meta, rects, _ = house
    lid = Lidar(rect_edges(rects))
    s = lid.segments
    for x, y, _ in free_poses(grid, meta, 50, seed=3) + [(100.0, 100.0, 0.0)]:
        got = set(lid.candidates(x, y).tolist())
        # Brute force: distance from the point to each segment.
        ex, ey = s[:, 2] - s[:, 0], s[:, 3] - s[:, 1]
        t = np.clip(((x - s[:, 0]) * ex + (y - s[:, 1]) * ey) / (ex * ex + ey * ey), 0, 1)
        dist = np.hypot(s[:, 0] + t * ex - x, s[:, 1] + t * ey - y)
        assert set(np.flatnonzero(dist <= lid.range_max).tolist()) <= got
