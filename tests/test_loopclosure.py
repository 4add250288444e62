"""agents.loopclosure: submap selection and matching a scan against old nodes (pure, no Zenoh)."""
from __future__ import annotations

import math

import numpy as np

from agents import loopclosure as lc
from agents.mapping import LogOddsGrid
from agents.slam import PoseTracker
from world.lidar import Lidar


def rect(x0, y0, x1, y1):
    return [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]


ROOM = rect(-2.5, -1.8, 3.1, 2.2) + rect(0.8, 0.5, 1.4, 1.0) + [(-1.0, -1.8, -1.0, -0.9)]


def test_submap_nodes_are_old_and_near():
    p = lc.LoopParams(min_gap=5, radius_m=1.0, max_nodes=3)
    poses = [(0.1 * k, 0.0, 0.0) for k in range(10)] + [(0.05, 0.02, 0.0)]
    nodes = lc.submap_nodes(poses, len(poses) - 1, p)
    assert nodes == [0, 1, 2]  # nearest first, at most 3, none of the last 5
    assert lc.submap_nodes(poses[:4], 3, p) == []  # too few nodes for a gap


def test_submap_match_measures_the_drift():
    lidar = Lidar(ROOM)
    rng = np.random.default_rng(0)
    truth = [(-1.5 + 0.25 * k, -0.6 + 0.1 * k, 0.2 * k) for k in range(8)]
    scans = [lidar.scan(t, rng=rng) for t in truth]
    newest = (0.2, 0.3, 1.0)
    scans.append(lidar.scan(newest, rng=rng))
    drifted = (newest[0] + 0.12, newest[1] - 0.07, newest[2] + math.radians(3.0))
    poses = truth + [drifted]
    p = lc.LoopParams(min_gap=1, radius_m=4.0)
    nodes = lc.submap_nodes(poses, len(poses) - 1, p)
    assert len(nodes) == 8
    found = lc.match_submap(poses, scans, nodes, len(poses) - 1, lambda g: PoseTracker(g, loop_closure=False), p)
    assert found is not None
    measured, res = found
    assert math.hypot(measured[0] - newest[0], measured[1] - newest[1]) < 0.02
    assert abs(math.degrees(math.remainder(measured[2] - newest[2], 2 * math.pi))) < 0.5


def test_tracker_with_loop_closure_adds_nodes_per_insertion():
    lidar = Lidar(ROOM)
    rng = np.random.default_rng(1)
    tr = PoseTracker(LogOddsGrid(size_m=24.0), loop_closure=True)
    for k in range(30):
        pose = (-1.5 + 0.02 * k, 0.0, 0.01 * k)
        tr.update(pose, lidar.scan(pose, rng=rng))
    assert len(tr.graph) == tr.inserts and len(tr.graph.edges) == tr.inserts - 1
