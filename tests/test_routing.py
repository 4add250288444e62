"""The routing layer as pure code: a tiny disk medium moves frames between Routers tick by tick."""
import math


from protocol.codec import decode, encode
from protocol.messages import BROADCAST, BeaconVector, Frame
from protocol.routing import Router

DT = 0.1


class Net:
    """Nodes at fixed positions; frames sent in a tick are heard in the next, within range ``r``."""

    def __init__(self, positions, r=4.0):
        self.pos = dict(positions)
        self.r = r
        self.routers = {n: Router(n) for n in self.pos}
        self.inbox = {n: [] for n in self.pos}
        self.t = 0.0
        self.delivered = {n: [] for n in self.pos}
        self.transmissions = []

    def step(self, n=1):
        for _ in range(n):
            outgoing = []
            for nid in sorted(self.routers):
                rt = self.routers[nid]
                for raw in self.inbox[nid]:
                    self.delivered[nid] += rt.receive(decode(raw, Frame), self.t)
                self.inbox[nid] = []
                for f in rt.poll(self.t):
                    assert f.src == nid
                    outgoing.append(f)
            for f in outgoing:
                self.transmissions.append(f)
                for rid in sorted(self.routers):
                    if rid == f.src or (f.dst != BROADCAST and f.dst != rid):
                        continue
                    if math.dist(self.pos[f.src], self.pos[rid]) <= self.r:
                        self.inbox[rid].append(encode(f))
            self.t = round(self.t + DT, 6)


def chain():
    # 0 -- 1 -- 2 -- 3, 3 m apart, range 4: only neighbours hear each other
    return Net({0: (0, 0), 1: (3, 0), 2: (6, 0), 3: (9, 0)})


def test_next_hop_toward_central_and_back():
    net = chain()
    net.step(20)
    assert net.routers[3].next_hop(0, net.t) == 2
    assert net.routers[2].next_hop(0, net.t) == 1
    assert net.routers[1].next_hop(0, net.t) == 0
    assert net.routers[0].next_hop(3, net.t) == 1
    assert net.routers[0].routes[3].hops == 3
    assert net.routers[1].live_neighbours(net.t) == [0, 2]


def test_reliable_delivery_over_three_hops_records_hops():
    net = chain()
    net.step(20)
    net.routers[3].send(0, "map", b"hello")
    net.step(10)
    got = [d for d in net.delivered[0] if d.ptype == "map"]
    assert len(got) == 1 and got[0].payload == b"hello" and got[0].origin == 3
    assert got[0].hops == 3
    assert net.routers[3].pending() == 0  # acknowledged end to end
    assert net.routers[1].stats["forwarded"] >= 2  # data one way, ack the other


def test_route_expires_when_a_node_vanishes_and_comes_back():
    net = chain()
    net.step(20)
    relay = net.pos.pop(2)  # node 2 leaves the medium
    net.routers[2]._out.clear()
    del net.routers[2]
    net.inbox.pop(2)
    net.step(20)
    assert net.routers[3].next_hop(0, net.t) is None
    assert net.routers[1].next_hop(3, net.t) is None
    net.pos[2] = relay
    net.routers[2] = Router(2)
    net.inbox[2] = []
    net.step(20)
    assert net.routers[3].next_hop(0, net.t) == 2


def test_queued_data_waits_for_a_route_and_is_not_lost():
    net = Net({0: (0, 0), 1: (3, 0), 2: (20, 0)})
    net.step(10)
    net.routers[2].send(0, "completion", b"c1")
    net.routers[2].send(0, "map", b"m1", key="map")
    net.routers[2].send(0, "map", b"m2", key="map")  # supersedes m1
    net.step(30)
    assert not net.delivered[0]
    net.pos[2] = (6, 0)  # robot drives back into range of robot 1
    net.step(30)
    payloads = sorted(d.payload for d in net.delivered[0])
    assert payloads == [b"c1", b"m2"]
    assert net.routers[2].pending() == 0


def test_duplicates_are_delivered_once():
    net = Net({0: (0, 0), 1: (2, 1), 2: (2, -1), 3: (4, 0)}, r=2.5)
    net.step(20)
    for i in range(5):
        net.routers[3].send(0, "map", bytes([i]))
    net.step(40)
    got = [d.payload for d in net.delivered[0]]
    assert sorted(got) == [bytes([i]) for i in range(5)]


def test_lost_ack_causes_retransmission_but_single_delivery():
    net = Net({0: (0, 0), 1: (3, 0)})
    net.step(10)
    net.routers[1].send(0, "map", b"x")
    # drop everything node 0 sends for a while: its acks are lost
    real = net.routers[0].poll
    net.routers[0].poll = lambda t: [f for f in real(t) if f.ptype != "ack"]
    net.step(25)
    assert net.routers[1].pending() == 1
    assert net.routers[1].stats["retransmissions"] >= 1
    net.routers[0].poll = real
    net.step(15)
    assert net.routers[1].pending() == 0
    assert [d.payload for d in net.delivered[0]] == [b"x"]


