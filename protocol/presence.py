"""Who of the team is still there, as a node learns it from the radio alone.

Every node beacons its distance vector every half second (protocol/routing.py), so news of a teammate
that is alive and connected to us by any chain of links arrives about twice a second. ``Presence`` calls a
teammate *lost* once nothing of it has been heard for ``timeout_s`` sim seconds, and *back* as soon as it
is heard again. A robot that drove out of every chain looks the same as a dead one: a real team cannot
tell them apart either, and treats both alike (docs/algorithms.md, "Losing a robot").

Pure: it reads the router's ``heard`` table (origin -> (beacon payload, sim time heard)) and sim time.
"""
from __future__ import annotations

from dataclasses import dataclass

DEFAULT_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class PresenceEvent:
    t: float  # sim time the change was noticed
    about: int  # the teammate
    event: str  # "lost" | "back"


class Presence:
    def __init__(self, me: int, expected=(), timeout_s: float = DEFAULT_TIMEOUT_S, since: float = 0.0):
        """Watch the ``expected`` teammates, and every other node once it has been heard; silence counts
        from ``since`` at the earliest (the start of the run)."""
        self.me = me
        self.timeout_s = float(timeout_s)
        self.since = float(since)
        self.teammates = sorted(set(expected) - {me})
        self.lost: set[int] = set()
        self.lost_at: dict[int, float] = {}  # sim time each lost teammate was found lost
        self._restarted = False

    def restart(self) -> None:
        """This node was down for a while (a restarted process): what it heard before counts as heard at
        its next update, so that a teammate is lost only after ``timeout_s`` of silence since then."""
        self._restarted = True

    def update(self, heard: dict, t: float) -> list[PresenceEvent]:
        """The changes at sim time ``t``: teammates newly lost or newly back."""
        if self._restarted:
            self.since, self._restarted = t, False
        new = set(heard) - set(self.teammates) - {self.me}
        if new:
            self.teammates = sorted(set(self.teammates) | new)
        events = []
        for n in self.teammates:
            entry = heard.get(n)
            last = self.since if entry is None else max(entry[1], self.since)
            silent = t - last > self.timeout_s
            if silent and n not in self.lost:
                self.lost.add(n)
                self.lost_at[n] = t
                events.append(PresenceEvent(t, n, "lost"))
            elif not silent and n in self.lost:
                self.lost.discard(n)
                del self.lost_at[n]
                events.append(PresenceEvent(t, n, "back"))
        return events

    def present(self) -> list[int]:
        return [n for n in self.teammates if n not in self.lost]
