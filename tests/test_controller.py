"""agents.controller.PathFollower in a kinematic unicycle simulation."""
from __future__ import annotations

import math

import numpy as np

from agents.controller import PathFollower, wrap_angle

DT = 0.1
INC = 2 * math.pi / 360
OPEN = np.full(360, np.inf)


def step(pose, v, w):
    x, y, th = pose
    return (x + v * math.cos(th) * DT, y + v * math.sin(th) * DT, wrap_angle(th + w * DT))


def circle_scan(pose, obstacles, n=360, range_max=3.5):
    """Lidar ranges (beam 0 ahead, CCW) to circular obstacles [(cx, cy, radius)], inf when nothing."""
    x, y, th = pose
    a = th + np.arange(n) * (2 * math.pi / n)
    dx, dy = np.cos(a), np.sin(a)
    out = np.full(n, np.inf)
    for cx, cy, rad in obstacles:
        fx, fy = x - cx, y - cy
        b = fx * dx + fy * dy
        disc = b * b - (fx * fx + fy * fy - rad * rad)
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        hit = (disc >= 0) & (t > 0)
        out = np.where(hit, np.minimum(out, t), out)
    return np.where(out <= range_max, out, np.inf)


def run(ctrl, pose, obstacles=(), steps=600):
    trace = []
    for _ in range(steps):
        scan = circle_scan(pose, obstacles) if obstacles else OPEN
        v, w, status = ctrl.compute(pose, scan, INC)
        trace.append((pose, v, w, status))
        if status != "following":
            break
        pose = step(pose, v, w)
    return pose, trace


def test_arrives_along_an_l_shaped_path_starting_backwards():
    ctrl = PathFollower()
    path = [(0.0, 0.0)] + [(0.1 * i, 0.0) for i in range(1, 21)] + [(2.0, 0.1 * i) for i in range(1, 16)]
    ctrl.set_path(path)
    pose, trace = run(ctrl, (0.0, 0.0, math.pi))  # facing away from the path
    assert trace[-1][3] == "arrived"
    assert math.dist(pose[:2], (2.0, 1.5)) <= ctrl.goal_tolerance
    assert trace[0][1] == 0.0 and abs(trace[0][2]) > 0  # rotates in place first
    assert all(abs(v) <= 0.26 + 1e-9 and abs(w) <= 1.82 + 1e-9 for _, v, w, _ in trace)
    assert all(v >= 0 for _, v, _, _ in trace)
    # tracking: never strays far from the L
    for (x, y, _), *_ in trace:
        d = min(abs(y) if x <= 2.0 else math.inf, abs(x - 2.0) if y >= 0 else math.inf, math.hypot(x - 2, y))
        assert d < 0.3
    assert len(trace) < 250  # 3.5 m at <= 0.26 m/s, plus turning


def test_slows_down_near_the_goal():
    ctrl = PathFollower()
    ctrl.set_path([(0.0, 0.0), (5.0, 0.0)])
    v_far, _, _ = ctrl.compute((0.0, 0.0, 0.0), OPEN, INC)
    v_near, _, s = ctrl.compute((4.6, 0.0, 0.0), OPEN, INC)
    assert s == "following" and v_far == 0.26 and 0 < v_near < 0.75 * v_far


def test_no_path_or_at_goal_is_arrived():
    ctrl = PathFollower()
    assert ctrl.compute((0.0, 0.0, 0.0), OPEN, INC) == (0.0, 0.0, "arrived")
    ctrl.set_path([(0.0, 0.0), (0.1, 0.1)])
    assert ctrl.compute((0.0, 0.0, 0.0), OPEN, INC)[2] == "arrived"


def test_stops_for_an_obstacle_ahead_and_turns_to_the_open_side():
    ctrl = PathFollower(blocked_after=5)
    ctrl.set_path([(0.0, 0.0), (3.0, 0.0)])
    scan = np.full(360, np.inf)
    scan[0:20] = 0.25  # just ahead and to the left
    scan[340:360] = 0.25
    scan[20:90] = 0.3  # left side cluttered, right side open
    for k in range(4):
        v, w, status = ctrl.compute((0.0, 0.0, 0.0), scan, INC)
        assert v == 0.0 and w < 0.0 and status == "following"
    assert ctrl.compute((0.0, 0.0, 0.0), scan, INC) == (0.0, 0.0, "blocked")
    # mirror: open to the left -> turns left
    ctrl.set_path([(0.0, 0.0), (3.0, 0.0)])
    mirrored = np.roll(scan[::-1], 1)
    assert ctrl.compute((0.0, 0.0, 0.0), mirrored, INC)[1] > 0.0
    # something behind the robot does not stop it
    behind = np.full(360, np.inf)
    behind[150:210] = 0.2
    assert ctrl.compute((0.0, 0.0, 0.0), behind, INC)[0] > 0.0


def test_blocked_count_needs_consecutive_calls():
    ctrl = PathFollower(blocked_after=3)
    ctrl.set_path([(0.0, 0.0), (3.0, 0.0)])
    wall = np.full(360, np.inf)
    wall[350:] = wall[:10] = 0.2
    statuses = []
    for scan in [wall, wall, OPEN, wall, wall, wall]:
        statuses.append(ctrl.compute((0.0, 0.0, 0.0), scan, INC)[2])
    assert statuses == ["following"] * 5 + ["blocked"]


def test_never_drives_into_an_obstacle_on_the_path():
    ctrl = PathFollower(blocked_after=20)
    ctrl.set_path([(0.1 * i, 0.0) for i in range(31)])
    obstacle = (1.5, 0.0, 0.3)
    pose, trace = run(ctrl, (0.0, 0.0, 0.0), obstacles=[obstacle], steps=800)
    gap = min(math.hypot(p[0] - 1.5, p[1]) - 0.3 - ctrl.robot_radius for p, *_ in trace)
    assert gap > 0.0  # hull never touched the obstacle
    assert trace[-1][3] == "blocked"  # and it asked for a replan instead of pushing on


def test_deterministic():
    def once():
        ctrl = PathFollower()
        ctrl.set_path([(0.0, 0.0), (1.0, 1.0), (2.0, 0.0)])
        return run(ctrl, (0.0, 0.0, 0.3), obstacles=[(1.0, 0.3, 0.1)])[1]

    a, b = once(), once()
    assert [t[1:] for t in a] == [t[1:] for t in b]
