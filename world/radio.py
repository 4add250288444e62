"""Radio medium: who hears which frame, given node positions, and when.

The thesis's disk (range, optional wall occlusion, optional i.i.d. loss) is the default; path loss,
burst loss, latency and a bandwidth limit are optional models, one module each (``medium_for``).
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from world.bandwidth import TxQueues
from world.burst import GilbertElliott
from world.latency import Latency
from world.pathloss import LogDistance

BROADCAST = -1


@dataclass
class Transmission:
    """One frame on the air: link source ``src``, link destination ``dst`` (-1 = broadcast),
    payload, message kind (for byte accounting) and the node that created the message."""

    src: int
    dst: int
    data: bytes
    kind: str
    origin: int


class Medium:
    """Delivers transmissions to the nodes that can hear them; counters accumulate in ``counts``.

    The channel is the disk of ``range_m`` (optionally blocked by walls, ``occlusion``) or, with
    ``pathloss``, log-distance path loss through walls (world/pathloss.py), then i.i.d. loss
    ``drop_prob``. Optional impairments, each its own model: ``burst`` (Gilbert-Elliott loss per directed
    link, world/burst.py), ``latency`` (per-reception delay, world/latency.py) and ``bandwidth`` (a rate
    limited transmit queue per node, world/bandwidth.py). With none of them a frame handed over in one
    call of ``deliver`` is received in that call's result, as the thesis's disk does.
    """

    def __init__(self, range_m: float, occlusion: bool = False, segments=None, drop_prob: float = 0.0,
                 seed: int = 0, *, dt: float = 0.1, pathloss=None, burst=None, latency=None, bandwidth=None):
        self.range_m = float(range_m)
        self.occlusion = bool(occlusion)
        seg = np.zeros((0, 4)) if segments is None else np.asarray(segments, dtype=np.float64)
        self.segments = seg.reshape(-1, 4)
        self.drop_prob = float(drop_prob)
        self.rng = np.random.default_rng(seed)
        self.dt = float(dt)
        self.pathloss = pathloss
        self.burst = burst
        self.latency = latency
        self.bandwidth = bandwidth
        self.tick = 0  # calls of deliver so far
        self._pending: list = []  # heap of receptions in flight: (due call, seq, receiver, data, tick handed over)
        self._seq = 0
        self._last_due: dict[tuple[int, int], int] = {}  # (src, dst) -> due call of the link's latest reception
        self.counts = {
            "sent": 0, "delivered": 0, "dropped_range": 0, "dropped_occluded": 0, "dropped_random": 0,
            "dropped_dead": 0, "relayed": 0, "bytes_by_type": {},
            "dropped_burst": 0, "dropped_capacity": 0, "dropped_signal": 0,
            "delayed": 0, "delay_ticks": 0, "max_delay_ticks": 0,
        }

    def _crossings(self, a, b):
        """The wall segments the straight line a-b crosses or touches: (hit mask, signed denominator) over
        the segments near it. The denominator is negative where the line enters the segment's left side."""
        (ax, ay), (bx, by) = a, b
        s = self.segments
        lo_x, hi_x = min(ax, bx), max(ax, bx)
        lo_y, hi_y = min(ay, by), max(ay, by)
        # Cheap bbox rejection before the exact test.
        near = ((np.minimum(s[:, 0], s[:, 2]) <= hi_x) & (np.maximum(s[:, 0], s[:, 2]) >= lo_x)
                & (np.minimum(s[:, 1], s[:, 3]) <= hi_y) & (np.maximum(s[:, 1], s[:, 3]) >= lo_y))
        s = s[near]
        rx, ry = bx - ax, by - ay
        ex, ey = s[:, 2] - s[:, 0], s[:, 3] - s[:, 1]
        qx, qy = s[:, 0] - ax, s[:, 1] - ay
        denom = rx * ey - ry * ex
        t_num = qx * ey - qy * ex
        u_num = qx * ry - qy * rx
        # Crossing at parameters t (on a-b) and u (on the wall), both in [0, 1]; scaled by denom's sign
        # to avoid dividing. Parallel (collinear) walls are ignored: a wall is a box, its other edges hit.
        sg = np.sign(denom)
        t_s, u_s, d_s = t_num * sg, u_num * sg, np.abs(denom)
        hit = (d_s > 0.0) & (t_s >= 0.0) & (t_s <= d_s) & (u_s >= 0.0) & (u_s <= d_s)
        return hit, denom

    def blocked(self, a, b) -> bool:
        """True if occlusion is on and the straight line a-b crosses or touches a wall segment."""
        if not self.occlusion or len(self.segments) == 0:
            return False
        return bool(self._crossings(a, b)[0].any())

    def walls(self, a, b) -> int:
        """How many walls the straight line a-b crosses: the segments it enters solid through. Segments
        have solid on their left (world/geometry.py ``boundary_segments``, and ``rect_edges``, counter-
        clockwise), so a wall of any thickness counts once, however many faces the line passes."""
        if len(self.segments) == 0:
            return 0
        hit, denom = self._crossings(a, b)
        return int(np.count_nonzero(hit & (denom < 0.0)))

    def _linked(self, a, b) -> str:
        dx, dy = a[0] - b[0], a[1] - b[1]
        d2 = dx * dx + dy * dy
        if self.pathloss is not None:
            if d2 > self.range_m * self.range_m:  # beyond the line-of-sight reach: no walls needed
                return "signal"
            d = math.sqrt(d2)
            return "ok" if self.pathloss.received(d, self.walls(a, b)) else "signal"
        if d2 > self.range_m * self.range_m:
            return "range"
        if self.blocked(a, b):
            return "occluded"
        return "ok"

    def deliver(self, transmissions: list[Transmission], positions: dict) -> dict[int, list[bytes]]:
        """Hand over one tick's transmissions; returns what each node in ``positions`` receives now (every
        such node gets a list, maybe empty).

        Without latency and bandwidth limits every reception of these transmissions is in the result, in
        the order given. With them, receptions due later are held and come out of a later call, those of
        one link always in the order they were sent; the ones due now come first (oldest first), then
        the fresh ones in the order given. A unicast to, or any frame from, a node absent from
        ``positions`` counts as dropped_dead, and so does a held reception whose receiver is gone when
        it is due. Burst and random drops are drawn per in-reach reception; reach is judged when the
        frame goes on the air.
        """
        out: dict[int, list[bytes]] = {n: [] for n in sorted(positions)}
        c = self.counts
        now = self.tick
        self.tick += 1
        link_cache: dict[tuple[int, int], str] = {}

        def link(a: int, b: int) -> str:
            key = (a, b) if a < b else (b, a)
            if key not in link_cache:
                link_cache[key] = self._linked(positions[a], positions[b])
            return link_cache[key]

        going = []  # (transmission, call it was handed over in)
        for tx in transmissions:
            c["sent"] += 1
            if tx.src != tx.origin:
                c["relayed"] += 1
            c["bytes_by_type"][tx.kind] = c["bytes_by_type"].get(tx.kind, 0) + len(tx.data)
            if tx.src not in positions:
                c["dropped_dead"] += 1
            elif self.bandwidth is None:
                going.append((tx, now))
            elif not self.bandwidth.offer(tx.src, (tx, now), len(tx.data)):
                c["dropped_capacity"] += 1
        if self.bandwidth is not None:
            c["dropped_dead"] += len(self.bandwidth.flush(positions))
            going = self.bandwidth.release()
        while self._pending and self._pending[0][0] <= now:
            _, _, r, data, t0 = heapq.heappop(self._pending)
            if r in out:
                self._received(out, r, data, now - t0 + 1)
            else:
                c["dropped_dead"] += 1

        for tx, t0 in going:
            if tx.dst == BROADCAST:
                receivers = [n for n in out if n != tx.src]
            elif tx.dst not in positions:
                c["dropped_dead"] += 1
                continue
            else:
                receivers = [tx.dst] if tx.dst != tx.src else []
            for r in receivers:
                state = link(tx.src, r)
                if state == "range":
                    c["dropped_range"] += 1
                elif state == "occluded":
                    c["dropped_occluded"] += 1
                elif state == "signal":
                    c["dropped_signal"] += 1
                elif self.burst is not None and self.burst.lost(tx.src, r, now):
                    c["dropped_burst"] += 1
                elif self.drop_prob > 0.0 and self.rng.random() < self.drop_prob:
                    c["dropped_random"] += 1
                elif self.latency is None and t0 == now:  # the disk's own path: out now, one tick
                    c["delivered"] += 1
                    c["delay_ticks"] += 1
                    out[r].append(tx.data)
                else:
                    self._schedule(out, tx.src, r, tx.data, t0, now)
        return out

    def _schedule(self, out, src: int, r: int, data: bytes, t0: int, now: int) -> None:
        """A reception that passed the channel: out now, or held until its latency has passed (never
        before the link's previous reception)."""
        due = now + (self.latency.delay_ticks(src, r) - 1 if self.latency is not None else 0)
        due = max(due, self._last_due.get((src, r), due))
        self._last_due[(src, r)] = due
        if due == now:
            self._received(out, r, data, now - t0 + 1)
        else:
            heapq.heappush(self._pending, (due, self._seq, r, data, t0))
            self._seq += 1

    def _received(self, out, r: int, data: bytes, delay_ticks: int) -> None:
        c = self.counts
        c["delivered"] += 1
        c["delay_ticks"] += delay_ticks
        c["max_delay_ticks"] = max(c["max_delay_ticks"], delay_ticks)
        if delay_ticks > 1:
            c["delayed"] += 1
        out[r].append(data)

    def in_flight(self) -> int:
        """Receptions held for a later tick."""
        return len(self._pending)

    def report(self) -> dict:
        """What the impairments did, for result.json's ``radio`` block (added to its original keys)."""
        c = self.counts
        bw = self.bandwidth
        return {
            "dropped_occluded": c["dropped_occluded"], "dropped_burst": c["dropped_burst"],
            "dropped_capacity": c["dropped_capacity"], "dropped_dead": c["dropped_dead"],
            "dropped_signal": c["dropped_signal"],
            "delayed": c["delayed"],
            "mean_delay_s": round(c["delay_ticks"] * self.dt / c["delivered"], 4) if c["delivered"] else None,
            "max_delay_s": round(max(c["max_delay_ticks"], 1 if c["delivered"] else 0) * self.dt, 4),
            "in_flight_at_end": self.in_flight(),
            "capacity_waited": bw.waited_frames if bw else 0,
            "capacity_waited_bytes": bw.waited_bytes if bw else 0,
            "capacity_dropped_bytes": bw.dropped_bytes if bw else 0,
            "capacity_max_queue_bytes": bw.max_backlog_bytes if bw else 0,
            "capacity_queued_at_end_bytes": bw.backlog_bytes() if bw else 0,
        }

    def linked_many(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``_linked(a[i], b[i]) == "ok"`` for (P, 2) arrays of endpoints, vectorised over the pairs (the
        reach bound, world/reach_bound.py, tests millions). The same tests as ``_crossings``: a crossing
        at parameters t on a-b and u on the wall, both in [0, 1], scaled by the denominator's sign."""
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        d2 = ((a - b) ** 2).sum(axis=1)
        ok = d2 <= self.range_m * self.range_m
        wall_test = self.pathloss is not None or self.occlusion
        if not wall_test or len(self.segments) == 0 or not ok.any():
            return ok
        idx = np.nonzero(ok)[0]
        s = self.segments
        walls = np.zeros(len(idx), dtype=np.int64)
        touched = np.zeros(len(idx), dtype=bool)
        step = max(1, 4_000_000 // max(1, len(s)))
        for i in range(0, len(idx), step):
            j = idx[i:i + step]
            ax, ay, bx, by = a[j, 0, None], a[j, 1, None], b[j, 0, None], b[j, 1, None]
            rx, ry = bx - ax, by - ay
            ex, ey = (s[:, 2] - s[:, 0])[None], (s[:, 3] - s[:, 1])[None]
            qx, qy = s[None, :, 0] - ax, s[None, :, 1] - ay
            denom = rx * ey - ry * ex
            sg = np.sign(denom)
            t_s, u_s, d_s = (qx * ey - qy * ex) * sg, (qx * ry - qy * rx) * sg, np.abs(denom)
            hit = (d_s > 0.0) & (t_s >= 0.0) & (t_s <= d_s) & (u_s >= 0.0) & (u_s <= d_s)
            touched[i:i + step] = hit.any(axis=1)
            walls[i:i + step] = np.count_nonzero(hit & (denom < 0.0), axis=1)
        if self.pathloss is not None:
            d = np.sqrt(d2[idx])
            ok[idx] = [self.pathloss.received(float(x), int(k)) for x, k in zip(d, walls)]
        else:
            ok[idx] = ~touched
        return ok

    def links(self, positions: dict) -> list[tuple[int, int]]:
        """Node pairs (a < b) that can hear each other (in range and, with occlusion, unblocked; with path
        loss, above the sensitivity). Burst loss, latency and the bandwidth limit do not count."""
        ids = sorted(positions)
        return [(a, b) for i, a in enumerate(ids) for b in ids[i + 1:]
                if self._linked(positions[a], positions[b]) == "ok"]


def medium_for(radio, segments, seed: int, dt: float) -> Medium:
    """The medium a scenario's ``radio`` section (world/scenario.py ``Radio``) describes, each optional
    model built only when configured: so a scenario without impairments runs the thesis's disk alone."""
    b, pl = radio.burst, radio.pathloss
    return Medium(
        radio.range_m, occlusion=radio.occlusion, segments=segments, drop_prob=radio.drop_prob, seed=seed, dt=dt,
        pathloss=LogDistance(radio.range_m, pl.exponent, pl.wall_loss_db) if radio.model == "pathloss" else None,
        burst=(GilbertElliott(b.bad_fraction, b.mean_bad_s, b.loss_bad, b.loss_good, dt=dt, seed=seed)
               if b.bad_fraction > 0 or b.loss_good > 0 else None),
        latency=Latency(radio.latency_s, radio.jitter_s, dt=dt, seed=seed) if radio.latency_s > 0 else None,
        bandwidth=TxQueues(radio.bandwidth_bps, radio.queue_bytes, dt=dt) if radio.bandwidth_bps > 0 else None)
