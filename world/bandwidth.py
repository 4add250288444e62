"""Bandwidth limit per node: what a node transmits per tick is capped, the rest waits in a bounded FIFO.

Model: the channel capacity of the DARPA SubT virtual challenge's comms model (osrf/subt
``subt-communication``: a radio has a ``capacity`` in bits/s and drops what exceeds it), with a
bounded transmit queue in front of it, as a radio's driver has. Each node transmits at most
``bandwidth_bps`` bits per second of sim time: every tick in which it has frames waiting it gains
``bandwidth_bps * dt / 8`` bytes of airtime credit, and frames leave the head of its queue, in the order
the node handed them over, while the credit covers them. A frame bigger than one tick's credit leaves
once the credit of the ticks it waited covers it, so a backlogged node sends at exactly the rate. Credit
is not saved while the queue is empty (an idle transmitter's airtime is gone), so a node never bursts
above one tick's worth after a pause.

The queue holds at most ``queue_bytes`` bytes, the frames handed over in this tick included; a frame that
does not fit when it is handed over is dropped (tail drop) and counted as a capacity drop. Pure: the
queue stores whatever items the caller gives, with their size in bytes.
"""
from __future__ import annotations

from collections import deque

DEFAULT_QUEUE_BYTES = 1 << 20  # 1 MiB: a few of the largest map frames (protocol MAX_FRAME_BYTES is 512 KiB)


class TxQueues:
    """One bounded FIFO transmit queue per node behind a ``bandwidth_bps`` (bits/s) transmitter."""

    def __init__(self, bandwidth_bps: float, queue_bytes: int = DEFAULT_QUEUE_BYTES, dt: float = 0.1):
        if not (bandwidth_bps > 0 and queue_bytes > 0 and dt > 0):
            raise ValueError(f"bandwidth needs bandwidth_bps > 0, queue_bytes > 0 and dt > 0, got {bandwidth_bps}, "
                             f"{queue_bytes}, {dt}")
        self.bandwidth_bps = float(bandwidth_bps)
        self.queue_bytes = int(queue_bytes)
        self.dt = float(dt)
        self.budget = self.bandwidth_bps * self.dt / 8.0  # bytes of airtime per tick
        self._q: dict[int, deque] = {}  # node -> deque of (item, nbytes, tick handed over)
        self._backlog: dict[int, int] = {}  # node -> bytes waiting
        self._credit: dict[int, float] = {}
        self.tick = 0
        # what the queues did, over the whole run
        self.sent_frames = 0
        self.sent_bytes = 0
        self.waited_frames = 0  # left in a later tick than the one they were handed over in
        self.waited_bytes = 0
        self.dropped_frames = 0
        self.dropped_bytes = 0
        self.max_backlog_bytes = 0

    def offer(self, node: int, item, nbytes: int) -> bool:
        """Hand a frame of ``nbytes`` to ``node``'s queue; False (and counted) if it does not fit."""
        backlog = self._backlog.get(node, 0)
        if backlog + nbytes > self.queue_bytes:
            self.dropped_frames += 1
            self.dropped_bytes += nbytes
            return False
        self._q.setdefault(node, deque()).append((item, nbytes, self.tick))
        self._backlog[node] = backlog + nbytes
        self.max_backlog_bytes = max(self.max_backlog_bytes, backlog + nbytes)
        return True

    def release(self) -> list:
        """Close the tick: the items that go on the air now, node by node (ascending id), each node's in
        FIFO order."""
        out = []
        for node in sorted(self._q):
            q = self._q[node]
            credit = self._credit.get(node, 0.0) + self.budget
            while q and q[0][1] <= credit:
                item, nbytes, t0 = q.popleft()
                credit -= nbytes
                self._backlog[node] -= nbytes
                self.sent_frames += 1
                self.sent_bytes += nbytes
                if t0 < self.tick:
                    self.waited_frames += 1
                    self.waited_bytes += nbytes
                out.append(item)
            if q:
                self._credit[node] = credit
            else:  # idle: no saved airtime, no state
                del self._q[node], self._backlog[node]
                self._credit.pop(node, None)
        self.tick += 1
        return out

    def flush(self, keep) -> list:
        """Empty the queues of the nodes not in ``keep`` (they are gone); the items they held."""
        out = []
        for node in [n for n in self._q if n not in keep]:
            out += [item for item, _, _ in self._q.pop(node)]
            del self._backlog[node]
            self._credit.pop(node, None)
        return out

    def backlog_frames(self) -> int:
        """Frames waiting in every queue."""
        return sum(len(q) for q in self._q.values())

    def backlog_bytes(self, node: int | None = None) -> int:
        """Bytes waiting in ``node``'s queue, or in every queue."""
        if node is not None:
            return self._backlog.get(node, 0)
        return sum(self._backlog.values())
