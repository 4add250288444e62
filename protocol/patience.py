"""How long a node waits for the world: as long as the world shows signs of life, and no longer.

A fixed start-up wait (it was 120 wall seconds) fails on any map whose preparation takes longer, and on
a machine busy enough to start thirty processes slowly. So a node's patience is renewed by everything
the world sends, including its start-up status (``Starting``) and its "paused" notes, and runs out only
after ``silence_s`` wall seconds of silence. Wall clock only: it guards against a vanished world and
never shapes a decision. No Zenoh here, so the rule can be tested on its own.
"""
from __future__ import annotations

import time

# The exit code of a node that gave up on a silent world: not a crash, so the launcher does not restart
# it (relaymap/supervisor.py), but the end of the run, which the launcher stops with a message.
EXIT_GAVE_UP = 75  # EX_TEMPFAIL

DEFAULT_SILENCE_S = 120.0


class Patience:
    """Gives up ``silence_s`` wall seconds after the last ``heard()`` (or the start)."""

    def __init__(self, silence_s: float = DEFAULT_SILENCE_S, clock=time.monotonic):
        self.silence_s = float(silence_s)
        self._clock = clock
        self._last = clock()
        self.news: str | None = None  # the world's last start-up status, for the log

    def heard(self, news: str | None = None) -> None:
        """The world said something: the silence starts again from now."""
        self._last = self._clock()
        if news is not None:
            self.news = news

    def silent_s(self) -> float:
        return self._clock() - self._last

    def exhausted(self) -> bool:
        return self.silent_s() > self.silence_s

    def reason(self) -> str:
        """Why a node gave up, for its log and its exit message."""
        last = f"; its last status was: {self.news}" if self.news else ""
        return f"the world was silent for {self.silent_s():.0f} s (limit {self.silence_s:.0f} s){last}"
