"""The operator's console in the world, which owns the clock: status, pause, resume, go home.

``relaymap ctl`` asks it over Zenoh (the operator role of protocol/access.py may do nothing else). The
console only decides and keeps the record; world/server.py carries it out at tick boundaries: while
paused it holds the clock (no tick goes out, so nothing in the run depends on how long the pause was),
and a "go home" goes to central just before the next tick's inputs, so the tick it takes effect in is
the first one after the request, on an idle machine or a busy one. The record (every command, the sim
time and tick it was taken at, the wall time the clock was held) goes into result.json as ``operator``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

from protocol.messages import OPERATOR_COMMANDS, OperatorStatus


@dataclass(frozen=True)
class RunView:
    """What the console reports of the run as it stands (filled in by the server)."""

    scenario: str
    sim_time_s: float
    tick: int
    iteration: int
    coverage_pct: float
    live: list
    robots: list
    ended: str | None
    # where a pause taken now holds the clock: this sim time and tick, or, while a tick is under way (it
    # still ends: the clock is held between ticks), the end of that tick
    holds_at_s: float | None = None
    holds_at_tick: int | None = None


class OperatorConsole:
    def __init__(self, clock=time.monotonic):
        self.clock = clock  # wall clock: only for the record of how long the clock was held
        self.paused = False
        self._paused_since = 0.0
        self._held_at = (0.0, 0)  # sim time and tick the current pause holds the clock at
        self.paused_wall_s = 0.0
        self.home_pending = False  # asked, not yet handed to central
        self.home_at_s: float | None = None  # sim time it was handed to central
        self.commands: list[dict] = []

    def handle(self, command: str, view: RunView) -> OperatorStatus:
        """Take ``command`` (one of OPERATOR_COMMANDS) and answer with the run's status."""
        ok, detail = self._take(command, view)
        if command != "status":
            self.commands.append({"command": command, "t": round(view.sim_time_s, 2), "tick": view.tick, "ok": ok,
                                  "detail": detail})
        return OperatorStatus(ok, detail, view.scenario, float(view.sim_time_s), int(view.tick), int(view.iteration),
                              float(view.coverage_pct), list(view.live), list(view.robots), self.paused,
                              self.home_at_s, view.ended)

    def _take(self, command: str, view: RunView) -> tuple[bool, str]:
        if command not in OPERATOR_COMMANDS:
            return False, f"unknown command {command!r} (expected one of {', '.join(OPERATOR_COMMANDS)})"
        if command == "status":
            return True, ""
        if view.ended is not None:
            return False, f"the run is over: {view.ended}"
        if command == "pause":
            if self.paused:
                return True, f"already paused: the clock holds at sim {self._held_at[0]:.1f} s (tick {self._held_at[1]})"
            self.paused, self._paused_since = True, self.clock()
            self._held_at = (view.sim_time_s if view.holds_at_s is None else view.holds_at_s,
                             view.tick if view.holds_at_tick is None else view.holds_at_tick)
            return True, f"paused: the clock holds at sim {self._held_at[0]:.1f} s (tick {self._held_at[1]})"
        if command == "resume":
            if not self.paused:
                return True, "not paused"
            self.paused = False
            self.paused_wall_s += self.clock() - self._paused_since
            return True, f"resumed at sim {view.sim_time_s:.1f} s (tick {view.tick})"
        # home
        if self.home_pending or self.home_at_s is not None:
            when = "at the next tick" if self.home_at_s is None else f"at sim {self.home_at_s:.1f} s"
            return True, f"already sent home ({when})"
        self.home_pending = True
        return True, (f"the team goes home from tick {view.tick}" + (" once resumed" if self.paused else ""))

    def home_sent(self, t: float) -> None:
        """The server handed the "go home" to central, before the inputs of the tick at sim time ``t``."""
        self.home_pending = False
        self.home_at_s = round(t, 2)

    def held_s(self) -> float:
        """Wall seconds the clock has been held, the current pause included."""
        return self.paused_wall_s + (self.clock() - self._paused_since if self.paused else 0.0)

    def record(self) -> dict:
        """result.json's ``operator``: every command but status, when the team was sent home, how long the
        clock was held (wall seconds; left out of the run's wall time and real-time factor)."""
        return {"commands": list(self.commands), "home_at_s": self.home_at_s,
                "paused_wall_s": round(self.held_s(), 2)}