def test_ttl_limits_forwarding():
    rt = Router(5)
    f = Frame(4, 5, "data", 1, 9, 7, 1, 3, "map", b"")
    rt.receive(f, 0.0)
    assert rt.stats["dropped_ttl"] == 1 and not rt.poll(0.0)[1:]


def test_frames_for_other_link_destinations_are_ignored():
    rt = Router(5)
    rt.receive(Frame(4, 6, "data", 4, 5, 1, 8, 1, "map", b"z"), 0.0)
    assert 4 not in rt.neighbours


def test_the_brief_reaches_the_whole_chain_and_the_payload_only_neighbours():
    net = chain()
    net.routers[3].beacon_payload = b"pose3 and path"
    net.routers[3].beacon_brief = b"pose3"
    net.step(30)
    assert net.routers[2].heard[3][0] == b"pose3 and path"
    payload, t_heard = net.routers[0].heard[3]
    assert payload == b"pose3" and net.t - t_heard < 2.0  # three hops of half-second beacons at most


def test_each_node_sends_one_beacon_a_period_whatever_the_team_size():
    """Traffic per node grows linearly with the team: one beacon per period, an entry per origin in it."""
    for n in (4, 12):
        net = Net({i: (3.0 * i, 0) for i in range(n)})
        net.step(40)  # converged: 4 s
        net.transmissions.clear()
        net.step(50)  # 5 s
        beacons = [f for f in net.transmissions if f.kind == "beacon"]
        per_node = {i: sum(1 for f in beacons if f.src == i) for i in range(n)}
        assert set(per_node.values()) == {10}, per_node
        assert all(f.origin == f.src and f.ttl == 1 for f in beacons)  # never relayed
        assert net.routers[0].routes[n - 1].hops == n - 1  # yet the far end is known, hop by hop
        entries = len(decode(beacons[-1].payload, BeaconVector).origins)
        assert entries == n - 1


def test_routes_to_a_departed_node_die_and_do_not_loop():
    """0 - 1 - 2 - 3; node 0 leaves. Nobody may keep a route to it alive by echoing it back and forth."""
    net = chain()
    net.step(30)
    net.pos.pop(0)
    del net.routers[0]
    net.inbox.pop(0)
    for _ in range(10):
        net.step(5)
        for n in (1, 2, 3):
            hop = net.routers[n].next_hop(0, net.t)
            assert hop is None or hop < n, (n, hop, net.t)  # only ever toward where 0 was
    assert all(net.routers[n].next_hop(0, net.t) is None for n in (1, 2, 3))


def test_a_forged_or_garbled_beacon_is_counted_and_changes_nothing():
    rt = Router(5)
    vec = encode(BeaconVector(b"", b"", [9], [1], [1], [b""]))
    rt.receive(Frame(4, BROADCAST, "beacon", 7, BROADCAST, 3, 1, 1, "beacon", vec), 0.0)  # 4 speaks for 7
    rt.receive(Frame(4, BROADCAST, "beacon", 4, BROADCAST, 3, 1, 1, "beacon", b"\xc1"), 0.0)
    uneven = encode(BeaconVector(b"", b"", [9, 8], [1], [1], [b""]))
    rt.receive(Frame(4, BROADCAST, "beacon", 4, BROADCAST, 3, 1, 1, "beacon", uneven), 0.0)
    assert rt.stats["bad_beacon"] == 3 and rt.routes == {} and rt.heard == {}


def test_a_neighbour_restarted_afresh_is_taken_back_with_its_lower_numbers():
    net = Net({0: (0, 0), 1: (3, 0)})
    net.step(30)
    net.routers[1] = Router(1)  # a new process without saved state: its numbers start again at 1
    net.inbox[1] = []
    net.routers[1].beacon_payload = b"new"
    net.step(30)
    assert net.routers[0].heard[1][0] == b"new" and net.routers[0].next_hop(1, net.t) == 1


def test_every_reliable_message_is_counted_sent_acked_superseded_or_pending_and_received_once():
    net = chain()
    net.step(20)
    r3, r0 = net.routers[3], net.routers[0]
    r3.send(0, "map", b"v1", key="map")
    r3.send(0, "map", b"v2", key="map")  # replaces v1 before it ever left: superseded
    net.step(10)
    r3.send(0, "map", b"v3", key="map")
    r3.send(0, "completion", b"done")
    net.step(10)
    net.pos[3] = (30, 0)  # out of everyone's reach: what it sends now waits
    net.step(20)
    r3.send(0, "map", b"v4", key="map")
    net.step(5)
    d3, d0 = r3.delivery_stats(), r0.delivery_stats()
    assert (d3["sent/map/0"], d3["superseded/map/0"], d3["acked/map/0"], d3["pending/map/0"]) == (4, 1, 2, 1)
    assert d3["sent/completion/0"] == d3["acked/completion/0"] == 1
    assert d0["received/map/3"] == 2 and d0["received/completion/3"] == 1
    assert [d.payload for d in net.delivered[0] if d.ptype == "map"] == [b"v2", b"v3"]
