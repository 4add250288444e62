"""Which sequence numbers of one origin were delivered already: a sliding anti-replay window.

The receiver's half of exactly-once delivery (protocol/routing.py): retransmissions and copies that took
two routes carry a sequence number already delivered. The window is the one of IPsec ESP (RFC 4303,
section 3.4.3): the highest number accepted so far and a bitmap of the ``size`` numbers below it, so it
costs ``size`` bits per origin however long the run, where a set of the numbers seen costs some 60 bytes
each. A number older than the window counts as delivered: an origin's data is acknowledged or
superseded long before 8192 later frames of its own.
"""
from __future__ import annotations

WINDOW = 8192  # sequence numbers per origin the window remembers


class ReplayWindow:
    """``fresh(seq)``: True the first time ``seq`` is offered while it is within the window, else False."""

    __slots__ = ("size", "top", "bits")

    def __init__(self, size: int = WINDOW):
        if size < 1:
            raise ValueError(f"replay window size must be at least 1, not {size}")
        self.size = size
        self.top = 0  # highest sequence number accepted; 0: none yet (origins number from 1)
        self.bits = 0  # bit k set: top - k was accepted (bit 0 is top itself once set)

    def fresh(self, seq: int) -> bool:
        if seq > self.top:
            shift = seq - self.top
            self.bits = ((self.bits << shift) | 1) & ((1 << self.size) - 1) if shift < self.size else 1
            self.top = seq
            return True
        age = self.top - seq
        if age >= self.size or seq <= 0:
            return False
        if self.bits >> age & 1:
            return False
        self.bits |= 1 << age
        return True

    def __getstate__(self):
        return (self.size, self.top, self.bits)

    def __setstate__(self, state):
        self.size, self.top, self.bits = state
