"""The world's start-up, as the nodes and the user see it: what it is doing until the first tick.

Between opening its router and its first tick the world may work for a while (the evaluation mask of a
campus-size map, when it is not cached) and then wait for thirty-one processes to come up on a busy
machine. ``StartupStatus`` tells the nodes it is there: a ``Starting`` message every ``period_s`` wall
seconds from a thread of its own, so that they keep waiting while it works and give up only on silence
(protocol/patience.py). ``Reporter`` turns a slow step's ``progress(done, total)`` into that status and
into "world: preparing ..." lines on stdout, which the launcher shows. ``NodeWait`` is the world's own
patience with the nodes: it waits ``startup_s`` from the last node that came up, not from the start, so
a slow but steady start-up is never cut short. None of it touches the lockstep's decisions.
"""
from __future__ import annotations

import threading
import time

from protocol.codec import encode
from protocol.messages import Starting

DEFAULT_PERIOD_S = 2.0


class StartupStatus:
    """Publishes the current ``Starting(phase, detail)`` through ``put(bytes)`` every ``period_s``."""

    def __init__(self, put, period_s: float = DEFAULT_PERIOD_S):
        self._put = put
        self.period_s = period_s
        self._lock = threading.Lock()
        self._msg = Starting("preparing", "starting up")
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def set(self, phase: str, detail: str) -> None:
        with self._lock:
            self._msg = Starting(phase, detail)

    def current(self) -> Starting:
        with self._lock:
            return self._msg

    def send(self) -> None:
        try:
            self._put(encode(self.current()))
        except Exception:  # the session is closing; the status is only a courtesy
            pass

    def start(self) -> "StartupStatus":
        self.send()
        self._thread = threading.Thread(target=self._run, name="startup-status", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.send()

    def stop(self) -> None:
        """No more status: the world ticks now (or is giving up)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(self.period_s + 1.0)
            self._thread = None


class Reporter:
    """A ``progress(done, total)`` callback for a slow preparation step called ``what``: it keeps the
    status's detail current and prints a line at most every ``every_s`` wall seconds, and at the end."""

    def __init__(self, what: str, status: StartupStatus | None = None, print_fn=print, every_s: float = 5.0,
                 clock=time.monotonic):
        self.what = what
        self.status = status
        self.print = print_fn
        self.every_s = every_s
        self.clock = clock
        self.t0 = clock()
        self._next = self.t0 + every_s

    def __call__(self, done: int, total: int) -> None:
        pct = 100.0 * done / max(total, 1)
        now = self.clock()
        if self.status is not None:
            self.status.set("preparing", f"{self.what} {pct:.0f} %")
        if now >= self._next or done >= total:
            self._next = now + self.every_s
            self.print(f"world: preparing {self.what}: {pct:.0f} % ({now - self.t0:.0f} s)", flush=True)


class NodeWait:
    """The world waits for its nodes ``startup_s`` wall seconds from the last one that came up."""

    def __init__(self, expected: int, startup_s: float, clock=time.monotonic):
        self.expected = expected
        self.startup_s = startup_s
        self.clock = clock
        self.up = 0
        self._last = clock()

    def update(self, up: int) -> bool:
        """Record that ``up`` nodes are up now; True if that is more than before (news to report)."""
        if up > self.up:
            self.up = up
            self._last = self.clock()
            return True
        return False

    def expired(self) -> bool:
        return self.clock() - self._last > self.startup_s

    def detail(self) -> str:
        return f"{self.up} of {self.expected} nodes up"
