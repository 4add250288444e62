"""Algorithms 6 and 7 (mapcore.choice) on the situations of thesis figure 3.3 and their edge cases."""
from __future__ import annotations

import math
import random

import pytest

from mapcore.choice import Choice, FrontierPoint, backup, choose, relay_poses

SOURCE = (0.0, 0.0)
START = (0.2, -0.1)


def fp(x, y, size=10, geo=None, path=None):
    return FrontierPoint(x, y, size, geo, list(path) if path else [])


def straight(f: FrontierPoint, src=SOURCE):
    """Give a point a straight collision-free path to the source (open space)."""
    f.path = [(f.x, f.y), src]
    f.geo_dist = math.hypot(f.x - src[0], f.y - src[1])
    return f


def hierarchy(frontiers, n_robots, r, source=SOURCE):
    """Run the hierarchy: robot k gets the lists robot k-1 passed down; returns every robot's Choice."""
    out = []
    passdown: list = []
    for k in range(n_robots):
        c = choose(frontiers, passdown, source, r, n_robots - 1 - k, START)
        out.append(c)
        frontiers, passdown = c.frontiers, c.passdown
    return out


def near(a, b, tol=1e-6):
    return math.hypot(a[0] - b[0], a[1] - b[1]) <= tol


# --------------------------------------------------------------- figure 3.3 a
def test_direct_choice_three_robots_take_different_points():
    pts = [fp(1.0, 0.0, 30), fp(0.0, 1.5, 20), fp(-1.0, -1.0, 10)]
    choices = hierarchy(pts, 3, r=2.0)
    assert [c.kind for c in choices] == ["direct"] * 3
    assert [c.pose for c in choices] == [(1.0, 0.0), (0.0, 1.5), (-1.0, -1.0)]
    assert [c.chosen_index for c in choices] == [0, 0, 0]  # each takes the head of what is left
    assert all(c.passdown == [] for c in choices)
    assert choices[-1].frontiers == []


# --------------------------------------------------------------- figure 3.3 b
def test_one_robot_relay_by_backup():
    far = straight(fp(3.0, 0.0, 50))  # between r and 2r, no frontier point in between
    choices = hierarchy([far], 2, r=2.0)
    assert choices[0].kind == "backup"
    assert choices[0].pose == (3.0, 0.0)
    assert len(choices[0].passdown) == 1
    relay = choices[0].passdown[0]
    assert near(relay, (1.5, 0.0))
    assert choices[1].kind == "passdown" and near(choices[1].pose, relay)
    assert choices[1].chosen_index is None  # the relay pose is not a frontier point
    # radio chain: chosen point - robot 2 - source, every hop within r
    assert math.dist(choices[0].pose, choices[1].pose) <= 2.0
    assert math.dist(choices[1].pose, SOURCE) <= 2.0


def test_one_robot_relay_through_a_frontier_point():
    far = fp(3.0, 0.0, 50)
    mid = fp(1.5, 0.3, 5)
    choices = hierarchy([far, mid], 2, r=2.0)
    assert choices[0].kind == "relay" and choices[0].pose == (3.0, 0.0)
    assert choices[0].passdown == [(1.5, 0.3)]
    assert choices[0].frontiers == [mid]
    assert choices[1].kind == "passdown" and choices[1].pose == (1.5, 0.3)
    assert choices[1].chosen_index == 0 and choices[1].frontiers == []  # erased from FrontierList


# --------------------------------------------------------------- figure 3.3 c
def test_two_robot_relay_through_frontier_points():
    far = fp(5.0, 0.0, 80)
    m1 = fp(3.4, 0.0, 8)
    m2 = fp(1.7, 0.0, 4)
    choices = hierarchy([far, m1, m2], 3, r=2.0)
    assert [c.kind for c in choices] == ["relay", "passdown", "passdown"]
    # ordered from the candidate toward the source: robot 2 takes the relay next to the candidate
    assert choices[0].passdown == [(3.4, 0.0), (1.7, 0.0)]
    assert [c.pose for c in choices] == [(5.0, 0.0), (3.4, 0.0), (1.7, 0.0)]
    chain = [c.pose for c in choices] + [SOURCE]
    assert all(math.dist(a, b) <= 2.0 for a, b in zip(chain, chain[1:]))
    assert choices[-1].frontiers == [] and choices[-1].passdown == []


