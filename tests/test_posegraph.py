"""agents.posegraph: Gauss-Newton on a 2-D pose graph closes a loop and keeps chain edges consistent."""
from __future__ import annotations

import math

import numpy as np

from agents.posegraph import PoseGraph, edge_information
from mapcore.poses import compose, relative


def square(n_side=10, step=0.3):
    """True poses around a square, turning 90 degrees at each corner."""
    poses = [(0.0, 0.0, 0.0)]
    for k in range(4 * n_side):
        turn = math.pi / 2 if (k + 1) % n_side == 0 else 0.0
        poses.append(compose(poses[-1], (step, 0.0, turn)))
    return poses


def test_loop_edge_pulls_a_drifted_chain_back():
    truth = square()
    rng = np.random.default_rng(1)
    g = PoseGraph()
    est = [truth[0]]
    g.add_node(truth[0])
    info = edge_information(0.02, 0.02, math.radians(1.0))
    for a, b in zip(truth, truth[1:]):
        z = relative(a, b)
        z = (z[0] * 1.03 + rng.normal(0, 0.005), z[1] + rng.normal(0, 0.005), z[2] + 0.01)  # biased odometry
        est.append(compose(est[-1], z))
        g.add_node(est[-1])
        g.add_edge(len(g) - 2, len(g) - 1, z, info)
    end_err = math.hypot(est[-1][0] - truth[-1][0], est[-1][1] - truth[-1][1])
    assert end_err > 0.3  # the chain alone drifted
    # The last pose is seen again from the first: a loop edge with the true relative pose.
    g.add_edge(0, len(g) - 1, relative(truth[0], truth[-1]), edge_information(0.01, 0.01, math.radians(0.5)), loop=True)
    before = g.chi2()
    after = g.optimize()
    assert after < 0.01 * before
    errs = [math.hypot(p[0] - t[0], p[1] - t[1]) for p, t in zip(g.poses, truth)]
    assert errs[-1] < 0.05 and max(errs) < 0.3 * end_err
    assert np.allclose(g.poses[0], truth[0], atol=1e-9)  # the first node stays put


def test_consistent_graph_does_not_move():
    truth = square(4)
    g = PoseGraph()
    for p in truth:
        g.add_node(p)
    info = edge_information(0.05, 0.01, 0.02, along_dir=(0.0, 1.0))
    for i in range(len(truth) - 1):
        g.add_edge(i, i + 1, relative(truth[i], truth[i + 1]), info)
    assert g.optimize() < 1e-12
    assert np.allclose(np.array(g.poses), np.array(truth), atol=1e-9)


def test_weak_direction_takes_the_correction():
    # Two chain edges: one stiff, one weak along x. A loop edge disagreeing along x moves the weak one.
    g = PoseGraph()
    for p in [(0, 0, 0), (1, 0, 0), (2, 0, 0)]:
        g.add_node(p)
    g.add_edge(0, 1, (1, 0, 0), edge_information(0.005, 0.005, 0.005))
    g.add_edge(1, 2, (1, 0, 0), edge_information(0.2, 0.005, 0.005))
    g.add_edge(0, 2, (2.1, 0, 0), edge_information(0.01, 0.01, 0.01), loop=True)
    g.optimize()
    assert abs(g.poses[1][0] - 1.0) < 0.01
    assert abs(g.poses[2][0] - 2.1) < 0.01


def test_a_loop_edge_moves_a_room_mapped_after_a_drifted_corridor_as_one_block():
    # Node 0 in a known place; a degenerate corridor (one edge loose along x: odometry drifted 10 cm);
    # then a room of 200 nodes, each matched against the room's own map (stiff chain edges); then the
    # corridor back (loose again) to a node that matches the old map near node 0 (the loop edge). The
    # whole room must move back by the drift, not bend: its chain is stiff, the corridor edges are loose.
    truth = [(0.0, 0.0, 0.0), (3.0, 0.0, 0.0)] + [(3.0 + 0.01 * k, 0.5, 0.0) for k in range(1, 201)]
    truth.append((0.2, 0.0, 0.0))
    drift = 0.10
    est = [truth[0], (truth[1][0] + drift, 0.0, 0.0)] + [(x + drift, y, t) for x, y, t in truth[2:-1]]
    est.append((truth[-1][0] + drift, 0.0, 0.0))  # the way back added nothing: the snap says -0.10
    g = PoseGraph()
    for p in est:
        g.add_node(p)
    loose = edge_information(0.045, 0.0005, math.radians(0.02))
    stiff = edge_information(0.0005, 0.0005, math.radians(0.02))
    for i in range(len(est) - 1):
        info = loose if i in (0, len(est) - 2) else stiff
        g.add_edge(i, i + 1, relative(est[i], est[i + 1]), info)
    g.add_edge(0, len(est) - 1, relative(truth[0], truth[-1]), edge_information(0.02, 0.02, math.radians(0.5)), loop=True)
    g.optimize()
    room = np.array(g.poses[2:-1])
    err = room[:, 0] - np.array([p[0] for p in truth[2:-1]])
    # Two loose edges of equal length share the 10 cm (the loop edge's own 2 cm takes a little): the
    # room comes back by about half of it, as one block.
    moved = drift - err
    assert np.all((moved > 0.04) & (moved < 0.06))
    assert float(np.ptp(err)) < 0.002
    # With the session-2 chain (5 mm, 0.2 degrees per matched edge) 200 room edges are as compliant as a
    # corridor, and the room bends instead.
    g2 = PoseGraph()
    for p in est:
        g2.add_node(p)
    soft = edge_information(0.005, 0.005, math.radians(0.2))
    for i in range(len(est) - 1):
        g2.add_edge(i, i + 1, relative(est[i], est[i + 1]), loose if i in (0, len(est) - 2) else soft)
    g2.add_edge(0, len(est) - 1, relative(truth[0], truth[-1]), edge_information(0.02, 0.02, math.radians(0.5)), loop=True)
    g2.optimize()
    bent = np.array(g2.poses[2:-1])[:, 0] - np.array([p[0] for p in truth[2:-1]])
    assert float(np.ptp(bent)) > 0.01
