import pytest

from world.geometry import rect_edges
from world.radio import Medium, Transmission


def tx(src, dst, data=b"x", kind="beacon", origin=None):
    return Transmission(src, dst, data, kind, src if origin is None else origin)


POS = {0: (0.0, 0.0), 1: (1.0, 0.0), 2: (2.5, 0.0), 3: (0.0, 1.4)}


def test_broadcast_reaches_nodes_in_range_only():
    m = Medium(range_m=1.5)
    rx = m.deliver([tx(0, -1, b"hello")], POS)
    assert rx == {0: [], 1: [b"hello"], 2: [], 3: [b"hello"]}
    c = m.counts
    assert (c["sent"], c["delivered"], c["dropped_range"]) == (1, 2, 1)
    assert c["bytes_by_type"] == {"beacon": 5}


def test_unicast_in_and_out_of_range_and_dead():
    m = Medium(range_m=1.5)
    rx = m.deliver([tx(1, 2, b"a"), tx(1, 0, b"b"), tx(0, 2, b"c"), tx(1, 9, b"d")], POS)
    assert rx[2] == [b"a"] and rx[0] == [b"b"] and rx[1] == [] and rx[3] == []
    c = m.counts
    assert c["sent"] == 4 and c["delivered"] == 2
    assert c["dropped_range"] == 1 and c["dropped_dead"] == 1
    # A dead sender gets nothing through either.
    m.deliver([tx(7, -1)], POS)
    assert m.counts["dropped_dead"] == 2 and m.counts["sent"] == 5


def test_order_relayed_and_bytes():
    m = Medium(range_m=10.0)
    frames = [tx(1, -1, b"1", "map"), tx(2, 1, b"22", "map", origin=3), tx(3, -1, b"333", "hier", origin=0)]
    rx = m.deliver(frames, POS)
    assert rx[1] == [b"22", b"333"]
    assert rx[0] == [b"1", b"333"]
    assert rx[2] == [b"1", b"333"]
    c = m.counts
    assert c["relayed"] == 2
    assert c["bytes_by_type"] == {"map": 3, "hier": 3}
    assert c["delivered"] == 3 + 1 + 3
    # Counters accumulate across ticks.
    m.deliver(frames, POS)
    assert m.counts["sent"] == 6 and m.counts["bytes_by_type"]["map"] == 6


def test_range_boundary_is_inclusive():
    m = Medium(range_m=1.0)
    assert m.deliver([tx(0, 1)], {0: (0, 0), 1: (1.0, 0)})[1] == [b"x"]
    assert m.deliver([tx(0, 1)], {0: (0, 0), 1: (1.0001, 0)})[1] == []


def test_walls_block_only_with_occlusion():
    wall = rect_edges([[0.4, -1.0, 0.6, 1.0]])       # a box between nodes 0 and 1
    pos = {0: (0.0, 0.0), 1: (1.0, 0.0), 2: (0.0, 1.5)}
    through = Medium(range_m=3.0, segments=wall)
    assert through.deliver([tx(0, 1)], pos)[1] == [b"x"]   # disk model: walls do not matter
    occ = Medium(range_m=3.0, occlusion=True, segments=wall)
    rx = occ.deliver([tx(0, -1)], pos)
    assert rx[1] == [] and rx[2] == [b"x"]
    assert occ.counts["dropped_occluded"] == 1 and occ.counts["delivered"] == 1
    assert occ.blocked(pos[0], pos[1]) and not occ.blocked(pos[0], pos[2])
    assert not occ.blocked((0, 2), (1, 2))                 # passes above the wall
    assert occ.blocked((0, 0.99), (1, 0.99))
    assert occ.links(pos) == [(0, 2)]
    assert through.links(pos) == [(0, 1), (0, 2), (1, 2)]


def test_random_drops_are_seeded():
    pos = {i: (0.1 * i, 0.0) for i in range(6)}
    frames = [tx(i % 6, -1) for i in range(200)]

    def run(seed, p):
        m = Medium(range_m=5.0, drop_prob=p, seed=seed)
        return m.deliver(frames, pos), m.counts

    a, ca = run(1, 0.3)
    b, cb = run(1, 0.3)
    _, cc = run(2, 0.3)
    assert a == b and ca == cb
    assert ca["dropped_random"] != cc["dropped_random"]
    assert ca["dropped_random"] + ca["delivered"] == 1000
    assert ca["dropped_random"] / 1000 == pytest.approx(0.3, abs=0.05)
    _, all_lost = run(0, 1.0)
    assert all_lost["delivered"] == 0 and all_lost["dropped_random"] == 1000
    _, none_lost = run(0, 0.0)
    assert none_lost["dropped_random"] == 0


def test_links_and_empty():
    m = Medium(range_m=1.5)
    assert m.links(POS) == [(0, 1), (0, 3), (1, 2)]
    assert m.deliver([], POS) == {0: [], 1: [], 2: [], 3: []}
    assert m.counts["sent"] == 0