def test_two_robot_relay_by_backup_along_a_bent_path():
    # The point is 4 m away (beyond r = 3 even through walls) and 8 m along the corridor: 2 relays.
    path = [(4.0, 0.0), (4.0, 2.0), (0.0, 2.0), (0.0, 0.0)]
    far = fp(4.0, 0.0, 40, geo=8.0, path=path)
    choices = hierarchy([far], 3, r=3.0)
    assert choices[0].kind == "backup"
    relays = choices[0].passdown
    # equal arc spacing 8 / 3 from the point, both relays on the middle leg, point side first
    assert len(relays) == 2
    assert near(relays[0], (4.0 - (8 / 3 - 2.0), 2.0), 1e-9)
    assert near(relays[1], (4.0 - (16 / 3 - 2.0), 2.0), 1e-9)
    assert [c.kind for c in choices[1:]] == ["passdown", "passdown"]
    assert [c.pose for c in choices[1:]] == relays
    chain = [choices[0].pose, *relays, SOURCE]
    assert all(math.dist(a, b) <= 3.0 for a, b in zip(chain, chain[1:]))


# ---------------------------------------------------------------- validity
def test_point_invalid_when_relays_exceed_robots_below():
    far = fp(5.0, 0.0, 80)
    m1 = fp(3.4, 0.0, 8)
    m2 = fp(1.7, 0.0, 4)
    one = choose([far, m1, m2], [], SOURCE, 2.0, robots_below=1, start_pose=START)
    assert one.kind == "relay" and one.pose == (3.4, 0.0) and one.chosen_index == 1
    assert one.passdown == [(1.7, 0.0)]
    assert one.frontiers == [far, m2]
    zero = choose([far, m1, m2], [], SOURCE, 2.0, robots_below=0, start_pose=START)
    assert zero.kind == "direct" and zero.pose == (1.7, 0.0)


def test_unreachable_chain_is_invalid_even_with_many_robots():
    # A gap wider than r breaks the chain; no geodesic path known either -> start pose.
    pts = [fp(6.0, 0.0), fp(4.5, 0.0)]
    c = choose(pts, [], SOURCE, 2.0, robots_below=5, start_pose=START)
    assert c.kind == "start" and c.pose == START and c.passdown == [] and c.frontiers == pts


def _g_geometry():
    far = fp(4.0, 0.0, 90)
    p1 = fp(2.7, 1.2)
    p2 = fp(1.2, 1.2)
    fillers = [fp(50.0 + k, 50.0) for k in range(6)]  # unreachable points only shift the ranks
    q = fp(2.0, 0.0)  # rank 9: one relay, but a low-ranked one
    return [far, p1, p2, *fillers, q]


def test_g_prefers_high_ranked_relays_over_one_low_ranked_relay():
    pts = _g_geometry()
    c = choose(pts, [], SOURCE, 2.2, robots_below=2, start_pose=START)
    # g(P1, P2) = (1 + 1) + (2 + 1) = 5  <  g(Q) = 9 + 1 = 10
    assert c.kind == "relay" and c.pose == (4.0, 0.0)
    assert c.passdown == [(2.7, 1.2), (1.2, 1.2)]


def test_g_with_rank_weight_zero_prefers_fewer_robots():
    pts = _g_geometry()
    c = choose(pts, [], SOURCE, 2.2, robots_below=2, start_pose=START, w_r=0.0, w_n=1.0)
    assert c.passdown == [(2.0, 0.0)]


def test_g_picks_the_higher_ranked_of_two_single_relays():
    far = fp(3.0, 0.0, 90)
    low = fp(1.5, 0.05)  # closest to the straight line, but ranked 5
    high = fp(1.5, -0.6)  # ranked 2
    pts = [far, fp(40, 0), high, fp(41, 0), fp(42, 0), low]
    c = choose(pts, [], SOURCE, 2.0, robots_below=1, start_pose=START)
    assert c.passdown == [(1.5, -0.6)]


