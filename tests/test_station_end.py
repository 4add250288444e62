"""No early end (docs/algorithms.md): central's relay tree ends a run only when nothing within the team's
reach is left to see, and says what was left when it ends."""
import numpy as np

from central.station import REACH_END, Station
from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta
from protocol import keys
from protocol.codec import decode
from protocol.messages import End, MissionConfig
from protocol.node import TickOutput

MISSION = MissionConfig((0.5, 1.0), [1, 2], {1: (0.5, 1.0, 0.0), 2: (0.8, 1.0, 0.0)}, 2.0, 40, 3600.0, 8, 0.2,
                        "known", 0.1, 1.0, 1.0, max_frontier_points=40, gather_wait_s=90.0, end_streak=5,
                        iteration_timeout_s=420.0, max_map_side_m=30.0, lost_after_s=5.0,
                        lost_wait_s=60.0, missing_wait_s=300.0)
META = GridMeta(0.05, 0.0, 0.0)


def _room(unknown_east: bool) -> np.ndarray:
    g = np.full((40, 120), FREE, dtype=np.int8)  # 6 x 2 m
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = OCCUPIED
    if unknown_east:
        g[1:-1, 70:119] = UNKNOWN
    return g


def _station(grid) -> Station:
    st = Station(MISSION)
    st.maps = {1: (grid, META, 1), 2: (grid, META, 1)}
    st.router.next_hop = lambda robot, t: robot  # both robots in reach of central
    return st


def test_a_frontier_within_reach_starts_an_iteration_with_views():
    st = _station(_room(unknown_east=True))
    out = TickOutput()
    st._start_iteration(10.0, out)
    assert st.ended is None and st.state == "running" and st.iteration == 1
    kinds = st.plan.passdown.kinds
    assert len(kinds) == 2 and "view" in kinds
    assert len(st.plan.passdown.poses) == 2


def test_the_relay_tree_hands_every_robot_its_own_post_at_once():
    from protocol.messages import FrontierList, PassDown
    st = _station(_room(unknown_east=True))
    sent = []
    st.router.send = lambda dest, ptype, payload: sent.append((dest, ptype, payload))
    st._start_iteration(10.0, TickOutput())
    lists = {(dest, ptype): decode(p, FrontierList if ptype == "frontiers" else PassDown) for dest, ptype, p in sent}
    assert sorted(lists) == [(1, "frontiers"), (1, "passdown"), (2, "frontiers"), (2, "passdown")]
    for k, robot in enumerate(st.plan.order):
        assert lists[(robot, "frontiers")].order == [robot]
        assert lists[(robot, "passdown")].poses == [tuple(st.plan.passdown.poses[k])]
        assert lists[(robot, "passdown")].kinds == [st.plan.passdown.kinds[k]]


def test_nothing_left_within_reach_ends_the_run_and_says_so():
    st = _station(_room(unknown_east=False))
    out = TickOutput()
    st._start_iteration(10.0, out)
    assert st.ended == REACH_END
    ends = [decode(v, End) for k, v in out.publish if k == keys.CONTROL_END]
    assert len(ends) == 1 and ends[0].reason == REACH_END and ends[0].within_reach == 0


def test_the_thesis_policy_reports_what_its_end_left_within_reach():
    from dataclasses import replace
    st = Station(replace(MISSION, policy="thesis"))
    grid = _room(unknown_east=True)
    st.maps = {1: (grid, META, 1), 2: (grid, META, 1)}
    st._merged()
    out = TickOutput()
    st._end(10.0, out, "every robot defaulted to its start")
    end = next(decode(v, End) for k, v in out.publish if k == keys.CONTROL_END)
    assert end.within_reach > 0  # an early end: there was more to see within reach


def _completion(st, robot, goal, version, iteration):
    from types import SimpleNamespace

    from protocol.codec import encode
    from protocol.messages import Completion
    payload = encode(Completion(iteration, robot, "arrived", "view", version, tuple(goal)))
    st._on_payload(SimpleNamespace(ptype="completion", origin=robot, payload=payload, hops=1))


