"""The 2-D pose graph (mapcore/pose_graph.py, issue 22 part 1): drift recovered by a loop closure, a
wrong closure switched off, warm-started incremental optimisation equal to a fresh one.

Trajectories are squares of 1 m steps (a 5 x 5 m loop, a 90 degree turn every fifth step, so headings
pass through +-pi). Sequential edges carry the drift of a robot whose heading creeps: a bias of
0.02 rad (1.1 degrees) and 2 mm sideways per step, plus noise; loop edges are the true relative pose
with 1 cm / 0.3 degree noise, as a verified submap match gives them.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from mapcore.pose_graph import (PoseGraph, chain_poses, chi2_gate, edge_chi2, flag_loops, optimise,
                                optimise_gated)
from mapcore.poses import compose, relative, wrap_angle

SEQ_SIGMAS = (0.02, 0.02, 0.02)
LOOP_SIGMAS = (0.01, 0.01, 0.005)
BIAS = np.array([0.0, 0.002, 0.02])  # per step: x, y (m), heading (rad)
NOISE = np.array([0.002, 0.002, 0.001])


def square(n: int) -> np.ndarray:
    out, p = [], (0.0, 0.0, 0.0)
    for k in range(n):
        out.append(p)
        p = compose(p, (1.0, 0.0, math.pi / 2) if k % 5 == 4 else (1.0, 0.0, 0.0))
    return np.array(out)


def errors(P, truth):
    """Largest position (m) and heading (degrees) error against the truth."""
    dp = np.hypot(P[:, 0] - truth[:, 0], P[:, 1] - truth[:, 1]).max()
    dth = max(abs(wrap_angle(a - b)) for a, b in zip(P[:, 2], truth[:, 2]))
    return float(dp), math.degrees(dth)


def drifted_chain(truth, rng) -> PoseGraph:
    """Node 0 at the truth, every further node added from a drifted odometry edge."""
    g = PoseGraph()
    g.add_node(truth[0])
    for k in range(1, len(truth)):
        z = compose(relative(truth[k - 1], truth[k]), tuple(BIAS + rng.normal(0.0, NOISE)))
        g.add_odometry_node(z, sigmas=SEQ_SIGMAS)
    return g


def add_true_loop(g, truth, i, j, rng):
    z = compose(relative(truth[i], truth[j]), tuple(rng.normal(0.0, [0.003, 0.003, 0.002])))
    return g.add_edge(i, j, z, sigmas=LOOP_SIGMAS, kind="loop")


def two_laps(seed):
    """Two laps (40 nodes) with correct loop edges between the laps."""
    rng = np.random.default_rng(seed)
    truth = square(40)
    g = drifted_chain(truth, rng)
    loops = [add_true_loop(g, truth, k + 19, k, rng) for k in (0, 5, 10, 15, 20)]
    return g, truth, loops, rng


# ----------------------------------------------------------------------------------------------- (a)
def test_square_loop_with_drift_is_recovered_by_one_closure():
    rng = np.random.default_rng(0)
    truth = square(20)
    g = drifted_chain(truth, rng)
    chain_dp, chain_dth = errors(g.poses, truth)
    assert chain_dp > 1.0 and chain_dth > 10.0  # the drift is real
    k = add_true_loop(g, truth, 19, 0, rng)  # back at the start: the only closure
    sol = optimise(g)
    assert sol.success
    dp, dth = errors(sol.poses, truth)
    assert dp < 0.05 and dth < 1.0, (dp, dth)
    assert dp < chain_dp / 20
    # Node 0 is the gauge, and the consistent closure passes the gate.
    assert np.allclose(sol.poses[0], truth[0])
    assert sol.chi2[k] < chi2_gate(0.99)
    assert flag_loops(g, sol) == []
    # The graph itself is not changed by optimise.
    assert errors(g.poses, truth)[0] == pytest.approx(chain_dp)


def test_analytic_jacobian_agrees_with_finite_differences():
    g, truth, _, _ = two_laps(2)
    a = optimise(g, loss="cauchy")
    b = optimise(g, loss="cauchy", jac="2-point")
    assert np.abs(a.poses - b.poses).max() < 1e-6


def test_information_forms_are_equivalent():
    g1, g2 = PoseGraph(), PoseGraph()
    for g in (g1, g2):
        g.add_node((0.0, 0.0, 0.0))
        g.add_node((1.1, 0.1, 0.2))
    g1.add_edge(0, 1, (1.0, 0.0, 0.1), sigmas=(0.1, 0.2, 0.05))
    g2.add_edge(0, 1, (1.0, 0.0, 0.1), information=np.diag([100.0, 25.0, 400.0]))
    assert np.allclose(edge_chi2(g1, g1.poses), edge_chi2(g2, g2.poses))
    assert np.allclose(optimise(g1).poses[1], (1.0, 0.0, 0.1), atol=1e-9)


# ----------------------------------------------------------------------------------------------- (b)
WRONG = {
    "corridor_shift_1m": (1.0, 0.0, 0.0),  # aliased along a corridor
    "symmetric_room_90deg": (0.0, 0.0, math.pi / 2),  # a square room matched turned
    "shifted_and_turned": (0.5, 0.3, 0.2),
}


@pytest.mark.parametrize("loss", ["huber", "cauchy"])
@pytest.mark.parametrize("name", sorted(WRONG))
def test_wrong_closure_is_switched_off(loss, name):
    g, truth, loops, _ = two_laps(1)
    # A wrong closure between node 7 and its second-lap twin 27, as confident as the correct ones.
    wrong = g.add_edge(7, 27, compose(relative(truth[7], truth[27]), WRONG[name]), sigmas=LOOP_SIGMAS, kind="loop")
    clean = g.copy()
    clean.edges[wrong].active = False
    ref_dp, ref_dth = errors(optimise(clean, loss=loss).poses, truth)
    assert ref_dp < 0.05 and ref_dth < 1.0
    # Least squares without a kernel or a gate is bent by it: what the kernel and the gate are for.
    plain_dp, _ = errors(optimise(g, loss="linear").poses, truth)
    assert plain_dp > 0.2

    sol, off = optimise_gated(g, loss=loss)
    assert off == [wrong]
    assert not g.edges[wrong].active and all(g.edges[k].active for k in loops)
    dp, dth = errors(sol.poses, truth)
    assert dp < 0.05 and dth < 1.0, (dp, dth)
    assert abs(dp - ref_dp) < 1e-3  # the same as if the closure had never been added
    assert sol.chi2[wrong] > chi2_gate(0.99)
    assert flag_loops(g, sol) == []


def test_robust_kernel_alone_resists_better_than_least_squares():
    g, truth, _, _ = two_laps(1)
    g.add_edge(7, 27, compose(relative(truth[7], truth[27]), WRONG["corridor_shift_1m"]), sigmas=LOOP_SIGMAS,
               kind="loop")
    plain = errors(optimise(g, loss="linear").poses, truth)[0]
    cauchy = errors(optimise(g, loss="cauchy").poses, truth)[0]
    assert cauchy < 0.1 < plain


def test_sequential_edges_are_never_switched_off():
    g, truth, _, _ = two_laps(1)
    # A slip: one odometry edge 0.5 m wrong. Only loop edges are candidates for the gate.
    g.edges[12].measured = compose(g.edges[12].measured, (0.5, 0.0, 0.0))
    _, off = optimise_gated(g)
    assert all(g.edges[k].kind == "loop" for k in off)
    assert all(e.active for e in g.edges if e.kind == "sequential")


# ----------------------------------------------------------------------------------------------- (c)
def test_warm_started_incremental_equals_from_scratch():
    rng = np.random.default_rng(5)
    truth = square(40)
    odo = [compose(relative(truth[k - 1], truth[k]), tuple(BIAS + rng.normal(0.0, NOISE))) for k in range(1, 40)]
    loops = {}
    for k in (0, 5, 10, 15, 20):
        loops[(k + 19, k)] = compose(relative(truth[k + 19], truth[k]), tuple(rng.normal(0.0, [0.003, 0.003, 0.002])))

    def add_loops(g, upto):
        for (i, j), z in loops.items():
            if i < upto and not any(e.i == i and e.j == j for e in g.edges):
                g.add_edge(i, j, z, sigmas=LOOP_SIGMAS, kind="loop")

    # Incremental: the first lap and its closure, optimised; then the second lap, each new node placed
    # from its optimised predecessor, and the rest of the closures; optimised from that warm start.
    inc = PoseGraph()
    inc.add_node(truth[0])
    for z in odo[:19]:
        inc.add_odometry_node(z, sigmas=SEQ_SIGMAS)
    add_loops(inc, 20)
    first = optimise(inc)
    inc.set_poses(first.poses)
    for z in odo[19:]:
        inc.add_odometry_node(z, sigmas=SEQ_SIGMAS)
    add_loops(inc, 40)
    warm = optimise(inc)

    # From scratch: the same edges, every node from dead reckoning.
    scratch_g = PoseGraph()
    scratch_g.add_node(truth[0])
    for z in odo:
        scratch_g.add_odometry_node(z, sigmas=SEQ_SIGMAS)
    add_loops(scratch_g, 40)
    assert np.allclose(chain_poses(scratch_g), scratch_g.poses)
    scratch = optimise(scratch_g)

    assert warm.success and scratch.success
    assert len(inc.edges) == len(scratch_g.edges)
    d = np.abs(warm.poses - scratch.poses)
    d[:, 2] = [abs(wrap_angle(a - b)) for a, b in zip(warm.poses[:, 2], scratch.poses[:, 2])]
    assert d.max() < 1e-6, d.max()
    assert abs(warm.cost - scratch.cost) < 1e-6 * max(1.0, scratch.cost)
    # The warm start began much nearer: the incremental graph's initial estimate beats dead reckoning.
    assert errors(inc.poses, truth)[0] < errors(scratch_g.poses, truth)[0]


def test_chain_poses_walks_sequential_edges_both_ways():
    truth = square(10)
    g = PoseGraph()
    for p in truth:
        g.add_node((0.0, 0.0, 0.0))
    g.poses[4] = truth[4]
    for k in range(1, 10):
        g.add_edge(k - 1, k, relative(truth[k - 1], truth[k]), sigmas=SEQ_SIGMAS)
    P = chain_poses(g, start=4)
    assert errors(P, truth)[0] < 1e-9 and errors(P, truth)[1] < 1e-7


def test_fixed_nodes_stay_and_bad_input_is_refused():
    g, truth, _, _ = two_laps(3)
    sol = optimise(g, fixed=[0, 39])
    assert np.allclose(sol.poses[[0, 39]], g.poses[[0, 39]])
    with pytest.raises(ValueError):
        g.add_edge(0, 0, (0.0, 0.0, 0.0), sigmas=SEQ_SIGMAS)
    with pytest.raises(ValueError):
        g.add_edge(0, 1, (0.0, 0.0, 0.0), sigmas=SEQ_SIGMAS, information=np.eye(3))
    with pytest.raises(np.linalg.LinAlgError):
        g.add_edge(0, 1, (0.0, 0.0, 0.0), information=np.diag([1.0, 1.0, -1.0]))
