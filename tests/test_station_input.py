"""What central accepts from the radio: forged map versions and map bombs are refused and counted, and
a robot's real maps still get in afterwards."""
import zlib

import numpy as np

from central.station import Station
from protocol.codec import deflate_cells, encode
from protocol.messages import KIND_DATA, Frame, MapUpdate, MissionConfig
from protocol.node import TickInput

MISSION = MissionConfig((0.0, 0.0), [1, 2], {1: (0.5, 0.0, 0.0), 2: (1.0, 0.0, 0.0)}, 4.0, 40, 3600.0, 8, 0.2,
                        "known", 0.1, 1.0, 1.0, max_frontier_points=40, gather_wait_s=90.0, end_streak=5,
                        iteration_timeout_s=420.0, max_map_side_m=30.0, lost_after_s=5.0,
                        lost_wait_s=60.0, missing_wait_s=300.0)


def _map_frame(seq: int, version: int, cells: bytes, rows: int = 40, cols: int = 40, res: float = 0.05,
               sent_t: float = 1.0) -> Frame:
    msg = MapUpdate(2, version, sent_t, rows, cols, res, (-1.0, -1.0), cells)
    return Frame(2, 0, KIND_DATA, 2, 0, seq, 16, 1, "map", encode(msg))


def _tick(station: Station, k: int, frames) -> None:
    station.step(TickInput(k, k * 0.1, frames))


def test_forged_versions_and_bombs_are_refused_and_counted():
    st = Station(MISSION)
    grid = np.zeros((40, 40), np.int8)
    bomb = zlib.compress(bytes(64 << 20), 9)  # 64 MiB of zeros in about 64 KiB
    _tick(st, 10, [_map_frame(1, 10 ** 9, deflate_cells(grid)),             # far ahead of the clock
                   _map_frame(2, 3, bomb),                                   # declared 40 x 40
                   _map_frame(3, 4, bomb, rows=16384, cols=16384),           # declared 820 m wide
                   _map_frame(4, 5, deflate_cells(grid), res=1e-4)])         # cells far below 1 cm
    assert 2 not in st.maps
    assert st.rejects.by_reason == {"map version ahead of the clock": 1,
                                    "map cells do not match the declared shape": 1,
                                    "map larger than the mission allows": 1, "map resolution below 1 cm": 1}
    _tick(st, 11, [_map_frame(5, 6, deflate_cells(grid))])                 # the robot's real map gets in
    assert st.maps[2][2] == 6 and st.maps[2][0].shape == (40, 40)


def test_a_version_may_lead_the_last_one_only_by_the_ticks_since_it_was_sent():
    st = Station(MISSION)
    grid = deflate_cells(np.zeros((40, 40), np.int8))
    _tick(st, 10, [_map_frame(1, 3, grid, sent_t=0.5)])
    assert st.maps[2][2] == 3
    # at tick 12, 7 ticks after version 3 was sent at tick 5: up to version 3 + 7 + 1
    _tick(st, 12, [_map_frame(2, 12, grid, sent_t=1.1), _map_frame(3, 4, grid, sent_t=1.3)])
    assert st.rejects.by_reason == {"map version ahead of the clock": 1, "map sent after now": 1}
    _tick(st, 13, [_map_frame(4, 10, grid, sent_t=1.1)])  # relayed late, still plausible
    assert st.maps[2][2] == 10
    # a newer version claiming to be sent long ago would stretch the bound for the next one: refused;
    # an older version arriving late is no forgery, just stale
    _tick(st, 14, [_map_frame(5, 11, grid, sent_t=-1e6), _map_frame(6, 9, grid, sent_t=0.9)])
    assert st.rejects.by_reason["map sent before the newest one"] == 1 and st.maps[2][2] == 10
    assert sum(st.rejects.by_reason.values()) == 3


def _completion(robot: int, seq: int, kind: str, iteration: int = 0) -> Frame:
    from protocol.messages import Completion
    msg = Completion(iteration, robot, "arrived", kind, 1, (0.0, 0.0))
    return Frame(robot, 0, KIND_DATA, robot, 0, seq, 16, 1, "completion", encode(msg))


def test_the_operator_s_home_stops_the_iterations_and_ends_once_every_robot_is_back():
    from central.station import HOME_END
    from protocol.messages import Home

    st = Station(MISSION)
    _tick(st, 10, [])
    st.on_home(Home(1.0))
    _tick(st, 11, [])
    assert st.state == "home" and st.ended is None
    assert sorted(p.target for p in st.router._outbox.values() if p.ptype == "home") == [1, 2]
    # a completion that is not the robot's own does not count; robot 1's own does, robot 2's ends the run
    _tick(st, 12, [_completion(1, 1, "home"), Frame(1, 0, KIND_DATA, 1, 0, 2, 16, 1, "completion",
                                                   _completion(2, 2, "home").payload)])
    assert st.homed == {1} and st.ended is None
    _tick(st, 13, [_completion(2, 3, "home")])
    assert st.ended == HOME_END and st.state == "home"
    st.on_home(Home(2.0))  # a second one after the end changes nothing
    assert not st.home_asked


def test_home_waits_for_a_robot_lost_lately_and_not_for_one_lost_long_ago():
    """A robot lost lately is most likely beyond reach on an excursion and hears "home" once back in
    reach: the run waits for it; one lost for missing_wait_s is not waited for."""
    from central.station import HOME_END
    from protocol.messages import Home
    for lost_for, ends in ((10.0, False), (MISSION.missing_wait_s + 1.0, True)):
        st = Station(MISSION)
        _tick(st, 10, [])
        st.on_home(Home(1.0))
        _tick(st, 11, [])
        st.presence.lost_at[2] = 1.2 - lost_for  # robot 2 went silent this long before tick 12
        _tick(st, 12, [_completion(1, 1, "home")])
        assert (st.ended == HOME_END) == ends, lost_for