def test_first_valid_candidate_in_list_order_wins():
    pts = [fp(9.0, 9.0, 100), fp(1.0, 1.0, 50), fp(0.5, 0.0, 20)]
    c = choose(pts, [], SOURCE, 2.0, robots_below=2, start_pose=START)
    assert c.kind == "direct" and c.pose == (1.0, 1.0) and c.chosen_index == 1
    assert c.frontiers == [pts[0], pts[2]]


# ---------------------------------------------------------------- passdown
def test_passdown_matches_frontier_within_tolerance_and_does_not_mutate_inputs():
    pts = [fp(1.0, 1.0), fp(2.0, 0.0)]
    pd = [(2.03, 0.01), (5.0, 5.0)]
    c = choose(pts, pd, SOURCE, 2.0, robots_below=1, start_pose=START)
    assert c.kind == "passdown" and c.pose == (2.03, 0.01)
    assert c.chosen_index == 1 and c.frontiers == [pts[0]]
    assert c.passdown == [(5.0, 5.0)]
    assert len(pts) == 2 and pd == [(2.03, 0.01), (5.0, 5.0)]
    far = choose(pts, [(2.2, 0.0)], SOURCE, 2.0, robots_below=1, start_pose=START)
    assert far.chosen_index is None and far.frontiers == pts  # 0.2 m off: not that frontier point


# ------------------------------------------------------------------ backup
def test_backup_limit_counts_this_robot_and_the_robots_below():
    f = straight(fp(3.9, 0.0))
    assert backup([f], SOURCE, 2.0, robots_below=1, start_pose=START).kind == "backup"
    g = straight(fp(4.1, 0.0))
    c = backup([g], SOURCE, 2.0, robots_below=1, start_pose=START)
    assert c.kind == "start" and c.pose == START and c.passdown == [] and c.frontiers == [g]


def test_backup_skips_points_without_geodesic_distance_and_takes_list_order():
    a = fp(3.0, 0.0)  # no path known
    b = straight(fp(0.0, 3.0))
    c_ = straight(fp(-3.0, 0.0))
    c = backup([a, b, c_], SOURCE, 2.0, robots_below=1, start_pose=START)
    assert c.pose == (0.0, 3.0) and c.chosen_index == 1 and c.frontiers == [a, c_]


def test_start_fallback_when_nothing_qualifies():
    pts = [straight(fp(10.0, 0.0)), fp(0.5, 12.0)]
    c = choose(pts, [], SOURCE, 2.0, robots_below=2, start_pose=START)
    assert isinstance(c, Choice)
    assert c.kind == "start" and c.pose == START and c.passdown == [] and c.chosen_index is None
    assert choose([], [], SOURCE, 2.0, 3, START).kind == "start"


# -------------------------------------------------------------- relay_poses
def test_relay_poses_count_and_exact_boundaries():
    assert relay_poses([(0, 0), (2.0, 0)], 2.0) == []
    assert relay_poses([(0, 0), (4.0, 0)], 2.0) == [(2.0, 0.0)]
    assert len(relay_poses([(0, 0), (4.01, 0)], 2.0)) == 2
    assert relay_poses([(1, 1)], 2.0) == []
    with pytest.raises(ValueError):
        relay_poses([(0, 0), (1, 0)], 0.0)


def test_relay_spacing_never_exceeds_r_on_random_polylines():
    rnd = random.Random(7)
    for _ in range(200):
        n = rnd.randint(2, 8)
        path = [(rnd.uniform(-6, 6), rnd.uniform(-6, 6)) for _ in range(n)]
        r = rnd.uniform(0.5, 5.0)
        relays = relay_poses(path, r)
        length = sum(math.dist(a, b) for a, b in zip(path, path[1:]))
        assert len(relays) == max(0, math.ceil(length / r - 1e-9) - 1)
        chain = [path[0], *relays, path[-1]]
        assert all(math.dist(a, b) <= r + 1e-9 for a, b in zip(chain, chain[1:]))
