"""Radio medium: who hears which frame, given node positions (disk model, optional wall occlusion)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
    """Delivers transmissions to nodes within ``range_m``; counters accumulate in ``counts``."""

    def __init__(self, range_m: float, occlusion: bool = False, segments=None, drop_prob: float = 0.0,
                 seed: int = 0):
        self.range_m = float(range_m)
        self.occlusion = bool(occlusion)
        seg = np.zeros((0, 4)) if segments is None else np.asarray(segments, dtype=np.float64)
        self.segments = seg.reshape(-1, 4)
        self.drop_prob = float(drop_prob)
        self.rng = np.random.default_rng(seed)
        self.counts = {
            "sent": 0, "delivered": 0, "dropped_range": 0, "dropped_occluded": 0, "dropped_random": 0,
            "dropped_dead": 0, "relayed": 0, "bytes_by_type": {},
        }

    def blocked(self, a, b) -> bool:
        """True if occlusion is on and the straight line a-b crosses or touches a wall segment."""
        if not self.occlusion or len(self.segments) == 0:
            return False
        (ax, ay), (bx, by) = a, b
        s = self.segments
        lo_x, hi_x = min(ax, bx), max(ax, bx)
        lo_y, hi_y = min(ay, by), max(ay, by)
        # Cheap bbox rejection before the exact test.
        near = ((np.minimum(s[:, 0], s[:, 2]) <= hi_x) & (np.maximum(s[:, 0], s[:, 2]) >= lo_x)
                & (np.minimum(s[:, 1], s[:, 3]) <= hi_y) & (np.maximum(s[:, 1], s[:, 3]) >= lo_y))
        s = s[near]
        if len(s) == 0:
            return False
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
        return bool(hit.any())

    def _linked(self, a, b) -> str:
        dx, dy = a[0] - b[0], a[1] - b[1]
        if dx * dx + dy * dy > self.range_m * self.range_m:
            return "range"
        if self.blocked(a, b):
            return "occluded"
        return "ok"

    def deliver(self, transmissions: list[Transmission], positions: dict) -> dict[int, list[bytes]]:
        """Receptions per node in ``positions`` (every such node gets a list, maybe empty).

        Frames reach each receiver in the order given. A unicast to, or any frame from, a node absent
        from ``positions`` counts as dropped_dead. Random drops are drawn per in-reach reception.
        """
        out: dict[int, list[bytes]] = {n: [] for n in sorted(positions)}
        c = self.counts
        link_cache: dict[tuple[int, int], str] = {}

        def link(a: int, b: int) -> str:
            key = (a, b) if a < b else (b, a)
            if key not in link_cache:
                link_cache[key] = self._linked(positions[a], positions[b])
            return link_cache[key]

        for tx in transmissions:
            c["sent"] += 1
            if tx.src != tx.origin:
                c["relayed"] += 1
            c["bytes_by_type"][tx.kind] = c["bytes_by_type"].get(tx.kind, 0) + len(tx.data)
            if tx.src not in positions:
                c["dropped_dead"] += 1
                continue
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
                elif self.drop_prob > 0.0 and self.rng.random() < self.drop_prob:
                    c["dropped_random"] += 1
                else:
                    c["delivered"] += 1
                    out[r].append(tx.data)
        return out

    def links(self, positions: dict) -> list[tuple[int, int]]:
        """Node pairs (a < b) that can hear each other (in range and, with occlusion, unblocked)."""
        ids = sorted(positions)
        return [(a, b) for i, a in enumerate(ids) for b in ids[i + 1:]
                if self._linked(positions[a], positions[b]) == "ok"]
