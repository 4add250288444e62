"""The relay-tree policy's pieces as pure functions: the relay graph, viewpoints, the tree, the hand-down."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from central import greedy_policy
from central.tree_policy import UNSEEN_TRIES, TreePolicy
from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta
from mapcore.relay_graph import RelayGraph, _adjacency, disk, hop_levels, line_of_sight
from mapcore.relay_tree import HOLD, RELAY, VIEW, assign, choose_posts, plan
from mapcore.viewpoints import score, visible_unknown
from protocol.hierarchy import handed_to
from protocol.messages import FrontierList, PassDown

RES = 0.05
META = GridMeta(RES, 0.0, 0.0)


def _brute_hops(xy, source, r, seeds=()):
    """Fewest hops by Floyd-Warshall over source + nodes (the oracle for the breadth-first search)."""
    pts = np.vstack([np.asarray(source, float)[None], xy])
    n = len(pts)
    d = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
    hop = np.where(d <= r, 1.0, np.inf)
    np.fill_diagonal(hop, 0.0)
    for k in range(n):
        hop = np.minimum(hop, hop[:, k, None] + hop[None, k, :])
    best = hop[0, 1:].copy()
    for s in seeds:
        best = np.minimum(best, hop[s + 1, 1:])
    return np.where(np.isfinite(best), best, -1).astype(int)


@pytest.mark.parametrize("seed", range(6))
def test_hops_equal_brute_force(seed):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 10, size=(40, 2))
    g = RelayGraph(xy, (0.0, 0.0), 2.5, disk(2.5))
    assert np.array_equal(g.hops_from().hops, _brute_hops(xy, (0, 0), 2.5))
    seeds = [int(s) for s in rng.choice(40, size=3, replace=False)]
    h = g.hops_from(seeds)
    assert np.array_equal(h.hops, _brute_hops(xy, (0, 0), 2.5, seeds))
    # every chain is a real chain: consecutive posts within range, ending at a seed or the source
    for i in np.flatnonzero(h.hops > 0):
        chain = h.chain(int(i))
        assert len(chain) == h.hops[i]
        ends = [tuple(xy[c]) for c in chain]
        for a, b in zip(ends, ends[1:]):
            assert math.dist(a, b) <= 2.5 + 1e-9
        last = xy[chain[-1]]
        assert (math.dist(last, (0, 0)) <= 2.5 + 1e-9
                or any(math.dist(last, xy[s]) <= 2.5 + 1e-9 for s in seeds))


@pytest.mark.parametrize("chunk", [1, 7, 512])
def test_adjacency_is_every_link_once_per_direction_in_order(chunk):
    # built a block of rows at a time: the blocks' seams must not drop, repeat or reorder a link
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 8, size=(60, 2))
    src = np.array([0.5, 0.5])
    adj, near = _adjacency(cKDTree(xy), xy, src, 2.0, disk(2.0), chunk=chunk)
    n = len(xy)
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
    for r in range(n):
        want = [j for j in range(n) if j != r and d[r, j] <= 2.0] + ([n] if math.dist(xy[r], src) <= 2.0 else [])
        assert adj.indices[adj.indptr[r]:adj.indptr[r + 1]].tolist() == want
    assert near.tolist() == [j for j in range(n) if math.dist(xy[j], src) <= 2.0]
    assert adj.indices[adj.indptr[n]:].tolist() == near.tolist()
    assert (adj != adj.T).nnz == 0


def test_hop_levels_match_the_graph():
    rng = np.random.default_rng(7)
    xy = rng.uniform(0, 12, size=(60, 2))
    levels = hop_levels(xy, (0, 0), 3.0, disk(3.0), max_hops=4)
    brute = _brute_hops(xy, (0, 0), 3.0)
    assert np.array_equal(levels, np.where((brute >= 1) & (brute <= 4), brute, 0))


def _room(h=40, w=80):
    """A free room inside walls, every cell known."""
    g = np.full((h, w), FREE, dtype=np.int8)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = OCCUPIED
    return g


def test_line_of_sight_is_blocked_by_a_wall_and_by_unknown():
    g = _room()
    g[1:-1, 40] = OCCUPIED
    link = line_of_sight(g, META, 3.0)
    a, b = np.array([[1.0, 1.0]]), np.array([[3.0, 1.0]])
    assert not link(a, b)[0]
    assert link(np.array([[0.5, 1.0]]), np.array([[1.9, 1.0]]))[0]
    g[1:-1, 40] = UNKNOWN
    assert not line_of_sight(g, META, 3.0)(a, b)[0]
    assert disk(3.0)(a, b)[0]  # the default radio reaches through


def test_viewpoint_sees_unknown_in_range_and_not_through_walls():
    g = _room()
    g[1:-1, 60:79] = UNKNOWN  # the east part unknown
    cells = np.array([[20, 50], [20, 5]])  # 0.5 m from the unknown; 2.75 m from it
    near, far = visible_unknown(g, META, cells, range_m=3.5)
    assert len(near) > 20 and len(far) > 0
    assert all(g.ravel()[near] == UNKNOWN)
    # a wall between the far viewpoint and the unknown hides it
    g[1:-1, 30] = OCCUPIED
    assert len(visible_unknown(g, META, cells[1:], range_m=3.5)[0]) == 0
    # out of range: nothing
    assert len(visible_unknown(g, META, cells[:1], range_m=0.3)[0]) == 0


def test_score_weighs_gain_against_travel():
    assert score(100, 0.0) > score(100, 5.0)
    assert score(100, 1.0) > score(10, 1.0)


def _corridor_graph(length=10.0, step=0.5):
    xs = np.arange(step, length + 1e-9, step)
    return RelayGraph(np.column_stack([xs, np.zeros_like(xs)]), (0.0, 0.0), 2.0, disk(2.0)), xs


def test_choose_posts_chains_a_far_view_through_relays():
    g, xs = _corridor_graph()
    seen = [np.zeros(0, dtype=np.int64) for _ in xs]
    seen[-1] = np.arange(50)  # only the far end (10 m: 5 hops) reveals anything
    travel = np.zeros(len(xs))
    posts = choose_posts(g, seen, robots=5, travel_m=travel, min_gain=8)
    assert [p.kind for p in posts].count(VIEW) == 1 and [p.kind for p in posts].count(RELAY) == 4
    chain = [(0.0, 0.0)] + sorted(p.xy for p in posts)
    assert all(math.dist(a, b) <= 2.0 + 1e-9 for a, b in zip(chain, chain[1:]))
    # four robots cannot reach it
    assert choose_posts(g, seen, robots=4, travel_m=travel, min_gain=8) == []


def test_relays_are_shared_between_branches():
    # a T: the stem from the source to a junction, two arms; each arm's end needs the stem's relays
    stem = [(x, 0.0) for x in np.arange(0.5, 4.01, 0.5)]
    arm_n = [(4.0, y) for y in np.arange(0.5, 2.01, 0.5)]
    arm_s = [(4.0, -y) for y in np.arange(0.5, 2.01, 0.5)]
    xy = np.array(stem + arm_n + arm_s)
    g = RelayGraph(xy, (0.0, 0.0), 2.0, disk(2.0))
    seen = [np.zeros(0, dtype=np.int64) for _ in xy]
    n_end, s_end = len(stem) + len(arm_n) - 1, len(xy) - 1
    seen[n_end], seen[s_end] = np.arange(0, 40), np.arange(100, 140)
    posts = choose_posts(g, seen, robots=4, travel_m=np.zeros(len(xy)), min_gain=8)
    views = {p.node for p in posts if p.kind == VIEW}
    assert views == {n_end, s_end}  # one chain per robot would need 3 + 3 robots
    held = [(0.0, 0.0)] + [p.xy for p in posts]
    for p in posts:  # every post hears a post nearer the source, or the source
        assert any(q != p.xy and math.dist(q, p.xy) <= 2.0 + 1e-9 and math.dist(q, (0, 0)) < math.dist(p.xy, (0, 0))
                   for q in held)


def test_assign_minimises_total_travel_and_plan_holds_the_rest():
    g, xs = _corridor_graph()
    seen = [np.zeros(0, dtype=np.int64) for _ in xs]
    seen[1] = np.arange(20)  # 1.0 m
    travel = np.vstack([np.abs(xs - 9.0), np.abs(xs - 1.0), np.abs(xs - 5.0)])  # robots at 9, 1, 5 m
    posts = plan(g, seen, [(9.0, 0.0), (1.0, 0.0), (5.0, 0.0)], travel, min_gain=8)
    assert posts[1].kind == VIEW and posts[1].xy == (1.0, 0.0)
    assert posts[0].kind == HOLD and posts[0].xy == (9.0, 0.0) and posts[2].kind == HOLD
    who = assign([posts[1]], travel)
    assert who == {0: 1}


def _explored_half():
    """A 4 x 2 m room whose east half is unknown; the source at its west end."""
    g = _room(40, 80)
    g[1:-1, 45:79] = UNKNOWN
    return g


def test_tree_policy_plans_a_view_and_reports_what_is_within_reach():
    g = _explored_half()
    tp = TreePolicy((0.3, 1.0), range_m=2.0, lidar_range_m=3.5, robot_radius=0.2, min_gain=8)
    res = tp.plan(g, META, [(0.4, 1.0), (0.5, 1.2)])
    assert res.views >= 1 and res.reach.cells > 0
    # a fully known map leaves nothing within reach: the run may end
    full = _room(40, 80)
    res = tp.plan(full, META, [(0.4, 1.0)])
    assert res.views == 0 and res.reach.cells == 0


def test_cells_viewed_in_vain_are_left_out():
    g = _explored_half()
    tp = TreePolicy((0.3, 1.0), range_m=2.0, lidar_range_m=3.5, robot_radius=0.2, min_gain=8)
    res = tp.plan(g, META, [(0.4, 1.0)])
    expected = next(iter(res.expected.values()))
    for _ in range(UNSEEN_TRIES):
        tp.viewed(g, META, expected)  # the map did not change: every cell stayed unknown
    again = tp.plan(g, META, [(0.4, 1.0)])
    assert again.reach.unobservable >= len(expected)
    assert again.reach.cells < res.reach.cells


def test_greedy_sends_each_robot_to_a_different_nearest_frontier():
    g = _room(40, 160)
    g[1:-1, 1:10] = UNKNOWN  # west end unknown
    g[1:-1, 150:159] = UNKNOWN  # east end unknown
    posts = greedy_policy.plan(g, META, (4.0, 1.0), [(1.0, 1.0), (7.0, 1.0)], 0.2, 8)
    assert [p.kind for p in posts] == [VIEW, VIEW]
    assert posts[0].xy[0] < 2.0 and posts[1].xy[0] > 6.0


def test_planned_posts_go_down_the_hierarchy_with_their_kinds():
    order = [1, 2, 3]
    fl = FrontierList(1, 0, order, (0.0, 0.0), 2.0, [], {r: (0.0, 0.0, 0.0) for r in order}, 1.0, 1.0)
    pd = PassDown(1, 0, [(1.0, 0.0), (2.0, 0.0), (0.5, 0.5)], [RELAY, VIEW, HOLD])
    handed = handed_to(fl, pd)
    from protocol.hierarchy import choose_from
    got = {r: choose_from(*handed[r], r) for r in order}
    assert [got[r].kind for r in order] == [RELAY, VIEW, HOLD]
    assert [got[r].pose for r in order] == [(1.0, 0.0), (2.0, 0.0), (0.5, 0.5)]


def test_planned_posts_handed_directly_are_what_the_hand_down_gives_and_nothing_is_handed_on():
    from protocol.hierarchy import choose_from, handed_directly
    order = [3, 1, 2]
    fl = FrontierList(4, 1, order, (0.0, 0.0), 2.0, [], {r: (float(r), 0.0, 0.0) for r in order}, 1.0, 1.0)
    pd = PassDown(4, 1, [(1.0, 0.0), (2.0, 0.0), (0.5, 0.5)], [RELAY, VIEW, HOLD])
    down = handed_to(fl, pd)
    direct = handed_directly(fl, pd)
    assert sorted(direct) == sorted(order)
    for r in order:
        mine, post = direct[r]
        assert mine.order == [r] and mine.transforms == {r: (float(r), 0.0, 0.0)}  # nobody to hand on to
        assert (mine.iteration, mine.revision, post.iteration, post.revision) == (4, 1, 4, 1)
        a, b = choose_from(mine, post, r), choose_from(*down[r], r)
        assert (a.pose, a.kind) == (b.pose, b.kind)
        assert a.passdown == []


def test_a_central_plan_without_a_post_for_every_robot_is_refused():
    from protocol.hierarchy import handed_directly
    fl = FrontierList(1, 0, [1, 2], (0.0, 0.0), 2.0, [], {1: (0.0, 0.0, 0.0), 2: (0.0, 0.0, 0.0)}, 1.0, 1.0)
    with pytest.raises(ValueError, match="2 robots, 1 posts"):
        handed_directly(fl, PassDown(1, 0, [(1.0, 0.0)], [VIEW]))


def test_brute_force_tree_is_no_better_on_a_small_map():
    """On a small graph, the greedy tree reveals as much as the best of every set of posts that a team
    of n could hold (an exhaustive search), when the best branch is the greedy's first."""
    g, xs = _corridor_graph(length=6.0, step=1.0)  # nodes at 1..6 m, hops of 2 m
    seen = [np.arange(10 * i, 10 * i + 10) for i in range(len(xs))]
    seen[-1] = np.arange(100, 200)
    posts = choose_posts(g, seen, robots=3, travel_m=np.zeros(len(xs)), min_gain=1)
    got = len(np.unique(np.concatenate([seen[p.node] for p in posts])))
    best = 0
    for k in range(1, 4):
        for combo in itertools.combinations(range(len(xs)), k):
            held = [(0.0, 0.0)] + [(xs[i], 0.0) for i in combo]
            if all(any(math.dist((xs[i], 0.0), q) <= 2.0 and q[0] < xs[i] for q in held) for i in combo):
                best = max(best, len(np.unique(np.concatenate([seen[i] for i in combo]))))
    assert got == best