def _view(st):
    kinds, poses = st.plan.passdown.kinds, st.plan.passdown.poses
    k = kinds.index("view")
    return st.plan.order[k], tuple(poses[k])


def test_a_view_whose_completion_comes_late_is_not_planned_again():
    """An excursion's robot was beyond reach when its iteration ended: its completion and map come in
    later, and the view then counts as done (its cells, still unknown, are not planned for again)."""
    grid = _room(unknown_east=True)
    st = _station(grid)
    out = TickOutput()
    st._start_iteration(10.0, out)
    robot, goal = _view(st)
    st._end_iteration(50.0, out)  # no completion came: its robot is away
    assert list(st.pending_views) == [(round(goal[0], 3), round(goal[1], 3))]
    _completion(st, robot, goal, version=2, iteration=1)
    st._start_iteration(60.0, out)  # its map (version 2) is not in yet: still pending, planned again
    assert st.pending_views and _view(st)[1] == goal
    st._end_iteration(70.0, out)
    st.maps[robot] = (grid, META, 2)  # the map it sent with the late completion, nothing more revealed
    st._start_iteration(80.0, out)
    assert (round(goal[0], 3), round(goal[1], 3)) not in st.pending_views and not st.late
    assert st.ended is not None or goal not in [tuple(p) for p in st.plan.passdown.poses]


def test_a_robot_back_from_beyond_reach_is_waited_for_before_a_plan():
    """A robot heard again whose newest map is older than its return brings what it saw out there: the
    next plan waits for that map (up to SETTLE_TIMEOUT_S)."""
    st = _station(_room(unknown_east=True))
    st.map_sent_t = {1: 5.0, 2: 5.0}
    st.back_at = {1: 9.0}
    out = TickOutput()
    st._start_iteration(10.0, out)
    assert st.iteration == 0 and st.state == "initial" and st._next_try_t == 11.0
    st._start_iteration(9.0 + st.SETTLE_TIMEOUT_S + 0.1, out)  # it never came: plan without it
    assert st.iteration == 1 and st.state == "running"


def test_views_that_stop_paying_put_excursions_first_then_end_the_run_and_say_so():
    """STALL_ITERATIONS iterations that revealed next to nothing: excursions go first from then on; as
    many again, and the relay tree's run ends. Growth does neither."""
    from central.station import STALL_CELLS_PER_ITERATION, STALL_END, STALL_ITERATIONS
    st = _station(_room(unknown_east=True))
    floor = STALL_CELLS_PER_ITERATION * MISSION.min_frontier_cells * STALL_ITERATIONS
    st.known_cells = [1000 + 100 * k for k in range(STALL_ITERATIONS + 1)]  # still paying
    worths = []
    plan = st.tree.plan
    # the iteration's plan passes the worth; the end's reach check (a plan too) leaves it out
    st.tree.plan = lambda *a: (worths.append(a[4]) if len(a) > 4 else None) or plan(*a)
    out = TickOutput()
    st._start_iteration(10.0, out)
    assert st.ended is None and st.state == "running" and st.stalled_at is None
    little = (floor - 1) // STALL_ITERATIONS
    for k in range(2 * STALL_ITERATIONS):
        st.known_cells.append(st.known_cells[-1] + little)
        st.state = "initial"
        st._start_iteration(20.0 + k, out)
        if k < 2 * STALL_ITERATIONS - 1:
            assert st.ended is None, k
    assert st.stalled_at == STALL_ITERATIONS + STALL_ITERATIONS
    assert worths[0] > 0 and worths[STALL_ITERATIONS - 1] > 0  # still paying over the window
    assert set(worths[STALL_ITERATIONS:]) == {0.0}  # stopped paying once: the excursion whenever there is one
    assert st.ended == STALL_END
    ends = [decode(v, End) for k, v in out.publish if k == keys.CONTROL_END]
    assert len(ends) == 1 and ends[0].reason == st.ended
