import math

import numpy as np
import pytest

from world.physics import Physics

R = 0.2
# A 4 m x 3 m room with 0.1 m thick walls; the free interior is [0, 4] x [0, 3].
ROOM = np.array([[-0.1, -0.1, 4.1, 0.0], [-0.1, 3.0, 4.1, 3.1], [-0.1, 0.0, 0.0, 3.0], [4.0, 0.0, 4.1, 3.0]])


def run(ph, ticks, dt=0.1, each=None):
    for _ in range(ticks):
        ph.step(dt)
        if each:
            each()


def test_clamps():
    ph = Physics(ROOM)
    ph.add_robot(1, (1, 1, 0))
    assert ph.set_cmd(1, 1.0, 5.0) == (0.26, 1.82)
    assert ph.set_cmd(1, -1.0, -5.0) == (-0.26, -1.82)
    assert ph.set_cmd(1, 0.1, -0.5) == (0.1, -0.5)
    assert ph.set_cmd(1, float("nan"), 0.0) == (0.0, 0.0)


def test_straight_and_turn_in_free_space():
    ph = Physics(ROOM)
    ph.add_robot(1, (1.0, 1.5, 0.0))
    ph.set_cmd(1, 0.2, 0.0)
    run(ph, 10)
    x, y, th = ph.pose(1)
    assert (x, y, th) == pytest.approx((1.2, 1.5, 0.0), abs=1e-9)
    ph.set_cmd(1, 0.0, 1.0)
    run(ph, 10)
    assert ph.pose(1) == pytest.approx((1.2, 1.5, 1.0), abs=1e-9)
    # An arc: v / w = 0.5 m radius, quarter turn, ends near the analytic point.
    ph2 = Physics(ROOM)
    ph2.add_robot(1, (2.0, 1.0, 0.0))
    ph2.set_cmd(1, 0.25, 0.5)
    run(ph2, int(round((math.pi / 2) / 0.5 / 0.1)))
    x, y, th = ph2.pose(1)
    t = 31 * 0.1
    assert x == pytest.approx(2.0 + 0.5 * math.sin(0.5 * t), abs=0.01)
    assert y == pytest.approx(1.0 + 0.5 * (1 - math.cos(0.5 * t)), abs=0.01)
    assert th == pytest.approx(0.5 * t, abs=1e-9)


def test_theta_wraps():
    ph = Physics(ROOM)
    ph.add_robot(1, (2, 1.5, 3.0))
    ph.set_cmd(1, 0.0, 1.82)
    for _ in range(40):
        ph.step(0.1)
        assert -math.pi < ph.pose(1)[2] <= math.pi
    assert ph.pose(1)[2] == pytest.approx(math.remainder(3.0 + 40 * 0.182, 2 * math.pi), abs=1e-9)


def test_drive_into_wall_stops_at_wall():
    ph = Physics(ROOM)
    ph.add_robot(1, (3.0, 1.5, 0.0))
    ph.set_cmd(1, 0.26, 0.0)
    xs = []
    run(ph, 100, each=lambda: xs.append(ph.pose(1)))
    xs = np.array(xs)
    assert xs[:, 0].max() <= 4.0 - R + 0.002          # never into the wall
    assert xs[-1, 0] == pytest.approx(4.0 - R, abs=0.002)  # and right against it
    assert np.abs(xs[:, 1] - 1.5).max() < 1e-6        # no sideways shove
    assert np.abs(xs[:, 2]).max() < 1e-9              # no spin
    assert ph.contacts(1) >= 1


def test_oblique_into_wall_slides_without_spinning():
    ph = Physics(ROOM)
    ph.add_robot(1, (3.0, 1.0, 0.5))
    ph.set_cmd(1, 0.26, 0.0)
    poses = []
    run(ph, 80, each=lambda: poses.append(ph.pose(1)))
    p = np.array(poses)
    # Contacts appear once shapes touch, so one substep (v * dt / substeps = 5 mm) bounds any overlap.
    assert p[:, 0].max() <= 4.0 - R + 0.003
    assert np.abs(p[:, 2] - 0.5).max() < 1e-9
    assert p[-1, 1] > 1.5                              # it slid along the wall
    # Reversing leaves the wall cleanly.
    ph.set_cmd(1, -0.26, 0.0)
    run(ph, 10)
    assert ph.pose(1)[0] < 4.0 - R - 0.1