def test_a_view_beyond_reach_is_an_excursion_with_relays_toward_it():
    g, xs = _corridor_graph()
    seen = [np.zeros(0, dtype=np.int64) for _ in xs]
    seen[-1] = np.arange(50)  # the far end needs 5 hops; a team of 3 has 3
    travel = np.vstack([xs, xs, xs])
    posts = plan(g, seen, [(0.5, 0.0)] * 3, travel, min_gain=8)
    kinds = sorted(p.kind for p in posts)
    assert kinds == [RELAY, RELAY, VIEW]
    view = next(p for p in posts if p.kind == VIEW)
    relays = sorted(p.xy[0] for p in posts if p.kind == RELAY)
    assert view.xy == (10.0, 0.0)
    assert relays[0] <= 2.0 and relays[1] - relays[0] <= 2.0  # a chain from the source, as far as it goes
    # nothing worth a robot anywhere: no posts at all, every robot holds
    none = plan(g, [np.zeros(0, dtype=np.int64) for _ in xs], [(0.5, 0.0)], travel[:1], min_gain=8)
    assert [p.kind for p in none] == [HOLD]


def test_a_view_beyond_reach_worth_much_more_than_what_is_within_reach_goes_first():
    """EXCURSION_WORTH: 10 cells within reach against 50 beyond it: the excursion; 20 against 50: the
    view within reach (the excursion waits until that is seen)."""
    from mapcore.relay_tree import EXCURSION_WORTH
    g, xs = _corridor_graph()
    travel = np.vstack([xs, xs, xs])
    for near_cells, kind_at_far_end in ((10, VIEW), (20, None)):
        seen = [np.zeros(0, dtype=np.int64) for _ in xs]
        seen[1] = np.arange(100, 100 + near_cells)  # within reach
        seen[-1] = np.arange(50)  # 5 hops out; a team of 3 has 3
        assert (EXCURSION_WORTH * near_cells < 50) == (kind_at_far_end == VIEW)
        posts = plan(g, seen, [(0.5, 0.0)] * 3, travel, min_gain=8)
        view = next(p for p in posts if p.kind == VIEW)
        assert (view.xy == (10.0, 0.0)) == (kind_at_far_end == VIEW)
        # worth 0 (central's, once the views within reach stopped paying): the excursion either way, the
        # best-scored view anywhere a robot can drive to, with relays toward it
        from mapcore.relay_tree import excursion
        far = excursion(g, seen, 3, travel.min(axis=0), 8)
        got = plan(g, seen, [(0.5, 0.0)] * 3, travel, min_gain=8, excursion_worth=0.0)
        assert sorted(p.xy for p in got if p.kind != HOLD) == sorted(p.xy for p in far)
