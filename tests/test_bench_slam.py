"""bench/bench_slam.py: the timing baseline (plain point-to-point ICP) is a working matcher."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import bench_slam  # noqa: E402


def _room_points():
    """Points every 2 cm on the walls of a 4 m x 3 m room with a 1 m pillar, in the room frame."""
    t = np.arange(0.0, 1.0, 0.005)
    walls = [((0, 0), (4, 0)), ((4, 0), (4, 3)), ((4, 3), (0, 3)), ((0, 3), (0, 0)),
             ((1.5, 1.0), (2.5, 1.0)), ((2.5, 1.0), (2.5, 1.5))]
    return np.concatenate([np.outer(1 - t, a) + np.outer(t, b) for a, b in walls])


def _in_frame(pts, pose):
    """``pts`` (world) as seen from a frame at ``pose``."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    d = pts - (x, y)
    return d @ np.array([[c, -s], [s, c]])


def test_reference_icp_recovers_a_known_step():
    world = _room_points()
    a, b = (1.0, 1.2, 0.1), (1.12, 1.15, 0.22)  # the second scan 13 cm and 6.9 degrees on
    dst, src = _in_frame(world, a), _in_frame(world, b)
    true_step = bench_slam.relative(a, b)
    x, y, th = bench_slam.reference_icp(src, dst, guess=(0.0, 0.0, 0.0))
    # within a centimetre and half a degree from a 13 cm, 7 degree start: point-to-point pairs along
    # densely sampled walls pull a little, which is why the robots' matcher works on lines instead
    assert math.hypot(x - true_step[0], y - true_step[1]) < 0.01
    assert abs(th - true_step[2]) < math.radians(0.5)


def test_reference_icp_keeps_a_right_guess():
    world = _room_points()
    a, b = (2.0, 1.8, -0.4), (2.05, 1.8, -0.35)
    dst, src = _in_frame(world, a), _in_frame(world, b)
    step = bench_slam.relative(a, b)
    x, y, th = bench_slam.reference_icp(src, dst, guess=step)
    assert math.hypot(x - step[0], y - step[1]) < 1e-3 and abs(th - step[2]) < 1e-3
