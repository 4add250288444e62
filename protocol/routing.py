"""The routing layer every node runs: distance-vector beacons, next hops, forwarding and reliable delivery.

Zenoh does not relay between peers (REFERENCE.md), so multi-hop relaying is ours. Routes come from a
destination-sequenced distance vector (DSDV, Perkins & Bhagwat 1994) at the robots' timescale:

- Every node broadcasts one beacon every ``beacon_period`` sim seconds, to its neighbours only. It
  carries the node's own sequence number, its ``beacon_payload`` (for a robot its position and path) and
  ``beacon_brief`` (the same without the path), and its distance vector: for every origin it has a fresh
  route to, the newest sequence number it heard of it, its hop count and the origin's brief.
- A node takes a neighbour as its next hop toward O when the neighbour offers a newer sequence number
  of O than the route it has, or the same one over fewer hops. Only the origin advances its number, and
  a route is fresh for ``route_timeout`` after its newest number was learned: so routes cannot loop on
  stale news and a departed node's routes die everywhere within ``route_timeout`` plus the news's age.
  Neighbours expire after ``neighbour_timeout`` without a frame.
- A node sends one beacon per period whatever the team's size, and a beacon's size grows with the
  number of origins: radio traffic per node grows linearly with the team (flooding every beacon, the
  B.A.T.M.A.N.-like scheme this replaced, grew with its square; docs/architecture.md, "Routing").
- Data frames go hop by hop to the next hop toward their target, with a TTL, and relays suppress
  duplicates by (origin, sequence number) within ``forward_hold``. A relay with no route holds a frame
  for up to ``buffer_s`` (store and forward).
- Data that must arrive sits in the origin's outbox and is retransmitted every ``rto`` while a route
  exists, until the target's end-to-end Ack comes back. Receivers deliver each (origin, seq) once and
  acknowledge every copy, so a lost Ack only costs a retransmission. Queued data therefore survives a
  robot being out of range: it leaves as soon as a route exists.

The class is pure: it takes sim time and decoded frames, and returns frames to transmit and payloads to
deliver. ``hops`` in a delivered payload counts the radio links it crossed.
"""
from __future__ import annotations

from dataclasses import dataclass

from protocol.codec import FrameError, decode, encode
from protocol.messages import BROADCAST, KIND_BEACON, KIND_DATA, Ack, BeaconVector, Frame
from protocol.replay_window import ReplayWindow

PTYPE_ACK = "ack"
PTYPE_BEACON = "beacon"


@dataclass
class Delivered:
    origin: int
    ptype: str
    payload: bytes
    hops: int
    seq: int


@dataclass
class Route:
    next_hop: int
    hops: int
    seq: int
    t: float


@dataclass
class _Pending:
    target: int
    ptype: str
    payload: bytes
    key: str | None
    last_tx: float = float("-inf")
    attempts: int = 0