def test_fast_corner_push_does_not_tunnel():
    ph = Physics(ROOM, max_v=2.0, substeps=5)
    ph.add_robot(1, (3.5, 2.5, math.pi / 4))
    ph.set_cmd(1, 2.0, 0.3)
    for _ in range(100):
        ph.step(0.1)
        x, y, _ = ph.pose(1)
        tol = 2.0 * 0.1 / 5   # at most one substep of overlap, far less than the 0.1 m wall
        assert R - tol <= x <= 4.0 - R + tol and R - tol <= y <= 3.0 - R + tol


def test_two_robots_collide_without_overlap():
    ph = Physics(ROOM)
    ph.add_robot(1, (1.0, 1.5, 0.0))
    ph.add_robot(2, (3.0, 1.5, math.pi))
    ph.set_cmd(1, 0.26, 0.0)
    ph.set_cmd(2, 0.26, 0.0)
    gaps = []

    def gap():
        (x1, y1, _), (x2, y2, _) = ph.pose(1), ph.pose(2)
        gaps.append(math.hypot(x2 - x1, y2 - y1))

    run(ph, 80, each=gap)
    assert min(gaps) >= 2 * R - 0.003
    assert gaps[-1] == pytest.approx(2 * R, abs=0.003)  # head to head, symmetric stall
    assert ph.pose(1)[0] == pytest.approx(2.0 - R, abs=0.003)
    assert ph.contacts(1) >= 1 and ph.contacts(2) >= 1


def test_robot_pushed_into_wall_by_another_stays_out():
    ph = Physics(ROOM)
    ph.add_robot(1, (3.0, 1.5, 0.0))   # idle, between the pusher and the wall
    ph.add_robot(2, (2.0, 1.5, 0.0))
    ph.set_cmd(2, 0.26, 0.0)
    for _ in range(100):
        ph.step(0.1)
        (x1, y1, _), (x2, y2, _) = ph.pose(1), ph.pose(2)
        assert x1 <= 4.0 - R + 0.003
        assert math.hypot(x2 - x1, y2 - y1) >= 2 * R - 0.005
    assert ph.pose(1)[0] == pytest.approx(4.0 - R, abs=0.005)


def test_deterministic():
    def trajectory():
        ph = Physics(ROOM)
        for rid, pose in ((1, (1, 1, 0)), (2, (2, 1.2, 2.0)), (3, (3, 2, -1))):
            ph.add_robot(rid, pose)
        rng = np.random.default_rng(7)
        out = []
        for _ in range(150):
            for rid in ph.robot_ids():
                ph.set_cmd(rid, rng.uniform(-0.3, 0.3), rng.uniform(-2, 2))
            ph.step(0.1)
            out.append([ph.pose(r) for r in ph.robot_ids()])
        return np.array(out)

    a, b = trajectory(), trajectory()
    np.testing.assert_array_equal(a, b)


def test_add_remove_and_overlap_checks():
    ph = Physics(ROOM)
    ph.add_robot(2, (1, 1, 0))
    ph.add_robot(1, (2, 1, 0))
    assert ph.robot_ids() == [1, 2]
    with pytest.raises(ValueError):
        ph.add_robot(1, (3, 1, 0))       # duplicate id
    with pytest.raises(ValueError):
        ph.add_robot(3, (2.3, 1, 0))     # overlaps robot 1
    with pytest.raises(ValueError):
        ph.add_robot(3, (0.1, 1, 0))     # overlaps the left wall
    ph.remove_robot(1)
    assert ph.robot_ids() == [2]
    ph.add_robot(3, (2.3, 1, 0))         # free now
    with pytest.raises(KeyError):
        ph.set_cmd(1, 0.1, 0)
