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