class Router:
    def __init__(self, node_id: int, *, beacon_period: float = 0.5, neighbour_timeout: float = 1.5,
                 route_timeout: float = 1.5, ttl: int = 16, rto: float = 1.0, forward_hold: float = 0.5,
                 buffer_s: float = 2.0, buffer_max: int = 64):
        self.id = node_id
        self.beacon_period = beacon_period
        self.neighbour_timeout = neighbour_timeout
        self.route_timeout = route_timeout
        self.ttl = ttl
        self.rto = rto
        self.forward_hold = forward_hold
        self.buffer_s = buffer_s
        self.buffer_max = buffer_max
        self.neighbours: dict[int, float] = {}
        self.routes: dict[int, Route] = {}
        self._beacon_seq = 0
        # stagger beacons so that nodes do not all transmit in the same tick
        self._next_beacon = (node_id % 5) * beacon_period / 5
        self._newest: dict[int, int] = {}  # origin -> the newest sequence number heard of it
        self._briefs: dict[int, bytes] = {}  # origin -> its brief with that number
        self._seq = 0
        self._outbox: dict[int, _Pending] = {}
        self._out: list[Frame] = []
        self._held: list[tuple[float, Frame]] = []
        self._forwarded: dict[tuple[int, int], float] = {}
        self._delivered: dict[int, ReplayWindow] = {}  # origin -> which of its numbers were delivered here
        # the application's own beacon contents: ``beacon_payload`` for the neighbours, ``beacon_brief``
        # (smaller) for the whole team. What the others said is kept as origin -> (payload, sim time its
        # newest sequence number was learned): a neighbour's payload, else the brief that came along
        self.beacon_payload = b""
        self.beacon_brief = b""
        self.heard: dict[int, tuple[bytes, float]] = {}
        self.stats = {"delivered": 0, "max_hops": 0, "forwarded": 0, "retransmissions": 0,
                      "duplicates": 0, "dropped_ttl": 0, "dropped_noroute": 0, "bad_ack": 0,
                      "bad_beacon": 0}
        # what became of each reliable message, for the evaluator's ``delivery``: per (ptype, target) how
        # many were sent, acknowledged, replaced by a newer one before their ack; per (ptype, origin) how
        # many distinct ones this node received
        self.sent: dict[tuple[str, int], int] = {}
        self.acked: dict[tuple[str, int], int] = {}
        self.superseded: dict[tuple[str, int], int] = {}
        self.received: dict[tuple[str, int], int] = {}

    # sequence numbers a restarted node skips: more than it can have sent since its state was saved
    RESTART_SEQ_GAP = 1 << 20

    def after_restart(self) -> None:
        """Restored from a saved state (protocol/snapshot.py): numbers it may have used after the save are
        skipped, or receivers would take its new frames for duplicates and its beacons for old news."""
        self._seq += self.RESTART_SEQ_GAP
        self._beacon_seq += self.RESTART_SEQ_GAP

    # ------------------------------------------------------------ queries

    def next_hop(self, target: int, t: float) -> int | None:
        """The neighbour to send to for ``target``, or None if no live route exists."""
        if self._alive(target, t):
            return target
        r = self.routes.get(target)
        if r is None or t - r.t > self.route_timeout or not self._alive(r.next_hop, t):
            return None
        return r.next_hop

    def live_neighbours(self, t: float) -> list[int]:
        return sorted(n for n in self.neighbours if self._alive(n, t))

    def pending(self) -> int:
        """Reliable messages not yet acknowledged."""
        return len(self._outbox)

    def delivery_stats(self) -> dict[str, int]:
        """The reliable messages' fates as flat counters, ``<fate>/<ptype>/<node>``: sent, acked,
        superseded and pending (unacknowledged now) per addressee, received per origin."""
        pending: dict[tuple[str, int], int] = {}
        for p in self._outbox.values():
            _count(pending, (p.ptype, p.target))
        out = {}
        for fate, table in (("sent", self.sent), ("acked", self.acked), ("superseded", self.superseded),
                            ("pending", pending), ("received", self.received)):
            for (ptype, node), n in table.items():
                out[f"{fate}/{ptype}/{node}"] = n
        return out

    def _alive(self, node: int, t: float) -> bool:
        seen = self.neighbours.get(node)
        return seen is not None and t - seen <= self.neighbour_timeout

    # ------------------------------------------------------------ sending

    def send(self, target: int, ptype: str, payload: bytes, key: str | None = None) -> int:
        """Queue ``payload`` for reliable delivery to ``target``; a new message with the same ``key``
        replaces an unacknowledged older one (a newer map supersedes the old)."""
        if key is not None:
            for s in [s for s, p in self._outbox.items() if p.key == key and p.target == target]:
                del self._outbox[s]
                _count(self.superseded, (ptype, target))
        _count(self.sent, (ptype, target))
        self._seq += 1
        self._outbox[self._seq] = _Pending(target, ptype, payload, key)
        return self._seq

    def _send_unreliable(self, target: int, ptype: str, payload: bytes, t: float, fallback: int | None):
        self._seq += 1
        hop = self.next_hop(target, t)
        if hop is None:
            hop = fallback
        if hop is None:
            self.stats["dropped_noroute"] += 1
            return
        self._out.append(Frame(self.id, hop, KIND_DATA, self.id, target, self._seq, self.ttl, 1, ptype,
                               payload))

    def poll(self, t: float) -> list[Frame]:
        """Frames to transmit now: due beacons, forwards, acks, and (re)transmissions of the outbox."""
        if t + 1e-9 >= self._next_beacon:
            # numbered by sim time (ms): a node restarted without its saved state still numbers above
            # everything it sent before, which DSDV needs, since only a newer number makes a route
            self._beacon_seq = max(self._beacon_seq + 1, int(t * 1000))
            self._out.append(Frame(self.id, BROADCAST, KIND_BEACON, self.id, BROADCAST, self._beacon_seq,
                                   1, 1, PTYPE_BEACON, encode(self._vector(t))))
            self._next_beacon = max(self._next_beacon + self.beacon_period, t)
        if self._held:
            keep = []
            for expiry, f in self._held:
                hop = self.next_hop(f.target, t)
                if hop is not None:
                    self._out.append(_relay(f, self.id, hop))
                    self.stats["forwarded"] += 1
                elif expiry > t:
                    keep.append((expiry, f))
                else:
                    self.stats["dropped_noroute"] += 1
            self._held = keep
        for seq, p in self._outbox.items():
            if t - p.last_tx < self.rto - 1e-9:
                continue
            hop = self.next_hop(p.target, t)
            if hop is None:
                continue
            if p.attempts:
                self.stats["retransmissions"] += 1
            p.attempts += 1
            p.last_tx = t
            self._out.append(Frame(self.id, hop, KIND_DATA, self.id, p.target, seq, self.ttl, 1, p.ptype,
                                   p.payload))
        if self._forwarded:
            self._forwarded = {k: v for k, v in self._forwarded.items() if t - v < self.forward_hold}
        out, self._out = self._out, []
        return out

    # ------------------------------------------------------------ receiving

    def receive(self, f: Frame, t: float) -> list[Delivered]:
        """Process one frame heard on the radio; returns payloads addressed to this node."""
        if f.src == self.id or f.dst not in (self.id, BROADCAST):
            return []
        self.neighbours[f.src] = t
        if f.kind == KIND_BEACON:
            self._on_beacon(f, t)
            return []
        if f.kind != KIND_DATA:
            return []
        if f.target != self.id:
            self._forward(f, t)
            return []
        self.stats["max_hops"] = max(self.stats["max_hops"], f.hops)
        if f.ptype == PTYPE_ACK:
            try:
                seq = decode(f.payload, Ack).seq
            except FrameError:
                self.stats["bad_ack"] += 1
                return []
            p = self._outbox.get(seq)
            if p is not None and p.target == f.origin:
                del self._outbox[seq]
                _count(self.acked, (p.ptype, p.target))
            return []
        self._send_unreliable(f.origin, PTYPE_ACK, encode(Ack(f.seq)), t, fallback=f.src)
        if self._is_duplicate(f.origin, f.seq):
            self.stats["duplicates"] += 1
            return []
        self.stats["delivered"] += 1
        _count(self.received, (f.ptype, f.origin))
        return [Delivered(f.origin, f.ptype, f.payload, f.hops, f.seq)]

    def _vector(self, t: float) -> BeaconVector:
        """This node's beacon: its own contents and every fresh route it holds (DSDV's advertisement)."""
        fresh = [(o, r) for o, r in sorted(self.routes.items())
                 if t - r.t <= self.route_timeout and r.hops < self.ttl and self._alive(r.next_hop, t)]
        return BeaconVector(self.beacon_payload, self.beacon_brief, [o for o, _ in fresh],
                            [r.seq for _, r in fresh], [r.hops for _, r in fresh],
                            [self._briefs.get(o, b"") for o, _ in fresh])

    def _on_beacon(self, f: Frame, t: float) -> None:
        if f.origin == self.id:
            return
        try:
            if f.origin != f.src:
                raise FrameError("a beacon names another node as its origin")
            v = decode(f.payload, BeaconVector)
            if not len(v.origins) == len(v.seqs) == len(v.hops) == len(v.briefs):
                raise FrameError("distance vector lists of unequal length")
        except FrameError:
            self.stats["bad_beacon"] += 1
            return
        self._learn(f.src, f.seq, 1, f.src, v.info, v.brief, t)  # the sender itself, one hop away
        for origin, seq, hops, brief in zip(v.origins, v.seqs, v.hops, v.briefs):
            if origin not in (self.id, f.src) and hops >= 1:
                self._learn(origin, seq, hops + 1, f.src, brief, brief, t)

    def _learn(self, origin: int, seq: int, hops: int, via: int, payload: bytes, brief: bytes, t: float) -> None:
        """DSDV's rule: a newer number of ``origin`` is a new route (fresh from now); the same number over
        fewer hops a better next hop (as fresh as before). Nothing else refreshes a route, so two nodes
        cannot keep each other's stale routes alive."""
        r = self.routes.get(origin)
        if r is None or seq > r.seq:
            self.routes[origin] = Route(via, hops, seq, t)
        elif seq == r.seq and hops < r.hops:
            r.next_hop, r.hops = via, hops
        if seq > self._newest.get(origin, 0):
            self._newest[origin] = seq
            self.heard[origin] = (payload, t)
            self._briefs[origin] = brief

    def _forward(self, f: Frame, t: float) -> None:
        if f.ttl <= 1:
            self.stats["dropped_ttl"] += 1
            return
        key = (f.origin, f.seq)
        if key in self._forwarded:
            self.stats["duplicates"] += 1
            return
        self._forwarded[key] = t
        hop = self.next_hop(f.target, t)
        if hop is None:
            if len(self._held) < self.buffer_max:
                self._held.append((t + self.buffer_s, f))
            else:
                self.stats["dropped_noroute"] += 1
            return
        self._out.append(_relay(f, self.id, hop))
        self.stats["forwarded"] += 1

    def _is_duplicate(self, origin: int, seq: int) -> bool:
        """Exact duplicate check over a sliding window of WINDOW sequence numbers per origin."""
        window = self._delivered.get(origin)
        if window is None:
            window = self._delivered[origin] = ReplayWindow()
        return not window.fresh(seq)

    def __setstate__(self, state):
        # A snapshot from before the replay window kept the numbers seen as a set per origin.
        # Everything at or below an origin's floor counted as delivered, and still does.
        if "_seen" in state:
            floors = state.pop("_seen_floor", {})
            state["_delivered"] = {}
            for origin, seen in state.pop("_seen").items():
                w = state["_delivered"][origin] = ReplayWindow()
                floor = floors.get(origin, 0)
                top = max(seen, default=floor)
                for seq in [*range(max(1, top - w.size + 1), floor + 1), *sorted(seen)]:
                    w.fresh(seq)
        self.__dict__.update(state)


def _count(table: dict, key) -> None:
    table[key] = table.get(key, 0) + 1


def _relay(f: Frame, me: int, hop: int) -> Frame:
    return Frame(me, hop, f.kind, f.origin, f.target, f.seq, f.ttl - 1, f.hops + 1, f.ptype, f.payload)
